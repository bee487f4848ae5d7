"""A sensor failure to inject: ``environment.sensor_fault``, read by the simulator and the
mock devices alike (never by the controller, which must find the fault on its own).

Spec: ``KIND[=VALUE][@WHEN]``.

* ``frozen``: the delivered value stops changing (the same bytes every sample) while the
  sample counter and the RDT sequence keep counting: a stuck converter or buffer.
* ``scale=S``: the transducer's gain becomes ``S`` [-] (0 < S <= 10): a loose mount, a wrong
  sensitivity report, a damaged gauge.
* ``drift=D``: the reading drifts a further ``D`` [N/s] along the contact axis from the onset
  (a temperature transient; |D| <= 100).

``WHEN``: seconds of the sensor's own time (the simulator: from the start of the
simulation; a mock device: from its start), or ``contact``: the first sample whose true
force along the contact axis exceeds :data:`CONTACT_TRIGGER_N`. Without ``@``: from 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

FAULT_KINDS = ("frozen", "scale", "drift")
#: true force along the contact axis [N] at which an ``@contact`` fault sets in
CONTACT_TRIGGER_N = 0.05
#: largest gain of ``scale`` [-] and largest |rate| of ``drift`` [N/s]
MAX_SCALE = 10.0
MAX_DRIFT = 100.0


@dataclass(frozen=True)
class SensorFault:
    """kind: one of :data:`FAULT_KINDS`; value: the gain [-] (scale) or rate [N/s] (drift),
    NaN for frozen; at: onset [s, sensor time], or None: at first contact."""

    kind: str
    value: float
    at: float | None

    def spec(self) -> str:
        """The spec text back."""
        v = "" if self.kind == "frozen" else f"={self.value:g}"
        return f"{self.kind}{v}@{'contact' if self.at is None else f'{self.at:g}'}"


def parse_sensor_fault(text: str) -> SensorFault:
    """``KIND[=VALUE][@WHEN]`` -> :class:`SensorFault`; ``ValueError`` with one line naming
    the bad part."""
    head, sep, when = str(text).strip().partition("@")
    kind, eq, value = head.strip().partition("=")
    kind = kind.strip()
    if kind not in FAULT_KINDS:
        raise ValueError(f"unknown sensor fault {kind!r}; expected one of "
                         f"{', '.join(FAULT_KINDS)}")
    if kind == "frozen":
        if eq:
            raise ValueError("sensor fault 'frozen' takes no value")
        v = math.nan
    else:
        if not eq:
            raise ValueError(f"sensor fault {kind!r} needs a value ({kind}=...)")
        try:
            v = float(value)
        except ValueError:
            raise ValueError(f"sensor fault {text!r}: value {value!r} is not a number") from None
        if kind == "scale" and not 0.0 < v <= MAX_SCALE:
            raise ValueError(f"sensor fault {text!r}: scale must be in (0, {MAX_SCALE:g}]")
        if kind == "drift" and not abs(v) <= MAX_DRIFT:
            raise ValueError(f"sensor fault {text!r}: drift must be within +/-{MAX_DRIFT:g} N/s")
    when = when.strip()
    if not sep:
        return SensorFault(kind, v, 0.0)
    if when == "contact":
        return SensorFault(kind, v, None)
    try:
        at = float(when)
    except ValueError:
        raise ValueError(f"sensor fault {text!r}: onset {when!r} is neither a time [s] nor "
                         "'contact'") from None
    if not math.isfinite(at) or at < 0.0:
        raise ValueError(f"sensor fault {text!r}: onset must be finite and >= 0 s")
    return SensorFault(kind, v, at)
