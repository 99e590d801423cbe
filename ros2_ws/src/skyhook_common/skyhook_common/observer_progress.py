"""How far the rig's observers are behind the plant, from their progress reports (no rclpy).

An observer (the recorder, the analysis) publishes, now and then, the stamp of the newest
/plant/state it has handled (design.md: /rig/observer_progress). The plant keeps the
newest report of each observer here and asks how far the slowest one is behind its own
sim time: in lockstep it holds while that lag is above its bound, so no observer falls
further behind than the topics' history depth allows; in realtime it reports the lag.
An observer that reports no progress for `stall_timeout_s` while it is behind is no
longer waited for (it may have died; it is counted and named), until it reports again.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class _Observer:
    stamp_ns: int
    seen_s: float
    stalled: bool = False


class ObserverProgress:
    """The newest progress stamp of each observer, and the lag of the slowest.

    Args:
        stall_timeout_s: wall time without progress after which a lagging observer is
            no longer waited for.
    """

    def __init__(self, stall_timeout_s: float = 30.0):
        self.stall_timeout_s = stall_timeout_s
        self._observers: dict[str, _Observer] = {}
        self.stalls = 0

    def update(self, name: str, stamp_ns: int, now_s: float) -> None:
        """An observer's report: it has handled the plant's states up to stamp_ns."""
        observer = self._observers.get(name)
        if observer is None:
            self._observers[name] = _Observer(stamp_ns, now_s)
        elif stamp_ns != observer.stamp_ns:     # progress (or a new run): it is live again
            observer.stamp_ns, observer.seen_s, observer.stalled = stamp_ns, now_s, False

    def slowest(self, t_ns: int, now_s: float) -> tuple[str, int] | None:
        """(name, lag in ns) of the observer furthest behind t_ns that is still waited for."""
        worst = None
        for name, observer in self._observers.items():
            lag_ns = t_ns - observer.stamp_ns
            if lag_ns > 0 and not observer.stalled and now_s - observer.seen_s > self.stall_timeout_s:
                observer.stalled = True
                self.stalls += 1
            if observer.stalled:
                continue
            if worst is None or lag_ns > worst[1]:
                worst = (name, lag_ns)
        return worst

    def lag_ns(self, t_ns: int, now_s: float) -> int:
        """How far the slowest observer waited for is behind t_ns (0 when none is)."""
        worst = self.slowest(t_ns, now_s)
        return max(0, worst[1]) if worst else 0

    @property
    def stalled(self) -> list[str]:
        return sorted(name for name, observer in self._observers.items() if observer.stalled)

    @property
    def names(self) -> list[str]:
        return sorted(self._observers)
