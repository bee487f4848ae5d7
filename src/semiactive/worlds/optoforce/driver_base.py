"""What both OptoForce drivers share: the reader thread, the sample queue, arrival stamps and
the configuration watch.

Each driver reads in a background daemon thread and queues every decoded sample (bounded:
the newest :data:`QUEUE_LEN`). ``latest()`` never blocks; ``drain()`` hands over everything
that arrived since the previous call (call it every cycle). Every sample carries
``t_arrival``, the host monotonic time its bytes reached the host (see
:class:`~semiactive.worlds.optoforce.common.ForceSample`).
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Any, Protocol, runtime_checkable

from semiactive.worlds.optoforce.common import ForceSample

#: samples kept for ``drain()`` (about 1 s at 1 kHz)
QUEUE_LEN = 1024
#: arrival times kept to measure the output rate
RATE_WINDOW = 256
#: shortest span of arrivals [s] over which the output rate is measured
RATE_SPAN = 0.5
#: measured / configured output rate outside this band counts as a configuration change
RATE_BAND = (0.5, 2.0)
#: an arrival stamp older than this at read time [s] is not believed (a clock step)
MAX_STAMP_AGE = 5.0


def arrival_from_stamp(stamp_realtime_ns: int, now_realtime_ns: int, now_monotonic: float
                       ) -> float | None:
    """Host monotonic arrival time [s] of a packet stamped ``stamp_realtime_ns`` by the kernel
    (CLOCK_REALTIME, ``SO_TIMESTAMPNS``), read when CLOCK_REALTIME said ``now_realtime_ns``
    and CLOCK_MONOTONIC ``now_monotonic`` [s].

    The packet's age is taken within one clock (realtime now minus realtime stamp) and
    subtracted from the monotonic read time, so the offset between the clocks never enters;
    only a step of CLOCK_REALTIME between arrival and read could. An age below zero or above
    :data:`MAX_STAMP_AGE` is such a step: None (the caller falls back to the read time)."""
    age = (now_realtime_ns - stamp_realtime_ns) * 1e-9
    if not 0.0 <= age <= MAX_STAMP_AGE:
        return None
    return now_monotonic - age


def measured_rate(arrivals: deque[float] | list[float]) -> float | None:
    """Samples per second over the arrival times (None until they span :data:`RATE_SPAN`)."""
    if len(arrivals) < 3:
        return None
    span = arrivals[-1] - arrivals[0]
    if span < RATE_SPAN:
        return None
    return (len(arrivals) - 1) / span


@runtime_checkable
class ForceSensorDriver(Protocol):
    def open(self) -> None: ...
    def close(self) -> None: ...
    def latest(self) -> ForceSample | None: ...
    def drain(self) -> list[ForceSample]: ...
    def stats(self) -> dict: ...
    def serial_number(self) -> str | None: ...
    def settings(self) -> dict: ...
    def reported_configuration(self) -> dict: ...
    def configuration_changed(self) -> str | None: ...


class ThreadedDriver:
    """Common open/close/latest/drain plumbing."""

    _thread_name = "optoforce"

    def __init__(self, open_timeout: float) -> None:
        self.open_timeout = float(open_timeout)
        self._latest: ForceSample | None = None
        self._queue: deque[ForceSample] = deque(maxlen=QUEUE_LEN)
        self._arrivals: deque[float] = deque(maxlen=RATE_WINDOW)
        self._overflow = 0
        self._stop = threading.Event()
        self._first = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._error: str | None = None
        self._errors = 0

    def latest(self) -> ForceSample | None:
        return self._latest

    def poll(self) -> int:
        """The reader thread takes the samples in as they come: nothing to do here (0)."""
        return 0

    def drain(self) -> list[ForceSample]:
        """Every sample received since the previous call, oldest first."""
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        return out

    def _publish(self, sample: ForceSample) -> None:
        with self._lock:
            if len(self._queue) == self._queue.maxlen:
                self._overflow += 1
            self._queue.append(sample)
            self._arrivals.append(sample.t_arrival)
        self._latest = sample
        self._first.set()

    def _reset_queue(self) -> None:
        with self._lock:
            self._queue.clear()
            self._arrivals.clear()
            self._overflow = 0
        self._latest = None

    def measured_rate(self) -> float | None:
        """Output rate [Hz] from the arrival stamps (None until enough have arrived)."""
        with self._lock:
            return measured_rate(list(self._arrivals))

    def _rate_changed(self, configured: float | None) -> str | None:
        rate = self.measured_rate()
        if configured is None or rate is None:
            return None
        lo, hi = RATE_BAND
        if not lo * configured <= rate <= hi * configured:
            return f"sensor output rate {rate:.0f} Hz, configured {configured:g} Hz"
        return None

    def is_open(self) -> bool:
        return self._thread is not None

    def _start_thread(self) -> None:
        self._stop.clear()
        self._first.clear()
        self._thread = threading.Thread(
            target=self._run_guarded, name=self._thread_name, daemon=True
        )
        self._thread.start()

    def _join_thread(self) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)

    def _run_guarded(self) -> None:
        try:
            self._run()
        except Exception as exc:  # keep the reason for stats(); never crash silently
            self._error = f"{type(exc).__name__}: {exc}"
            self._errors += 1

    def _run(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def __enter__(self):
        self.open()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
