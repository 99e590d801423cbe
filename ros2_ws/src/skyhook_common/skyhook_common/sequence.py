"""Where the next message of a stamped stream on a grid can be: one rule for every node.

The rig's per-step streams (road samples, states, commands) are stamped on a fixed grid
and arrive in order from one publisher. A message stamped where the stream cannot be
(another publisher's, a clock gone wrong) must be rejected without pushing the stream's
own messages out: checking a stamp only against the previous one would accept a single
message stamped 2 s ahead and then reject the 2 s of genuine messages behind it.

So a message at the next grid point is admitted. One further ahead on the grid is held:
either messages were lost (reliable transport makes this rare) or it is wrong. A held
message is admitted once a later one passes it (the gap was real), and rejected if the
stream reaches its stamp with a message of its own first; one still held when the stream
ends is dropped (a genuine last message after a loss is lost with it, a stray one far
ahead cannot be admitted). Messages off the grid, or at or before the last admitted
stamp, are rejected at once.
"""

from __future__ import annotations

import bisect

NOT_INCREASING = 'stamp_not_increasing'
OFF_GRID = 'stamp_off_grid'
OUT_OF_SEQUENCE = 'stamp_out_of_sequence'
TOO_FAR_AHEAD = 'stamp_too_far_ahead'
REPEATED = 'repeated'

#: messages held at most; one more is rejected as too far ahead
MAX_HELD = 10_000


class Offered:
    """What one offered message led to: messages admitted now, in stamp order, and rejections.

    `admitted` holds (stamp_ns, payload) pairs, possibly earlier held ones before this one;
    `rejected` holds (stamp_ns, payload, reason) triples, possibly an earlier held one
    that this message displaced; `repeated` is set when the message was the last admitted
    one again (same stamp, same payload).
    """

    __slots__ = ('admitted', 'rejected', 'repeated')

    def __init__(self, admitted=None, rejected=None, repeated: bool = False):
        self.admitted = [] if admitted is None else admitted
        self.rejected = [] if rejected is None else rejected
        self.repeated = repeated


class GridSequence:
    """The admission rule for one stream (module docstring).

    Args:
        period_ns: the grid spacing, ns; None to take it from the first two admitted stamps.
        max_held: how many messages ahead of the stream may be held.
    """

    def __init__(self, period_ns: int | None = None, max_held: int = MAX_HELD):
        if period_ns is not None and period_ns <= 0:
            raise ValueError(f'period_ns must be > 0, got {period_ns}')
        self._given_period_ns = period_ns
        self.period_ns = period_ns
        self.max_held = max_held
        self.last_ns: int | None = None
        self._last_payload = None
        self._origin_ns: int | None = None
        self._held_ns: list[int] = []
        self._held: dict[int, object] = {}

    @property
    def held(self) -> int:
        """Messages held ahead of the stream."""
        return len(self._held_ns)

    def reset(self) -> None:
        """Start again (a new run: the stream's stamps begin anew); held messages are dropped."""
        self.__init__(self._given_period_ns, self.max_held)

    def offer(self, stamp_ns: int, payload=None) -> Offered:
        """Offer the next message received; what it admits and rejects."""
        last = self.last_ns
        if not self._held_ns and last is not None and self.period_ns is not None \
                and stamp_ns == last + self.period_ns:        # the common case, once per step
            self.last_ns = stamp_ns
            self._last_payload = payload
            return Offered([(stamp_ns, payload)], _NONE_REJECTED)
        out = Offered()
        if last is not None and stamp_ns <= last:
            if stamp_ns == last and payload == self._last_payload:
                out.repeated = True
            else:
                out.rejected.append((stamp_ns, payload, NOT_INCREASING))
            return out
        if last is None or self.period_ns is None:
            # The first message, or the second where the grid is learned from it.
            if last is not None:
                self.period_ns = stamp_ns - last
            else:
                self._origin_ns = stamp_ns
            self._admit(stamp_ns, payload, out)
            return out
        if (stamp_ns - self._origin_ns) % self.period_ns:
            out.rejected.append((stamp_ns, payload, OFF_GRID))
            return out
        # Held messages this one passes were genuine: the stream had a gap before each.
        while self._held_ns and self._held_ns[0] < stamp_ns:
            held_ns = self._held_ns.pop(0)
            self._admit(held_ns, self._held.pop(held_ns), out)
        if stamp_ns == self.last_ns + self.period_ns:
            held = self._held.pop(stamp_ns, _NOTHING)
            if held is not _NOTHING:
                self._held_ns.remove(stamp_ns)
                if held != payload:
                    out.rejected.append((stamp_ns, held, OUT_OF_SEQUENCE))
            self._admit(stamp_ns, payload, out)
            return out
        if stamp_ns in self._held:
            if self._held[stamp_ns] != payload:
                out.rejected.append((stamp_ns, payload, OUT_OF_SEQUENCE))
            return out
        if len(self._held_ns) >= self.max_held:
            out.rejected.append((stamp_ns, payload, TOO_FAR_AHEAD))
            return out
        bisect.insort(self._held_ns, stamp_ns)
        self._held[stamp_ns] = payload
        return out

    def release_next(self) -> list:
        """Admit the earliest held message and those that follow it on the grid: the gap
        before it was real (a reader in lockstep calls this when its stream has stalled)."""
        out = Offered()
        while self._held_ns and (not out.admitted or self._held_ns[0] == self.last_ns + self.period_ns):
            held_ns = self._held_ns.pop(0)
            self._admit(held_ns, self._held.pop(held_ns), out)
        return out.admitted

    def drop_held(self) -> list:
        """Give up the held messages: (stamp_ns, payload) pairs, for the caller to count as rejected."""
        dropped = [(stamp_ns, self._held[stamp_ns]) for stamp_ns in self._held_ns]
        self._held_ns, self._held = [], {}
        return dropped

    def _admit(self, stamp_ns: int, payload, out: Offered) -> None:
        self.last_ns = stamp_ns
        self._last_payload = payload
        out.admitted.append((stamp_ns, payload))


_NOTHING = object()
_NONE_REJECTED = ()
