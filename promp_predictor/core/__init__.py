"""The learning core: ProMPs, DTW, the movement model and its file, the classification methods
(``default``, ``paper``, ``euclidean``), their calibration, datasets, the synthetic generator and
the offline evaluation. Imports neither rclpy nor the online path nor the command line."""

from __future__ import annotations

from promp_predictor.lazy_exports import lazy_exports

_EXPORTS = {
    "MovementModel": "model",
    "ModelError": "model",
    "Movement": "dataset",
    "DatasetError": "dataset",
    "load_dataset": "dataset",
    "write_dataset": "dataset",
    "resample": "dataset",
    "interpolate": "dataset",
    "METHODS": "methods",
    "Method": "methods",
    "Prediction": "methods",
    "Stream": "methods",
    "DefaultMethod": "methods",
    "PaperMethod": "methods",
    "EuclideanMethod": "methods",
    "make_method": "methods",
    "train_model": "training",
    "leave_one_person_out": "evaluate",
    "PAPER_FRACTIONS": "fractions",
    "CALIBRATION_FRACTIONS": "fractions",
    "cut_length": "fractions",
    "load_model": "model_loading",
    "demo_model_path": "model_loading",
    "ProMP": "promp",
    "LibraryWarning": "library_warnings",
    "table_set": "synth",
    "paper_sets": "synth",
    "five_sets": "synth",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
