"""Which messages of the graph's step streams the recorder keeps (ROS-free, unit-tested).

The lockstep graph re-sends what it already sent for a step while the driver waits (the driver
re-sends instant n every ``lockstep_resend_s`` of wall time; the generator answers a repeated
/clock with sample n, the controller and the splitter their output for step n:
docs/card-driver-contract.md section 3). A re-send is the same message again, field for field,
with the same stamp. A bag keeps one message per step: a message whose stamp is not after the
last one kept on its topic and equal to one kept at that stamp is a re-send, not recorded, and
counted. Equal, not byte-equal: two serialisations of equal messages can differ in their CDR
padding bytes (measured: re-sent references differed in bytes 46-51, the padding before the
first float64). Anything else is recorded, also a message with an old stamp and new content
(counted as ``not_increasing``: e.g. a HOLD state published at the stamp of the last period),
so nothing the graph said is silently lost.
"""

from __future__ import annotations

from dataclasses import dataclass, field

#: Stamps remembered per topic (with the messages kept at them): more than the generator's
#: lookahead (<= 50) and than any re-send's distance behind the newest sample.
STAMPS_KEPT = 1000

KEEP = "keep"
RESENT = "resent"


@dataclass
class StreamCounts:
    recorded: int = 0
    resent: int = 0  # re-sends of a message already recorded: not recorded
    not_increasing: int = 0  # recorded, though stamped at or before the last one kept


@dataclass
class _Stream:
    last: tuple[int, int] | None = None
    kept: dict[tuple[int, int], list[object]] = field(default_factory=dict)
    counts: StreamCounts = field(default_factory=StreamCounts)


class StepStreamFilter:
    """Per topic: keep a message unless it is a re-send of one already kept (see the module)."""

    def __init__(self, stamps_kept: int = STAMPS_KEPT) -> None:
        if stamps_kept < 1:
            raise ValueError(f"stamps_kept is {stamps_kept}, must be at least 1")
        self.stamps_kept = stamps_kept
        self.streams: dict[str, _Stream] = {}

    def admit(self, topic: str, stamp: tuple[int, int], message: object) -> str:
        """KEEP (record it) or RESENT (equal to one kept at ``stamp``: leave it out)."""
        stream = self.streams.setdefault(topic, _Stream())
        if stream.last is not None and stamp <= stream.last:
            if any(message == other for other in stream.kept.get(stamp, ())):
                stream.counts.resent += 1
                return RESENT
            stream.counts.not_increasing += 1
        else:
            stream.last = stamp
        stream.kept.setdefault(stamp, []).append(message)
        if len(stream.kept) > self.stamps_kept:
            del stream.kept[next(iter(stream.kept))]  # the oldest stamp
        stream.counts.recorded += 1
        return KEEP

    def counts(self, topic: str) -> StreamCounts:
        stream = self.streams.get(topic)
        return stream.counts if stream is not None else StreamCounts()
