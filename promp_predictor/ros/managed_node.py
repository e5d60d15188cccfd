"""The managed (lifecycle) variant of the node: ``ros2 run promp_predictor lifecycle_node``.

The same node (``node.PredictorNode``: its name, parameters, topics and behaviour), brought up
through the lifecycle transitions a lifecycle manager (or ``ros2 lifecycle set``) drives over
the ``lifecycle_msgs`` services (``~/change_state``, ``~/get_state``, ...):

- **configure**: the parameters read and checked, the model loaded and checked, the publishers
  made (lifecycle publishers: silent until active) and the worker started. A bad parameter or a
  model that does not load fails the transition, with the reason logged; the node stays
  unconfigured, and a ``model_path`` set meanwhile is read by the next configure.
- **activate**: the pose subscription made (its QoS overrides read then), ``~/classes`` latched,
  ``/diagnostics`` and every output live.
- **deactivate**: the pose subscription and the diagnostics gone, nothing published; the
  movement under way is dropped and a standing commitment released first.
- **cleanup**: the threads joined, the publishers and services destroyed, the model let go.
- **shutdown**: from any state, as cleanup.

With the parameter ``autostart`` true (default false) the node configures and activates itself
at start, for bring-up without a manager; a failing configure then exits with code 1, as the
plain node does.
"""

from __future__ import annotations

import sys

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from promp_predictor.ros.node import PredictorNode, StartupError
from promp_predictor.ros.node import main as run_node
from promp_predictor.ros.parameters import declare_parameters

AUTOSTART = "autostart"


class ManagedPredictorNode(PredictorNode, LifecycleNode):
    """``PredictorNode``'s configure, activate, deactivate and cleanup as lifecycle
    transitions."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self._autostart = bool(self.declare_parameter(AUTOSTART, False, ParameterDescriptor(
            description="configure and activate at start, without a lifecycle manager",
            read_only=True)).value)
        self._autostarted = False  # configured by autostart, before the state machine's turn
        self._failure = ""  # why the last transition failed
        try:  # declared now, so that `ros2 param` sees and sets them before configure
            declare_parameters(self, extra=self._extra_parameters())
        except ValueError:
            pass  # a bad value: configure fails with the reason (and it can be set meanwhile)

    def _extra_parameters(self) -> set[str]:
        return {AUTOSTART}

    def bring_up(self) -> None:
        """With ``autostart``: configure and activate, or raise StartupError with the reason;
        else wait for a manager."""
        if not self._autostart:
            self.get_logger().info("unconfigured: waiting for a lifecycle manager "
                                   "(ros2 lifecycle set <node> configure)")
            return
        self.configure()
        self._autostarted = True
        self.trigger_configure()  # the state machine follows (configure is then a no-op)
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            raise StartupError(self._failure)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        if not self._autostarted:
            try:
                self.configure()
            except StartupError as exc:
                self.get_logger().error(f"configure failed: {exc}")
                return TransitionCallbackReturn.FAILURE
        self._autostarted = False  # autostart's configure is taken once
        return super().on_configure(state)

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.activate()
        except StartupError as exc:
            self._failure = f"activate failed: {exc}"
            if not self._autostart:  # (with autostart: the one fatal line)
                self.get_logger().error(self._failure)
            return TransitionCallbackReturn.FAILURE
        result = super().on_activate(state)  # the publishers live
        self._publish.classes(self._active.classes)  # latched for who comes from now on
        return result

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.deactivate()
        return super().on_deactivate(state)  # the publishers silent

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.cleanup()
        return super().on_cleanup(state)

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self._sub is not None:
            self.deactivate()
        if self._made:
            self.cleanup()
        return super().on_shutdown(state)

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().error(f"error in a transition from {state.label}: cleaning up")
        return self.on_shutdown(state)


def main(args: list[str] | None = None, interrupted: list | None = None) -> int:
    """Run the managed node until SIGINT/SIGTERM (``node.main``'s exit codes)."""
    return run_node(args, interrupted, make_node=ManagedPredictorNode)


if __name__ == "__main__":
    sys.exit(main())
