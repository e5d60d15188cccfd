"""The messages queued behind the one a subscription callback got, taken in that callback.

rclpy's executor takes one message per round, and a round costs about 1 ms of its bookkeeping:
at 1000 Hz the poses then wait in the DDS queue, up to its depth (100 ms for the node's). A
callback that takes the queued ones itself (``take_message``, as the executor does) keeps up.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

from rclpy.exceptions import InvalidHandle
from rclpy.subscription import Subscription

DRAIN_MAX = 64
"""At most this many taken in one callback: the executor's other work (timers, parameter
calls) still gets its turn."""


def queued(sub: Subscription, count: Callable[[str], None], limit: int = DRAIN_MAX
           ) -> Iterator[object]:
    """The messages waiting in ``sub``'s queue, oldest first, up to ``limit``; ``count`` is
    told ``queued_taken`` for each, and ``callback_errors`` for one that cannot be taken (the
    rest are then left to the executor)."""
    handle = sub.handle
    for _ in range(limit):
        try:
            with handle:
                taken = handle.take_message(sub.msg_type, sub.raw)
        except InvalidHandle:  # destroyed at shutdown: nothing more to take
            return
        except Exception:  # e.g. a message that does not deserialise
            count("callback_errors")
            return
        if taken is None:
            return
        count("queued_taken")
        yield taken[0]
