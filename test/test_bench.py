"""The benchmark's building blocks (the numbers themselves belong to `promp-predictor bench`)."""

from __future__ import annotations

import numpy as np

from promp_predictor.core.dtw import fastdtw_backend, fastdtw_backends
from promp_predictor.ros import bench
from promp_predictor.ros.bench_e2e import format_e2e, stream_for


def test_many_class_model_and_timing_tables() -> None:
    model = bench.many_class_model(6, per_class=4)
    assert len(model.classes) == 6 and model.n_basis == bench.N_BASIS
    x = bench.long_trajectory(80)
    default = bench.time_default(model, x, (10, 50), updates=5)
    euclid = bench.time_recompute("euclidean", model, x, (10, 50), repeats=5)
    for table in (default, euclid):
        assert list(table) == ["10", "50"]
        for s in table.values():
            assert s["count"] == 5 and 0 < s["p50"] <= s["p99"] <= s["max"]
    results = {"methods": {"default": {"6": default}, "euclidean": {"6": euclid},
                           "paper": {"6": euclid}},
               "paper_over_default": {"50": 2.0}, "default_growth_300_over_50": 1.0,
               "peak_rss_mb": bench.peak_rss_mb(),
               "fastdtw": {"backend": fastdtw_backend(), "template_len": 80, "observed": 50,
                           "call_ms": bench.time_fastdtw(x, x[:50], repeats=2)}}
    text = bench.format_results(results)
    assert "paper/default" in text and text.count("\n") >= 8
    assert f"fastdtw in use: {fastdtw_backend()}; one 80x50x3 call: pure " in text
    assert set(results["fastdtw"]["call_ms"]) == set(fastdtw_backends())


def test_end_to_end_stream_is_sampled_at_the_asked_rate() -> None:
    stream = stream_for(6.0, 1000.0)
    assert np.allclose(np.diff(stream.t), 0.001) and stream.t[-1] < 6.0
    assert stream.segments and all(end <= stream.t[-1] for _, end, _ in stream.segments)
    run = {"poses": 10, "received": 9, "latency_ms": {"p50": 1.0, "p99": 2.0, "max": 3.0},
           "predictions_per_s": 50.0, "never_classified": 0, "node_cpu_percent": 10.0,
           "node_rss_mb_start": 100.0, "node_rss_mb_end": 101.0, "answered_poses": 7,
           "stream_predictions": 7, "missed": 0}
    text = format_e2e({"method": "default", "duration_s": 6.0, "runs": {"100": run}})
    assert "never classified" in text and "100" in text and "7/7" in text
