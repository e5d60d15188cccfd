"""``ros.queued``: the messages queued behind a callback's, taken in order, bounded, and a
failure counted rather than raised (a fake subscription: no DDS)."""

from __future__ import annotations

from collections import Counter

import pytest
from rclpy.exceptions import InvalidHandle

from promp_predictor.ros.queued import queued


class FakeHandle:
    def __init__(self, items: list) -> None:
        self.items = items
        self.entered = 0

    def __enter__(self) -> None:
        self.entered += 1

    def __exit__(self, *exc) -> None:
        return None

    def take_message(self, msg_type, raw):
        if not self.items:
            return None
        item = self.items.pop(0)
        if isinstance(item, Exception):
            raise item
        return (item, {"publication_sequence_number": 0})


class FakeSub:
    msg_type, raw = object, False

    def __init__(self, items: list) -> None:
        self.handle = FakeHandle(items)


def test_takes_what_is_queued_in_order_and_counts_it() -> None:
    counts: Counter[str] = Counter()
    sub = FakeSub(["a", "b", "c"])
    assert list(queued(sub, lambda name: counts.update([name]))) == ["a", "b", "c"]
    assert counts == Counter({"queued_taken": 3})


def test_takes_at_most_the_limit_and_leaves_the_rest_queued() -> None:
    counts: Counter[str] = Counter()
    sub = FakeSub(list(range(10)))
    assert list(queued(sub, lambda name: counts.update([name]), limit=4)) == [0, 1, 2, 3]
    assert sub.handle.items == [4, 5, 6, 7, 8, 9]


@pytest.mark.parametrize(("error", "counted"), [(InvalidHandle("gone"), {}),
                                                (RuntimeError("bad CDR"),
                                                 {"callback_errors": 1})])
def test_a_failed_take_ends_the_drain_and_is_counted_unless_at_shutdown(
        error: Exception, counted: dict) -> None:
    counts: Counter[str] = Counter()
    sub = FakeSub(["a", error, "b"])
    assert list(queued(sub, lambda name: counts.update([name]))) == ["a"]
    assert counts == Counter({"queued_taken": 1, **counted})
    assert sub.handle.items == ["b"]
