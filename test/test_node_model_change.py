"""The node's model changes in-process (its own rclpy context and DDS domain, on loopback): a
method set together with a model file applies to that model, and a model whose method cannot be
built leaves the running one and sets the parameters back to it."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
import rclpy
import test_node_faults
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from promp_predictor.core import MovementModel, model_loading
from promp_predictor.ros.node import PredictorNode

models = test_node_faults.models  # the table and five-trajectory model files


@pytest.fixture(params=["table", "demo"])
def running(request: pytest.FixtureRequest, domain_id: int, models: dict[str, Path]):
    """The node in-process, with the table model or with model_path "" (the demo model)."""
    context = Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    path = str(models["table"]) if request.param == "table" else ""
    node = PredictorNode(context=context, parameter_overrides=[
        Parameter("model_path", value=path)])
    node.start()
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        node.stop()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def spin_until(executor: SingleThreadedExecutor, cond, what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        executor.spin_once(timeout_sec=0.05)


def test_a_method_set_with_a_model_file_applies_to_that_model(
        running, models: dict[str, Path]) -> None:
    node, executor = running
    five = str(models["five"])
    results = node.set_parameters([Parameter("model_path", value=five),
                                   Parameter("method", value="euclidean")])
    assert all(r.successful for r in results), results
    spin_until(executor, lambda: node._active.path == five
               and node._active.method_name == "euclidean", "five under euclidean")
    assert node.get_parameter("model_path").value == five
    assert node.get_parameter("method").value == "euclidean"


def test_a_model_whose_method_cannot_be_built_is_set_back(
        running, monkeypatch: pytest.MonkeyPatch) -> None:
    node, executor = running
    real = model_loading.make_method

    def make(name: str, model: MovementModel):
        if name == "paper":
            raise ZeroDivisionError("division by zero")
        return real(name, model)

    monkeypatch.setattr(model_loading, "make_method", make)
    logged: list[str] = []
    real_logger = node.get_logger()

    class Logger:  # the node's logger, its error lines kept
        def error(self, text: str) -> None:
            logged.append(text)
            real_logger.error(text)

        def __getattr__(self, name: str):
            return getattr(real_logger, name)

    monkeypatch.setattr(node, "get_logger", Logger)
    table, param = node._active.path, node.get_parameter("model_path").value
    (result,) = node.set_parameters([Parameter("method", value="paper")])
    assert result.successful  # the file reads; the build fails off the executor thread
    spin_until(executor, lambda: node._stats.total("model_errors") == 1, "the error")
    assert logged == ["model failed (1 so far): ModelError: the paper method cannot be built "
                      "with this model: ZeroDivisionError: division by zero"]
    assert node._active.path == table and node._active.method_name == "default"
    assert node.get_parameter("method").value == "default"
    assert node.get_parameter("model_path").value == param  # as set: "" stays ""
    # a later method change applies to the model that runs
    (result,) = node.set_parameters([Parameter("method", value="euclidean")])
    assert result.successful
    spin_until(executor, lambda: node._active.method_name == "euclidean", "euclidean")
    assert node._active.path == table


def test_a_failed_build_behind_a_newer_change_sets_nothing_back(
        running, monkeypatch: pytest.MonkeyPatch) -> None:
    """The failure of an older change arrives while a newer one is being built: the parameters
    keep naming the newer one, which is swapped in."""
    node, executor = running
    real = model_loading.make_method

    def make(name: str, model: MovementModel):
        if name == "paper":
            raise ZeroDivisionError("division by zero")
        time.sleep(1.0)  # the newer change is still being built when the failure is taken
        return real(name, model)

    monkeypatch.setattr(model_loading, "make_method", make)
    (result,) = node.set_parameters([Parameter("method", value="paper")])
    assert result.successful
    deadline = time.monotonic() + 30.0
    while node._swap._result is None:  # failed on the builder; not yet taken (no spin)
        assert time.monotonic() < deadline, "the build did not fail"
        time.sleep(0.01)
    (result,) = node.set_parameters([Parameter("method", value="euclidean")])
    assert result.successful
    spin_until(executor, lambda: node._active.method_name == "euclidean", "euclidean")
    assert node._stats.total("model_errors") == 1
    assert node.get_parameter("method").value == "euclidean"


def test_a_prediction_of_a_swapped_out_model_is_not_published(
        running, models: dict[str, Path]) -> None:
    """A snapshot the worker takes after a model swap, made with a model of other classes: its
    probabilities follow classes that ``~/classes`` no longer says, so it is dropped and counted
    (``stale_predictions``), not published. One of the same classes (the same file reloaded,
    as ``soak`` does every 10 s) is published."""
    import numpy as np

    from promp_predictor.core import make_method
    from promp_predictor.online import Snapshot

    node, executor = running
    other = make_method("euclidean", MovementModel.load(models["five"]))
    same = make_method("euclidean", node._active.model)  # not the active method object
    before = node._stats.total("predictions")
    points = np.linspace([0.0, 0.0, 0.0], [0.2, 0.1, 0.0], 20)
    node._slot.put(Snapshot(1, points, 1, other, 0.0, "world", None))
    spin_until(executor, lambda: node._stats.total("stale_predictions") == 1, "the drop")
    assert node._stats.total("predictions") == before
    node._slot.put(Snapshot(1, points, 2, same, 0.0, "world", None))
    spin_until(executor, lambda: node._stats.total("predictions") == before + 1, "a prediction")
    assert node._stats.total("stale_predictions") == 1
