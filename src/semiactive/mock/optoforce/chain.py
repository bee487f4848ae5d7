"""What a mock OptoForce device does to the true wrench, and its pacing.

Per sample: the device filter and the sensor errors of the one sensor model
(:mod:`semiactive.models.sensor`: low-pass at the selected filter code's cut-off, then bias,
drift, noise and spikes), minus the device tare, then the overload check / saturation. The
caller quantises and sends (or drops) the sample.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence

import numpy as np

from semiactive.models.sensor import (
    FILTER_CUTOFF_HZ,
    ErrorSource,
    LowPass,
    SensorErrors,
)
from semiactive.worlds.optoforce.codec import OVERLOAD_STATUS, overload_bit

Source = Callable[[], Sequence[float]]

RANGE_FORCE_N = 200.0
RANGE_TORQUE_NM = 10.0
_RANGE = (RANGE_FORCE_N,) * 3 + (RANGE_TORQUE_NM,) * 3
#: noise on the torques relative to the forces (N m per N)
TORQUE_NOISE_SCALE = 0.01
_MAX_LAG = 0.05  # s behind schedule before the stream skips ahead
#: fault kinds the mock devices inject themselves (``kind@T`` specs: :func:`parse_sensor_fault`)
SENSOR_FAULT_KINDS = ("bias-cmd",)


def parse_sensor_fault(text: str) -> tuple[str, float]:
    """``bias-cmd@T`` -> ``("bias-cmd", T)`` (T >= 0 [s]); ``ValueError`` with one line."""
    kind, sep, at = str(text).partition("@")
    if kind not in SENSOR_FAULT_KINDS:
        raise ValueError(f"unknown sensor fault {kind!r}; expected one of "
                         f"{', '.join(SENSOR_FAULT_KINDS)}")
    try:
        t = float(at) if sep else 0.0
    except ValueError:
        raise ValueError(f"sensor fault {text!r}: time {at!r} is not a number") from None
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"sensor fault {text!r}: time must be finite and >= 0")
    return kind, t


def resolve_errors(noise_std: float | None, errors: SensorErrors | None) -> SensorErrors:
    """The device's errors: ``errors``, or only noise of ``noise_std`` [N]. Both given must
    agree on the noise (``ValueError`` otherwise: no silent choice)."""
    if errors is None:
        noise = 0.0 if noise_std is None else float(noise_std)
        if not noise >= 0.0:
            raise ValueError("noise_std must be >= 0")
        return SensorErrors(noise_std=noise)
    if noise_std is not None and float(noise_std) != errors.noise_std:
        raise ValueError(f"noise_std {noise_std} disagrees with errors.noise_std "
                         f"{errors.noise_std}")
    return errors


class SignalChain:
    """Filter, errors, tare and overload for one mock device (not thread-safe).

    direction: the contact axis in the sensor frame (3 values): bias, drift and spikes act
    along it; noise is independent per axis (torques scaled by :data:`TORQUE_NOISE_SCALE`).
    """

    def __init__(self, source: Source, errors: SensorErrors, seed: int | None,
                 direction: Sequence[float] = (0.0, 0.0, 1.0), filter_code: int = 0) -> None:
        self.source = source
        self.errors = errors
        d = np.zeros(6)
        d[:3] = np.asarray(direction, dtype=float)
        self._errors = ErrorSource(errors, seed, direction=d,
                                   noise_scale=[1.0] * 3 + [TORQUE_NOISE_SCALE] * 3)
        self._filter = LowPass(FILTER_CUTOFF_HZ[filter_code])
        self._filter_code = filter_code
        self._t0 = time.monotonic()
        self._last: np.ndarray | None = None
        self.tare = np.zeros(6)

    @property
    def filter_code(self) -> int:
        return self._filter_code

    @filter_code.setter
    def filter_code(self, code: int) -> None:
        self._filter_code = int(code)
        self._filter.set_cutoff(FILTER_CUTOFF_HZ[self._filter_code])

    def dropped(self) -> bool:
        """Whether the sample just made is lost (the sensor model's drop rate)."""
        return self._errors.drop()

    def sample(self, period: float) -> np.ndarray:
        """The device's reading before its tare, now; ``period`` [s] the sample period."""
        x = np.asarray(self.source(), dtype=float)
        if x.shape != (6,):
            raise ValueError("source must return 6 values")
        t = time.monotonic() - self._t0
        y = self._errors.apply(t, self._filter.to(t, x), period)
        self._last = y
        return y

    def do_tare(self, period: float) -> None:
        """Zero on the current reading (the device's bias/zero command)."""
        self.tare = (self._last if self._last is not None else self.sample(period)).copy()

    def clear_tare(self) -> None:
        self.tare = np.zeros(6)

    def output(self, period: float, overload: bool) -> tuple[list[float], int]:
        """(wrench after tare and saturation, overload status bits)."""
        y = (self.sample(period) - self.tare).tolist()
        if overload:
            return [-r if v < 0 else r for v, r in zip(y, _RANGE, strict=True)], OVERLOAD_STATUS
        bits = 0
        for i in range(6):
            r = _RANGE[i]
            v = y[i]
            if v > r or v < -r:
                bits |= overload_bit(i)
                y[i] = r if v > 0 else -r
        return y, bits


class Pacer:
    """Absolute-deadline pacing."""

    def __init__(self, rate_hz: float) -> None:
        self.set_rate(rate_hz)

    def set_rate(self, rate_hz: float) -> None:
        self.rate_hz = float(rate_hz)
        self.period = 1.0 / self.rate_hz if self.rate_hz > 0 else math.inf
        self.deadline = time.monotonic() + (self.period if self.rate_hz > 0 else 0.0)

    def timeout(self, now: float, cap: float = 0.05) -> float:
        if self.rate_hz <= 0:
            return cap
        return max(0.0, min(cap, self.deadline - now))

    def due(self, now: float) -> int:
        """Number of samples due now (and advance the deadline past them)."""
        if self.rate_hz <= 0 or now < self.deadline:
            return 0
        if now - self.deadline > _MAX_LAG:
            self.deadline = now + self.period
            return 1
        n = int((now - self.deadline) / self.period) + 1
        self.deadline += n * self.period
        return n


class MockBase:
    """Thread plumbing and the fault flags: ``stall`` (the device keeps sampling and
    counting but sends nothing), ``overload`` (all overload bits set, every axis saturated at
    the range) and :meth:`inject` of :data:`SENSOR_FAULT_KINDS`."""

    _thread_name = "mock-optoforce"

    def __init__(self) -> None:
        self.stall = False
        self.overload = False
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._injected: list[str] = []
        self.samples_generated = 0
        self.samples_sent = 0
        self.samples_dropped = 0
        self.malformed = 0
        self.external_bias_commands = 0

    def inject(self, kind: str) -> None:
        """Apply a sensor fault now, from any thread (``bias-cmd``: the device re-zeroes on
        its current reading, as when a third party sends it a bias / zero command)."""
        parse_sensor_fault(kind)
        with self._lock:
            self._injected.append(kind)

    def _apply_injected(self) -> None:
        with self._lock:
            kinds, self._injected = self._injected, []
        for kind in kinds:
            if kind == "bias-cmd":
                self.external_bias_commands += 1
                self._external_bias()

    def _external_bias(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def _spawn(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=self._thread_name, daemon=True)
        self._thread.start()

    def _join(self) -> None:
        self._stop.set()
        thread, self._thread = self._thread, None
        if thread is not None:
            thread.join(timeout=2.0)

    def _run(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def start(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def stop(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError
