"""Phase 0: tare the force sensor in free space and decide whether it is fit for the trial.

Pure: numbers in, numbers out. The caller collects ``N`` samples with the robot still and
the tool in free air, then calls :func:`tare` and :func:`tare_refusal`.

Model of a still sensor, per axis: ``w(t) = bias + drift * (t - t_mean) + noise``, noise
white with standard deviation ``sigma``. :func:`tare` fits that straight line by least
squares:

* ``bias``: the mean of the samples (the line's value at the window's mean time; the
  variance of the mean, ``sigma^2 / N``, is four times smaller than that of the line's end
  point, and a drift large enough to matter is refused anyway);
* ``drift``: the slope [unit/s], with its standard error ``drift_se``;
* ``sigma``: the residual standard deviation about the line (``N - 2`` degrees of freedom),
  so a slow drift is not counted as noise.

Units follow the input: N for forces, N m for torques, s for times. Axes are whatever the
caller passes (six sensor-frame components, or one contact-axis force).

:func:`tare_refusal` refuses to start when, on the contact axis,

* the noise is too large for the set point: ``sigma > max_noise_ratio * F_d``; or
* the sensor drifts measurably and too much over the trial: ``|drift| > 3 drift_se``
  (distinguishable from noise) and ``|drift| * horizon > max_drift_ratio * F_d``.

A short tare cannot rule out a slow drift (with 50 samples of 0.5 N noise over 0.5 s the
slope's standard error is about 0.5 N/s): the second rule refuses only a drift it can see.
What a short tare misses, the in-trial checks (:mod:`semiactive.core.sensor_check`) watch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

#: z-score above which a fitted drift counts as real rather than noise
DRIFT_SIGNIFICANCE = 3.0


@dataclass(frozen=True)
class TareResult:
    """Per-axis statistics of a free-space window (tuples, one entry per axis).

    bias: mean value [N or N m]; sigma: residual standard deviation about the fitted line;
    drift: slope [unit/s]; drift_se: its standard error [unit/s]; n: samples used;
    duration: time spanned by the window [s].
    """

    bias: tuple[float, ...]
    sigma: tuple[float, ...]
    drift: tuple[float, ...]
    drift_se: tuple[float, ...]
    n: int
    duration: float

    def to_dict(self) -> dict:
        """Plain data for trial.json."""
        return {"bias": list(self.bias), "sigma": list(self.sigma), "drift": list(self.drift),
                "drift_se": list(self.drift_se), "n": self.n, "duration_s": self.duration}


@dataclass(frozen=True)
class TareLimits:
    """When a tare refuses the trial (see the module docstring).

    max_noise_ratio: largest noise sigma as a fraction of the force set point [-];
    max_drift_ratio: largest bias change over ``horizon`` as a fraction of the set point [-];
    horizon: how long the tare must hold [s] (typically the hold time plus the approach).
    """

    max_noise_ratio: float
    max_drift_ratio: float
    horizon: float


def _as_rows(samples: Sequence) -> list[list[float]]:
    rows = []
    for s in samples:
        if isinstance(s, (int, float)):
            rows.append([float(s)])
        else:
            rows.append([float(v) for v in s])
    return rows


def tare(times: Sequence[float], samples: Sequence) -> TareResult:
    """Fit bias, noise and drift to free-space samples.

    times: sample times [s], any origin (at least 3 distinct values); samples: one value or
    one sequence of values per time (all the same length). Raises ``ValueError`` on too
    few samples, mismatched lengths, non-finite values or all samples at one instant.
    """
    t = [float(x) for x in times]
    rows = _as_rows(samples)
    n = len(t)
    if n != len(rows):
        raise ValueError(f"tare: {n} times but {len(rows)} samples")
    if n < 3:
        raise ValueError(f"tare: need at least 3 samples, got {n}")
    width = len(rows[0])
    if width == 0 or any(len(r) != width for r in rows):
        raise ValueError("tare: every sample must have the same, non-zero number of axes")
    if not all(math.isfinite(x) for x in t) or not all(math.isfinite(v) for r in rows
                                                        for v in r):
        raise ValueError("tare: non-finite time or sample")
    tm = sum(t) / n
    stt = sum((x - tm) ** 2 for x in t)
    if stt <= 0.0:
        raise ValueError("tare: all samples at the same time")
    bias, sigma, drift, drift_se = [], [], [], []
    for j in range(width):
        col = [r[j] for r in rows]
        mean = sum(col) / n
        slope = sum((x - tm) * (v - mean) for x, v in zip(t, col, strict=True)) / stt
        ss = sum((v - mean - slope * (x - tm)) ** 2 for x, v in zip(t, col, strict=True))
        sd = math.sqrt(ss / (n - 2)) if n > 2 else 0.0
        bias.append(mean)
        sigma.append(sd)
        drift.append(slope)
        drift_se.append(sd / math.sqrt(stt))
    return TareResult(tuple(bias), tuple(sigma), tuple(drift), tuple(drift_se), n,
                      max(t) - min(t))


def project(values: Sequence[float], direction: Sequence[float]) -> float:
    """``direction . values`` over the first ``len(direction)`` entries (e.g. the contact-axis
    component of a sensor-frame force)."""
    return sum(d * v for d, v in zip(direction, values, strict=False))


def axis_statistics(result: TareResult, direction: Sequence[float]) -> tuple[float, float,
                                                                             float]:
    """``(sigma, drift, drift_se)`` of the force along ``direction`` (a unit vector over the
    first axes of ``result``), treating the axes' noise as independent: the projected sigma is
    ``sqrt(sum (d_i sigma_i)^2)``. For a one-axis result pass ``(1.0,)``."""
    sig = math.sqrt(sum((d * s) ** 2 for d, s in zip(direction, result.sigma, strict=False)))
    dr = project(result.drift, direction)
    se = math.sqrt(sum((d * s) ** 2 for d, s in zip(direction, result.drift_se, strict=False)))
    return sig, dr, se


def tare_refusal(sigma: float, drift: float, drift_se: float, force_setpoint: float,
                 limits: TareLimits) -> str | None:
    """One line saying why the sensor is unfit for the set point ``force_setpoint`` [N], or
    None. ``sigma`` [N], ``drift`` and ``drift_se`` [N/s] are the contact-axis statistics
    (:func:`axis_statistics`)."""
    if not all(math.isfinite(v) for v in (sigma, drift, drift_se)):
        return "sensor tare: non-finite noise or drift estimate"
    noise_limit = limits.max_noise_ratio * force_setpoint
    if sigma > noise_limit:
        return (f"sensor too noisy for the set point: sigma {sigma:.3g} N > "
                f"{limits.max_noise_ratio:g} x F_d = {noise_limit:.3g} N "
                "(sensor.max_noise_ratio)")
    drift_limit = limits.max_drift_ratio * force_setpoint
    if abs(drift) > DRIFT_SIGNIFICANCE * drift_se and abs(drift) * limits.horizon > drift_limit:
        return (f"sensor drifting: {drift:+.3g} N/s (+/- {drift_se:.2g}) would move the bias "
                f"{abs(drift) * limits.horizon:.3g} N over {limits.horizon:g} s > "
                f"{limits.max_drift_ratio:g} x F_d = {drift_limit:.3g} N "
                "(sensor.max_drift_ratio)")
    return None


def repeat_probability(values: Sequence[float]) -> float:
    """An upper estimate of the chance that a still sensor delivers the same contact-axis
    value twice in a row [-]: ``(r + 1) / (m + 2)`` for ``r`` exact repeats among ``m``
    consecutive pairs of ``values`` (Laplace's rule; never 0, however smooth the tare looked).
    A quantised or heavily filtered sensor repeats often; a stuck one always
    (:mod:`semiactive.core.sensor_check` reads this to size its frozen-value check)."""
    m = max(0, len(values) - 1)
    r = sum(1 for a, b in zip(values, values[1:]) if a == b)
    return (r + 1) / (m + 2)


def limits_from_config(cfg) -> TareLimits:
    """The refusal thresholds of a :class:`~semiactive.config.Config`: ``sensor.max_noise_ratio``,
    ``sensor.max_drift_ratio``, over a horizon of ``trial.duration`` (the hold, where a drifting
    bias moves the force the controller holds)."""
    return TareLimits(cfg.sensor.max_noise_ratio, cfg.sensor.max_drift_ratio,
                      cfg.trial.duration)


@dataclass(frozen=True)
class TareVerdict:
    """Phase 0 in one value: the per-axis fit, the contact-axis sigma [N], drift and its
    standard error [N/s], the refusal (one line) or None, and the contact-axis
    :func:`repeat_probability` [-]."""

    result: TareResult
    sigma: float
    drift: float
    drift_se: float
    refusal: str | None
    repeat_p: float = 1.0


def phase0(times: Sequence[float], wrenches: Sequence, direction: Sequence[float],
           cfg) -> TareVerdict:
    """Tare ``wrenches`` (sensor frame) taken at ``times``, judge the contact axis
    ``direction`` (sensor frame; ``F = direction . f``) against the Config's limits. The
    bias to subtract is ``verdict.result.bias``; ``verdict.sigma`` goes to the
    :class:`~semiactive.core.pipeline.SurfaceDetector` and the sensor check."""
    result = tare(times, wrenches)
    sigma, drift, se = axis_statistics(result, direction)
    why = tare_refusal(sigma, drift, se, cfg.controller.force_setpoint, limits_from_config(cfg))
    along = [project(_as_rows([w])[0], direction) for w in wrenches]
    return TareVerdict(result, sigma, drift, se, why, repeat_probability(along))
