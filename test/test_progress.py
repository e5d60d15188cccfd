"""Progress bars: drawn on a terminal, at most once a second; silent off one and with --quiet."""

from __future__ import annotations

import io

from promp_predictor.cli import progress
from promp_predictor.core import evaluate
from promp_predictor.core.model import MovementModel


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_bar_on_a_terminal_shows_done_total_elapsed_and_eta() -> None:
    screen = Terminal()
    with progress.bar(10, "replay", stream=screen) as advance:
        advance(4)
    text = screen.getvalue()
    assert "replay: 0/10 poses" in text and "elapsed" in text and "ETA" in text


def test_bar_is_silent_off_a_terminal_and_when_quiet() -> None:
    for screen, quiet in ((io.StringIO(), False), (Terminal(), True)):
        assert not progress.enabled(quiet, screen)
        with progress.bar(10, "stream", stream=screen, quiet=quiet) as advance:
            advance(10)
        assert screen.getvalue() == ""


def test_evaluate_reports_every_movement(table_model: MovementModel, table_test) -> None:
    done: list[int] = []
    serial = evaluate.evaluate(table_model, table_test, ["euclidean", "default"],
                               (1.0, 0.5), advance=done.append)
    assert sum(done) == 2 * len(table_test)
    done.clear()
    parallel = evaluate.evaluate(table_model, table_test, ["euclidean", "default"],
                                 (1.0, 0.5), jobs=2, advance=done.append)
    assert sum(done) == 2 * len(table_test) and len(done) > 2
    assert parallel == serial


def test_evaluate_quiet_prints_nothing_on_stderr(tmp_path, table_model: MovementModel,
                                                 table_test, capsys) -> None:
    from promp_predictor.cli import main
    from promp_predictor.core.dataset import write_dataset

    write_dataset(tmp_path / "test", table_test)
    table_model.save(tmp_path / "model.npz")
    assert main(["evaluate", str(tmp_path / "test"), "--model", str(tmp_path / "model.npz"),
                 "--methods", "euclidean", "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert "euclidean" in out and err == ""
