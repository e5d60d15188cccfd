"""The learning core: ProMPs, DTW, the movement model and its file, the classification methods
(``default``, ``paper``, ``euclidean``), their calibration, datasets, the synthetic generator and
the offline evaluation. Imports neither rclpy nor the online path nor the command line."""

from __future__ import annotations

from promp_predictor.core.dataset import (
    DatasetError,
    Movement,
    interpolate,
    load_dataset,
    resample,
    write_dataset,
)
from promp_predictor.core.evaluate import leave_one_person_out
from promp_predictor.core.fractions import CALIBRATION_FRACTIONS, PAPER_FRACTIONS, cut_length
from promp_predictor.core.library_warnings import LibraryWarning
from promp_predictor.core.methods import (
    METHODS,
    DefaultMethod,
    EuclideanMethod,
    Method,
    PaperMethod,
    Prediction,
    Stream,
    make_method,
)
from promp_predictor.core.model import ModelError, MovementModel
from promp_predictor.core.model_loading import demo_model_path, load_model
from promp_predictor.core.promp import ProMP
from promp_predictor.core.synth import five_sets, paper_sets, table_set
from promp_predictor.core.training import train_model

__all__ = [
    "CALIBRATION_FRACTIONS",
    "METHODS",
    "PAPER_FRACTIONS",
    "DatasetError",
    "DefaultMethod",
    "EuclideanMethod",
    "LibraryWarning",
    "Method",
    "ModelError",
    "Movement",
    "MovementModel",
    "PaperMethod",
    "Prediction",
    "ProMP",
    "Stream",
    "cut_length",
    "demo_model_path",
    "five_sets",
    "interpolate",
    "leave_one_person_out",
    "load_dataset",
    "load_model",
    "make_method",
    "paper_sets",
    "resample",
    "table_set",
    "train_model",
    "write_dataset",
]
