"""Stage timing through an explicit hook: code that has stages takes an optional :class:`StageClock`."""

from __future__ import annotations

import time
from collections.abc import Iterable, Iterator
from contextlib import AbstractContextManager, contextmanager, nullcontext


class StageClock:
    """Seconds per named stage, summed until :meth:`take` hands them over and starts again at zero.

    >>> clock = StageClock(["detect"])
    >>> with clock.stage("detect"):
    ...     pass
    >>> sorted(clock.take())
    ['detect']
    """

    def __init__(self, stages: Iterable[str] = ()):
        self.now: dict[str, float] = dict.fromkeys(stages, 0.0)

    def add(self, stage: str, seconds: float) -> None:
        self.now[stage] = self.now.get(stage, 0.0) + seconds

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.add(name, time.perf_counter() - t0)

    def take(self) -> dict[str, float]:
        out, self.now = self.now, dict.fromkeys(self.now, 0.0)
        return out


def timed(clock: StageClock | None, stage: str) -> AbstractContextManager[None]:
    """``clock.stage(stage)``, or nothing when there is no clock."""
    return clock.stage(stage) if clock is not None else nullcontext()
