"""The ``promp-predictor`` command's argparse types for numbers: a value out of its range is
a usage error naming it (exit 2) before anything is read or computed."""

from __future__ import annotations

import argparse
import math

from promp_predictor.constants import MAX_RATE_HZ


def whole_number(low: int, high: int):
    """An argparse type: an integer in [``low``, ``high``]."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or not low <= value <= high:
            raise argparse.ArgumentTypeError(
                f"must be a whole number from {low} to {high}, got {text!r}")
        return value

    return parse


def number_in(low: float, high: float, above_low: bool = False):
    """An argparse type: a finite number in [``low``, ``high``] (``(low, high]`` with
    ``above_low``)."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        ok = (low < value if above_low else low <= value) and value <= high
        if not ok:
            bracket = "(" if above_low else "["
            raise argparse.ArgumentTypeError(
                f"must be a number in {bracket}{low:g}, {high:g}], got {text!r}")
        return value

    return parse


sample_rate = number_in(0.0, MAX_RATE_HZ, above_low=True)  # Hz


def number_list(high: float):
    """An argparse type: a comma list of one or more numbers in (0, ``high``]."""
    def parse(text: str) -> list[float]:
        try:
            values = [float(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a comma list") from None
        if not values or any(not 0.0 < v <= high for v in values):
            raise argparse.ArgumentTypeError(f"values must be in (0, {high:g}], got {text!r}")
        return values

    return parse


fraction_list = number_list(1.0)  # of a movement observed
rate_list = number_list(MAX_RATE_HZ)  # Hz


def png_path(text: str) -> str:
    """An argparse type: a file name ending in ``.png`` (matplotlib would write a PNG under
    any name, ``acc`` without one)."""
    if not text.lower().endswith(".png"):
        raise argparse.ArgumentTypeError(f"must be a .png file name, got {text!r}")
    return text
