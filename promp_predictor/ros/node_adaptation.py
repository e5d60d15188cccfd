"""The node's adaptation to the person (parameter ``adapt``, service ``~/adapt_reset``).

The pose callback tells ``pose`` about every accepted pose; when the segmenter starts a new
movement, the one that ended goes to ``online.adapting.AdaptationWorker``'s thread, which labels
it, adapts the model and builds its method off the executor thread. A guard condition brings
the result back to the executor as soon as it is built, which swaps it in as the active model
for the next pose (``model_swap`` does the same for a reload): no prediction waits for it.
``~/adapt_reset`` (``std_srvs/srv/Trigger``) goes back to the base model (a new person); so
does a new model, a new method, or a change of an ``adapt*`` parameter or ``targets_path``.
``/diagnostics`` shows ``adapt_*`` counts: movements adapted on, refused (and why), resets.
"""

from __future__ import annotations

import threading

from std_srvs.srv import Trigger

from promp_predictor.core.model_loading import ActiveModel
from promp_predictor.online.adapting import AdaptationWorker, OnlineAdaptation
from promp_predictor.ros.model_swap import waker

ADAPT_PARAMS = ("adapt", "adapt_min_probability", "targets_path", "onset_distance")


class NodeAdaptation:
    """Adaptation of ``node``'s active model (its ``_active``) from ``base`` on; ``values``:
    the node's parameter values."""

    def __init__(self, node, values: dict, base: ActiveModel) -> None:
        self._node = node
        self._lock = threading.Lock()
        self._result: tuple | None = None
        self._last: tuple[int, object] | None = None  # newest movement id and its points
        self._worker = AdaptationWorker(self._built)
        self._wake = waker(node.create_guard_condition(self._swap_in))
        self._service = node.create_service(Trigger, "~/adapt_reset", self._on_reset)
        self._values = values
        self.rebase(base)

    def rebase(self, base: ActiveModel, values: dict | None = None) -> None:
        """Start over from ``base`` (a new model or parameters): the active model is it."""
        self._values = values or self._values
        self.base, self._last = base, None
        v = self._values
        adaptation = None
        if v["adapt"]:
            targets = None
            if v["targets_path"]:
                from promp_predictor.recordings.targets import load_targets

                targets = load_targets(v["targets_path"])
            adaptation = OnlineAdaptation(base.model, base.method_name,
                                          v["adapt_min_probability"], targets,
                                          v["onset_distance"])
        self._worker.set_base(adaptation)
        self._node._active = base

    def configure(self, values: dict, old: dict) -> None:
        """After a parameter change: start over if an adaptation parameter changed."""
        changed = any(values[n] != old[n] for n in ADAPT_PARAMS)
        self._values = values  # the node's new values (a new dict at every change)
        if changed:
            self.rebase(self.base, values)

    def pose(self, segmenter) -> None:
        """After each accepted pose: a movement that ended goes to the worker."""
        if not self._values["adapt"]:
            return
        last = self._last
        if last is not None and segmenter.movement_id != last[0]:
            self._worker.finished(last[1], self._node._active.method, self.base)
            self._last = None
        if segmenter.ready:
            self._last = (segmenter.movement_id, segmenter.points())

    def _built(self, tag, method) -> None:  # the worker's thread
        with self._lock:
            self._result = (tag, method)
        self._wake()

    def _swap_in(self) -> None:  # the executor thread
        with self._lock:
            result, self._result = self._result, None
        if result is None or result[0] is not self.base:
            return  # a model or parameters changed since
        built = result[1]
        if isinstance(built, Exception):
            self._node._error("adaptation", "adaptation_errors", built)
            return
        b = self.base
        self._node._active = b if built is None else ActiveModel(
            b.path, b.method_name, built.model_, built, b.model_path)

    def _on_reset(self, _request, response):
        self._worker.reset(self.base)
        response.success = True
        response.message = "back to the base model" + ("" if self._values["adapt"] else
                                                       " (adapt is off)")
        return response

    def values(self) -> dict:
        """The ``adapt_*`` values of ``/diagnostics``."""
        counts = self._worker.counts()
        adapted = self._node._active.model.metadata.get("adapted", {})
        return {"adapt": self._values["adapt"], "adapt_movements": adapted.get("movements", 0),
                **{f"adapt_{k.replace(' ', '_')}": v for k, v in sorted(counts.items())}}

    def close(self) -> None:
        self._worker.close()
