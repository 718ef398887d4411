"""The flight runtime on wall-clock time: a 100 Hz control thread and a perception thread.

:class:`RealTimeLoop` calls :meth:`FlightRuntime.step` on a fixed schedule of the monotonic
clock (``time.monotonic``, the clock the stamps must use) and runs the perception path on its
own thread whenever a frame is submitted, so a frame never delays a tick by more than the
interpreter's switch interval (set to 0.5 ms while the loop runs). A new frame's feature is
acted on at once, with a decision between ticks, instead of waiting up to a period for the
next tick; the schedule keeps its phase. A tick that comes too late to keep the schedule is
skipped and counted; the schedule does not drift.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from asyncnav.deploy.runtime import Decision, FlightRuntime

#: The interpreter's thread switch interval while a loop runs, s (Python's default: 5 ms).
SWITCH_INTERVAL_S = 0.0005
#: The last part of a wait before a tick spent spinning instead of sleeping, s.
SPIN_S = 0.0003


@dataclass
class LoopStats:
    """What a loop measured: ``tick_times`` (s, monotonic) when each tick began, ``missed``
    ticks skipped to keep the schedule, and per used frame the latency (s) from its
    submission to the end of the first tick that used it."""

    period: float
    tick_times: list[float] = field(default_factory=list)
    missed: int = 0
    #: Decisions made off the schedule, as soon as a new frame's feature was ready.
    triggered: int = 0
    max_missed_in_a_row: int = 0
    frame_to_command: list[float] = field(default_factory=list)

    def period_errors_ms(self) -> np.ndarray:
        """|actual - scheduled period| of consecutive ticks, ms."""
        times = np.asarray(self.tick_times)
        return np.abs(np.diff(times) - self.period) * 1e3


class RealTimeLoop:
    """Drives ``runtime`` at ``hz`` on a thread; :meth:`submit_cloud` hands a frame to the
    perception thread (only the newest waiting frame is kept). ``on_decision`` is called
    with every :class:`Decision` on the control thread (to publish the command)."""

    def __init__(
        self,
        runtime: FlightRuntime,
        *,
        hz: float = 100.0,
        on_decision: Callable[[Decision], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        if not hz > 0:
            raise ValueError(f"hz must be > 0, got {hz}")
        self.runtime, self.on_decision, self.clock = runtime, on_decision, clock
        self.stats = LoopStats(period=1.0 / hz)
        self._stop = threading.Event()
        self._frame_ready = threading.Condition()
        self._pending: tuple[np.ndarray, float, float] | None = None
        self._arrivals: dict[float, float] = {}
        self._used: float | None = None
        self._new_feature = threading.Event()
        self._threads: list[threading.Thread] = []
        self._switch_interval = sys.getswitchinterval()

    def submit_cloud(self, points, stamp: float) -> None:
        """Queue a frame measured at ``stamp`` (s, monotonic) for the perception thread; a
        frame still waiting is replaced (counted as ``cloud_superseded``)."""
        with self._frame_ready:
            if self._pending is not None:
                self.runtime.counters["cloud_superseded"] += 1
            self._pending = (points, float(stamp), self.clock())
            self._frame_ready.notify()

    def _perceive(self) -> None:
        while not self._stop.is_set():
            with self._frame_ready:
                while self._pending is None and not self._stop.is_set():
                    self._frame_ready.wait(0.05)
                if self._pending is None:
                    continue
                points, stamp, arrived = self._pending
                self._pending = None
            if self.runtime.on_cloud(points, stamp, self.clock()):
                self._arrivals[stamp] = arrived
                self._new_feature.set()

    def _wait_until(self, target: float) -> bool:
        """Wait for the clock to reach ``target``; True as soon as a new feature is ready
        before that (its decision is due at once)."""
        while (wait := target - self.clock()) > SPIN_S:
            if self._new_feature.wait(wait - SPIN_S):
                return True
        while self.clock() < target:
            pass
        return False

    def _decide(self) -> None:
        self._new_feature.clear()  # the decision reads the newest feature
        decision = self.runtime.step(self.clock())
        if self.on_decision is not None:
            self.on_decision(decision)
        stamp = decision.frame_stamp
        if stamp != self._used and stamp in self._arrivals:
            self._used = stamp
            self.stats.frame_to_command.append(self.clock() - self._arrivals.pop(stamp))

    def _control(self) -> None:
        period = self.stats.period
        start = self.clock()
        k = 0
        while not self._stop.is_set():
            if self._wait_until(start + k * period):
                # A frame's first command goes out when its feature is ready, between ticks
                # (the schedule keeps its phase).
                self.stats.triggered += 1
                self._decide()
                continue
            self.stats.tick_times.append(self.clock())
            self._decide()
            # Ticks whose time has passed are skipped, not run late in a burst; skipped
            # ticks are consecutive (a tick ran just before them).
            skipped = max(int((self.clock() - start) / period) - k, 0)
            self.stats.missed += skipped
            self.stats.max_missed_in_a_row = max(self.stats.max_missed_in_a_row, skipped)
            k += 1 + skipped

    def start(self) -> RealTimeLoop:
        """Start the control and perception threads."""
        if self._threads:
            raise RuntimeError("the loop is already running")
        self._switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        self._stop.clear()
        self._threads = [
            threading.Thread(target=self._perceive, name="asyncnav-perception", daemon=True),
            threading.Thread(target=self._control, name="asyncnav-control", daemon=True),
        ]
        for t in self._threads:
            t.start()
        return self

    def stop(self) -> LoopStats:
        """Stop both threads (waiting for them) and return the measurements."""
        self._stop.set()
        with self._frame_ready:
            self._frame_ready.notify_all()
        for t in self._threads:
            t.join()
        self._threads = []
        sys.setswitchinterval(self._switch_interval)
        return self.stats

    def __enter__(self) -> RealTimeLoop:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
