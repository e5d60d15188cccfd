"""The ROS 2 side, the only layer that imports rclpy: the node (``ros2 run promp_predictor node``),
its outputs, parameters and diagnostics, the robot node (``assist``), the replay of a bag over
DDS, the benchmarks and the soak. Importing this package imports no rclpy; its names do, when
first used."""

from __future__ import annotations

from promp_predictor.lazy_exports import lazy_exports

_EXPORTS = {
    "AssistNode": "assist",
    "run_assist": "assist",
    "PredictorNode": "node",
    "main": "node",
    "ReplayError": "replay",
    "replay_bag": "replay",
    "run": "bench",
    "run_e2e": "bench_e2e",
    "run_e2e_bag": "bench_e2e",
    "run_soak": "soak",
}
__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
