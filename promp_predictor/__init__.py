"""promp_predictor: goal and path prediction of human reaching movements with ProMPs."""

__version__ = "0.1.0"
