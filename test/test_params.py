"""The one parameter schema (promp_predictor.core.params) and what is checked against it."""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import pytest
import yaml

from promp_predictor.constants import NODE_NAME
from promp_predictor.core import METHODS
from promp_predictor.core.params import DEFAULT_PARAMS, PARAMS, check_params, check_value
from promp_predictor.online import load_params
from promp_predictor.online.segmenter import SEGMENTER_PARAMS, SegmenterConfig

REPO = Path(__file__).resolve().parents[1]


def test_params_yaml_is_the_schema() -> None:
    """config/params.yaml lists every parameter, in schema order, at its default and type."""
    data = yaml.safe_load((REPO / "config" / "params.yaml").read_text())
    values = data[f"/**/{NODE_NAME}"]["ros__parameters"]
    assert list(values) == list(PARAMS)
    for name, spec in PARAMS.items():
        assert type(values[name]) is spec.type, name
        assert values[name] == spec.default, name
    assert load_params(REPO / "config" / "params.yaml") == DEFAULT_PARAMS


def test_every_spec_is_complete() -> None:
    for name, spec in PARAMS.items():
        assert spec.name == name and spec.description
        assert spec.check(spec.default) is None, name
        if spec.type in (int, float):
            assert spec.low is not None and spec.high is not None, name
            assert spec.low <= spec.default <= spec.high
    assert PARAMS["method"].choices() == tuple(METHODS)


def test_segmenter_config_takes_its_defaults_and_rules_from_the_schema() -> None:
    config = SegmenterConfig()
    assert SEGMENTER_PARAMS == tuple(f.name for f in fields(SegmenterConfig))[1:]
    assert all(getattr(config, n) == DEFAULT_PARAMS[n] for n in SEGMENTER_PARAMS)
    for name, bad in (("reset_time", 0.0), ("max_gap", 61.0), ("min_points", 0),
                      ("max_points", 2), ("onset_distance", -1.0), ("max_speed", math.nan)):
        with pytest.raises(ValueError, match=name):
            SegmenterConfig(**{name: bad})
    with pytest.raises(ValueError, match="max_points"):
        SegmenterConfig(min_points=10, max_points=5)
    with pytest.raises(ValueError, match="rate_hz"):
        SegmenterConfig(rate_hz=0.0)


@pytest.mark.parametrize("name, value, words", [
    ("threshold", 1.5, "threshold must be in"), ("threshold", math.nan, "threshold must be in"),
    ("threshold", "0.5", "threshold must be a number"), ("min_points", 2.5, "an integer"),
    ("min_points", True, "min_points must be an integer"), ("method", "svm", "must be one of"),
    ("frame_id", 3, "must be a string"), ("reset_distance", 0.0, "must be > 0"),
    ("max_gap", 0.005, "max_gap must be in [0.05"), ("reset_time", 0.01, "reset_time must be in"),
])
def test_check_value_says_why(name: str, value: object, words: str) -> None:
    reason = check_value(name, value)
    assert reason and words in reason and name in reason


def test_check_params_names_where_and_converts_ints() -> None:
    out = check_params({"threshold": 1, "max_gap": 2}, "here")
    assert out["threshold"] == 1.0 and isinstance(out["threshold"], float)
    assert isinstance(out["max_gap"], float) and out["method"] == "default"
    with pytest.raises(ValueError, match="here: unknown parameter"):
        check_params({"speed": 1}, "here")
    with pytest.raises(ValueError, match="here: parameter threshold"):
        check_params({"threshold": 2.0}, "here")
    assert check_params({"x": object}, "here", extra_keys=("x",))["x"] is object


def test_yaml_files_refuse_a_key_twice_but_keep_merges() -> None:
    import yaml

    from promp_predictor.yaml_unique import safe_load_unique

    assert safe_load_unique("a: &x {b: 1, c: 2}\nd:\n  <<: *x\n  c: 3\n") == {
        "a": {"b": 1, "c": 2}, "d": {"b": 1, "c": 3}}
    for text, problem, line in (("a: 1\nb: 2\na: 3\n", "key 'a' given twice", 3),
                                ("? [1, 2]\n: 3\n", "unhashable key [1, 2]", 1)):
        with pytest.raises(yaml.YAMLError) as err:
            safe_load_unique(text)
        assert err.value.problem == problem and err.value.problem_mark.line + 1 == line
