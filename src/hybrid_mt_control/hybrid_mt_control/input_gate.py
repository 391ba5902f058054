"""What a node lets in from its input topics, ROS-free (docs/safety.md, "Input that is not the
loop's"): the checks every node makes before a message costs it more than a comparison, and
the count of what it dropped.

A flood (a bag played on the live graph, a node gone wrong, a test injector) must not take
the control period: the checks here are O(1) per message, and their order puts the cheapest
first, so a replayed or duplicated message is dropped before it is decoded any further.
Times are plain floats of a monotonic clock and stamps (sec, nanosec) tuples, passed in.
"""

from __future__ import annotations

import struct


def topic_key(topic: str) -> str:
    """/hmt/axis_command -> axis_command (the /diagnostics key suffix)."""
    return topic.rsplit("/", 1)[-1]


class RejectionLog:
    """Input a node dropped: counts per topic (``rejected_<topic>``), duplicates (a copy of a
    message already taken: not a fault, and not logged), and the last reason."""

    def __init__(self, topics) -> None:
        self.by_topic = {topic_key(t): 0 for t in topics}
        self.total = 0
        self.duplicates = 0
        self.last = ""

    def reject(self, topic: str, why: str) -> str:
        key = topic_key(topic)
        self.by_topic[key] = self.by_topic.get(key, 0) + 1
        self.total += 1
        self.last = why
        return why

    def duplicate(self) -> None:
        self.duplicates += 1

    def values(self) -> dict:
        """The /diagnostics key-value pairs."""
        out = {f"rejected_{k}": str(v) for k, v in self.by_topic.items()}
        out["duplicates_dropped"] = str(self.duplicates)
        out["last_rejection"] = self.last
        return out


def stamp_key(stamp) -> tuple[int, int]:
    return int(stamp.sec), int(stamp.nanosec)


def stamp_s(key: tuple[int, int]) -> float:
    return key[0] + key[1] * 1e-9


class StampOrder:
    """A stream whose stamps must increase (the driver's readings, the controller's commands): a
    sample stamped at or before the last one taken is stale (a replay, a duplicate). With
    ``repeat_ok`` a sample stamped exactly as the last one is in order too (the driver: a
    command re-sent for its instant; last write wins)."""

    def __init__(self, repeat_ok: bool = False) -> None:
        self.repeat_ok = repeat_ok
        self.last: tuple[int, int] | None = None

    def refusal(self, key: tuple[int, int]) -> str:
        """'' if a sample stamped ``key`` is in order, else why not (:meth:`taken` then records
        it, once its content has passed too)."""
        last = self.last
        if last is None or key > last or (key == last and self.repeat_ok):
            return ""
        return f"stale: stamped {stamp_s(key):.6f} s, not after the last {stamp_s(last):.6f} s"

    def taken(self, key: tuple[int, int]) -> None:
        self.last = key


class ResendLimit:
    """A node answers a repeated request (the lockstep driver re-sends an instant while it waits)
    by sending its answer again, at most once per ``interval_s`` per key: a flood of repeats
    must not become a flood downstream."""

    def __init__(self, interval_s: float, keep: int = 8) -> None:
        self.interval_s, self.keep = interval_s, keep
        self.sent_at: dict[int, float] = {}

    def allow(self, key: int, now_s: float) -> bool:
        last = self.sent_at.get(key)
        if last is not None and now_s - last < self.interval_s:
            return False
        self.sent_at[key] = now_s
        if len(self.sent_at) > self.keep:
            del self.sent_at[min(self.sent_at)]
        return True


def reference_window_refusal(step: int, keep_from: int, window: int) -> str:
    """A reference sample is kept only from ``keep_from`` (the sample in use, or where HOLD
    began, less one) to ``window`` samples on: behind it it is stale, beyond it it cannot be
    the generator's (which publishes a few ahead) and would only grow the cache."""
    if step < keep_from:
        return f"step_index {step} is behind the samples in use (from {keep_from})"
    if step >= keep_from + window:
        return f"step_index {step} is {window} or more samples ahead of {keep_from}"
    return ""


def cdr_header(raw: bytes, with_step: bool = True):
    """``(stamp key, frame_id, step_index)`` of a serialized message (CDR, as a raw subscription
    hands it over) that starts with a std_msgs/Header, followed, ``with_step``, by a uint32
    (the step_index of every hybrid_mt_msgs stream; else None). Read in place: a copy to drop
    costs well under a microsecond instead of the 26-54 us of decoding it (measured here).
    None when ``raw`` is too short for it."""
    if len(raw) < 16:
        return None
    order = "<" if raw[1] & 1 else ">"  # encapsulation 0x0001: little-endian CDR
    sec, nanosec, length = struct.unpack_from(order + "iII", raw, 4)
    end = 16 + length
    if length == 0 or end > len(raw):
        return None
    frame_id = raw[16 : end - 1].decode("utf-8", "replace")
    step = None
    if with_step:
        at = 4 + ((end - 4 + 3) & ~3)  # uint32 alignment, counted from the encapsulation's end
        if at + 4 > len(raw):
            return None
        (step,) = struct.unpack_from(order + "I", raw, at)
    return (sec, nanosec), frame_id, step
