"""What both OptoForce transports share: the sample handed to the runner, rate codes,
checksums and sensitivities. Pure; no I/O."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from semiactive.models.sensor import FILTER_CUTOFF_HZ

#: largest SPEED byte / RDT speed data (1000 / 255 Hz, about 3.9 Hz); 0 means "stop"
MAX_SPEED = 255
#: device zero/bias value that tares to the current reading (USB ZERO byte, RDT bias data)
TARE = 0xFF
#: device zero/bias value that removes the tare
UNTARE = 0x00


def overload_bit(axis: int) -> int:
    """Status-word bit of an axis' overload: axis 0 (Fx) = bit 9 ... axis 5 (Tz) = bit 4."""
    if not 0 <= axis < 6:
        raise ValueError(f"axis must be 0..5, got {axis}")
    return 1 << (9 - axis)


#: status word with all six overload bits set (0x03F0)
OVERLOAD_STATUS = sum(overload_bit(i) for i in range(6))


class ForceSample(NamedTuple):
    """One sample handed to the trial runner.

    t_host: ``time.monotonic()`` [s] when the reader thread got the bytes; t_arrival: host
    monotonic time [s] when they reached the host: the kernel's receive timestamp for UDP
    (``SO_TIMESTAMPNS``, converted from CLOCK_REALTIME), the read time for USB. A stall of
    our own process delays ``t_host`` but not ``t_arrival``: staleness is judged from the
    latter. NaN when unknown (a sample built without a stamp).
    """

    t_host: float
    wrench: tuple[float, float, float, float, float, float]  # sensor frame, N / N m
    valid: bool  # status == 0 and checksum ok and finite
    counter: int
    t_arrival: float = math.nan


def _check_filter(filter_code: int) -> int:
    if filter_code not in FILTER_CUTOFF_HZ:
        raise ValueError(
            f"filter code must be one of {sorted(FILTER_CUTOFF_HZ)}, got {filter_code}"
        )
    return int(filter_code)


def rate_to_speed(rate_hz: float) -> int:
    """SPEED byte / RDT speed data for an output rate: ``round(1000 / rate_hz)``.

    Raises ``ValueError`` unless the result is in 1..``MAX_SPEED`` (0 means "stop" and is
    not a rate).  The achieved rate is ``speed_to_rate(rate_to_speed(rate_hz))``.
    """
    rate = float(rate_hz)
    if not math.isfinite(rate) or rate <= 0:
        raise ValueError(f"rate must be a positive number of Hz, got {rate_hz!r}")
    speed = int(round(1000.0 / rate))
    if not 1 <= speed <= MAX_SPEED:
        raise ValueError(f"rate {rate_hz} Hz gives speed code {speed}, outside 1..{MAX_SPEED}")
    return speed


def speed_to_rate(speed: int) -> float:
    """Output rate [Hz] of a speed code (1000 / speed); 0 (stopped) gives 0.0."""
    return 0.0 if speed == 0 else 1000.0 / speed


def checksum16(data: bytes | bytearray | memoryview) -> int:
    """uint16 sum of the bytes."""
    return sum(data) & 0xFFFF


def validate_sensitivities(sensitivities: Sequence[float] | None) -> tuple[float, ...]:
    """Check six positive finite sensitivities (counts/N x3, counts/N m x3)."""
    if sensitivities is None:
        raise ValueError(
            "sensor sensitivities are required (counts per N for Fx,Fy,Fz and counts per "
            "N m for Tx,Ty,Tz, from the sensor's sensitivity report)"
        )
    try:
        values = tuple(float(s) for s in sensitivities)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"sensitivities must be 6 numbers, got {sensitivities!r}") from exc
    if len(values) != 6:
        raise ValueError(f"sensitivities must have 6 values, got {len(values)}")
    for name, value in zip(("Fx", "Fy", "Fz", "Tx", "Ty", "Tz"), values, strict=True):
        if not math.isfinite(value) or value <= 0.0:
            raise ValueError(f"sensitivity for {name} must be positive and finite, got {value}")
    return values


def overload_axes(status: int) -> tuple[bool, bool, bool, bool, bool, bool]:
    """Per-axis overload flags of a status word (``overload_bit``: bit 9 = Fx ... bit 4 = Tz)."""
    return tuple(bool(status & overload_bit(i)) for i in range(6))  # type: ignore[return-value]
