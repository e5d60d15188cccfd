"""The learning core: ProMPs, DTW, the movement model and its file, the classification methods
(``default``, ``paper``, ``euclidean``), their calibration, datasets, the synthetic generator and
the offline evaluation. Imports neither rclpy nor the online path nor the command line. Its
names are imported on first use: the node imports no evaluation it does not use."""

from __future__ import annotations

from promp_predictor.lazy_exports import lazy_exports

_MODULES = {  # module: its public names
    "dataset": "DatasetError Movement interpolate load_dataset resample write_dataset",
    "evaluate": "leave_one_person_out",
    "fractions": "CALIBRATION_FRACTIONS PAPER_FRACTIONS cut_length",
    "library_warnings": "LibraryWarning",
    "methods": "METHODS DefaultMethod EuclideanMethod Method PaperMethod Prediction Stream "
               "make_method",
    "model": "ModelError MovementModel",
    "model_loading": "demo_model_path load_model",
    "promp": "ProMP",
    "synth": "five_sets paper_sets table_set",
    "training": "train_model",
}
_EXPORTS = {name: mod for mod, names in _MODULES.items() for name in names.split()}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
