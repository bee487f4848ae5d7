"""Contact detection (pure): the debounced force switch, its levels, and the surface
estimate from the (travel, force) samples around first contact.

Coordinates: ``s`` is the TCP travel from the start pose along the contact axis [m]
(positive toward the surface); forces [N] are positive when the tool pushes into the surface.
The surface is not known on a real robot: contact is declared after ``trial.contact_debounce``
samples in a row at or above ``max(trial.contact_threshold, trial.contact_sigma_k * sigma)``
(sigma: the tare's noise); the surface travel is then the zero-force point of a hinge fitted to
the last :data:`SURFACE_HISTORY` samples, free air included (:func:`surface_from_history`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from semiactive.numeric.elementwise import SCALAR, Elementwise, elementwise

#: a force this many times ``sigma_k`` noise sigmas declares contact without the debounce
CERTAIN_CONTACT = 2.0
#: samples of (travel, force) the surface fit looks back over
SURFACE_HISTORY = 200
#: the surface is never put more than this before the first loaded sample [m]
SURFACE_REACH = 0.05


def surface_from_history(points: Sequence[tuple[float, float]], floor: float) -> float | None:
    """Zero-force travel ``s0`` [m] of the hinge ``F = k max(0, s - s0)`` (``k >= 0``) fitted
    by least squares to ``points`` (travel [m], force [N]), free-air samples included: they
    say where the force was still zero. ``floor`` [N]: the first sample above it bounds the
    search (``s0`` within :data:`SURFACE_REACH` before it and not beyond the last sample).
    None when the newest sample does not exceed ``floor``; the travel of the first loaded
    sample of the contact (the last run of samples above ``floor``) when fewer than two of
    them lie beyond the fitted ``s0`` (a single one fits any ``s0`` before it exactly).

    Exact: with the samples sorted by travel the active set (``s > s0``) is fixed between
    consecutive travels, and on each such interval the cost is smallest at the interval's
    ends or at the intercept of the straight line through the active samples (clamped to
    the interval); every such candidate is evaluated with its optimal ``k`` and the cheapest
    wins (numpy, ``O(n^2)`` for the at most :data:`SURFACE_HISTORY` samples, once per
    contact).
    """
    # the contact: the last run of samples above the floor (an earlier free-air noise sample
    # above it is not the surface)
    run: list[float] = []
    for s_i, f_i in points:
        run = run + [s_i] if f_i > floor else []
    if not run:
        return None
    loaded = run
    first = min(loaded)
    lo = first - SURFACE_REACH
    pts = np.array(sorted((s, f) for s, f in points if s >= lo), dtype=float)
    s, f = pts[:, 0], pts[:, 1]
    hi = float(s[-1])
    # least-squares line through the samples s[j:] (suffix sums), its zero-force intercept
    m = np.arange(s.size, 0, -1, dtype=float)
    sx, sf = np.cumsum(s[::-1])[::-1], np.cumsum(f[::-1])[::-1]
    sxx, sxf = np.cumsum((s * s)[::-1])[::-1], np.cumsum((s * f)[::-1])[::-1]
    den = m * sxx - sx * sx
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = np.where(den > 0.0, (m * sxf - sx * sf) / den, 0.0)
        x0 = np.where(slope > 0.0, -((sf - slope * sx) / m) / slope, np.nan)
    left = np.concatenate([[lo], s[:-1]])
    inner = np.clip(x0, left, s)
    cands = np.concatenate([[lo], s, inner[np.isfinite(inner)]])
    cands = np.clip(cands, lo, hi)
    u = np.maximum(0.0, s[None, :] - cands[:, None])
    a, b = (u * f).sum(axis=1), (u * u).sum(axis=1)
    k = np.where((a > 0.0) & (b > 0.0), a / np.where(b > 0.0, b, 1.0), 0.0)
    cost = ((f[None, :] - k[:, None] * u) ** 2).sum(axis=1)
    s0 = float(cands[int(np.argmin(cost))])
    if sum(1 for x in loaded if x > s0) < 2:
        return first
    return s0


@dataclass(frozen=True)
class ContactLevels:
    """The contact switch's levels [N] and debounce, fixed for a trial by the configured
    thresholds and the tare's noise (:meth:`from_config`).

    threshold: contact at or above it; release: lost below it; debounce: samples in a row;
    certain_contact / certain_release: a sample at or beyond them switches at once;
    floor: the force above which a sample counts as loaded for the surface fit."""

    threshold: float
    release: float
    debounce: int
    certain_contact: float
    certain_release: float
    floor: float

    @classmethod
    def make(cls, threshold: float, release: float, noise_sigma: float = 0.0,
             sigma_k: float = 4.0, debounce: int = 1) -> ContactLevels:
        """Levels from the configured ``threshold`` and ``release`` [N], the tare's noise
        ``noise_sigma`` [N] and ``sigma_k`` (see :class:`SurfaceDetector`)."""
        eff = max(threshold, sigma_k * noise_sigma)
        rel = release * eff / threshold if threshold > 0 else release
        return cls(eff, rel, max(1, int(debounce)),
                   max(threshold, CERTAIN_CONTACT * sigma_k * noise_sigma),
                   min(release, rel - sigma_k * noise_sigma),
                   max(0.25 * eff, 2.0 * noise_sigma))

    @classmethod
    def from_config(cls, cfg, noise_sigma: float = 0.0) -> ContactLevels:
        tc = cfg.trial
        return cls.make(tc.contact_threshold, tc.release_threshold, noise_sigma,
                        tc.contact_sigma_k, tc.contact_debounce)


@elementwise
def contact_switch(in_contact, run, force, lv: ContactLevels, xp: Elementwise = SCALAR):
    """One sample of the debounced contact switch: ``(state, run)`` after ``force`` [N].

    Out of contact, ``run`` counts consecutive samples at or above ``lv.threshold``; in
    contact, consecutive samples below ``lv.release``; the state flips when ``run`` reaches
    ``lv.debounce`` (and ``run`` restarts). A sample at or beyond the ``certain_*`` level
    (which noise does not reach) flips it at once. Elementwise (``xp``): a float and a bool,
    or arrays."""
    w = xp.where
    other_side = w(in_contact, force < lv.release, force >= lv.threshold)
    run = w(other_side, run + 1, 0)
    certain = w(in_contact, force <= lv.certain_release, force >= lv.certain_contact)
    run = w(certain, lv.debounce, run)
    flip = run >= lv.debounce
    return w(flip, xp.not_(in_contact), in_contact), w(flip, 0, run)


class SurfaceDetector:
    """Contact detection by force threshold with hysteresis and debounce, and the surface
    estimate.

    threshold, release: ``trial.contact_threshold`` and ``trial.release_threshold`` [N];
    known_surface: ``trial.surface_distance`` [m] or None; noise_sigma: the sensor's noise
    standard deviation on the contact axis [N], from the tare (0: noise-free);
    sigma_k: ``trial.contact_sigma_k``; debounce: ``trial.contact_debounce``.

    Contact is declared after ``debounce`` consecutive samples at or above
    ``max(threshold, sigma_k * noise_sigma)`` and lost after ``debounce`` consecutive samples
    below the release level, which keeps the configured hysteresis ratio:
    ``release * effective_threshold / threshold``. The debounce guards against noise only: a
    sample no noise can produce switches at once, at or above ``max(threshold,
    2 sigma_k noise_sigma)`` (8 sigma at the default k) or at or below ``min(release,
    effective release - sigma_k noise_sigma)``; without noise (sigma 0) that is every sample
    past the configured levels, as without a debounce. With Gaussian noise a free-air sample
    exceeds ``k sigma`` with probability ``Q(k)`` (``Q(4) = 3.2e-5``); ``m`` in a row,
    ``Q(k)^m``.

    The surface (travel at zero force) comes from :func:`surface_from_history` over the last
    ``history`` samples, free air included, so noise neither starts nor tilts the fit.
    """

    def __init__(self, threshold: float, release: float, known_surface: float | None,
                 history: int = SURFACE_HISTORY, noise_sigma: float = 0.0,
                 sigma_k: float = 4.0, debounce: int = 1) -> None:
        self.levels = lv = ContactLevels.make(threshold, release, noise_sigma, sigma_k,
                                              debounce)
        self.threshold, self.release, self.debounce = lv.threshold, lv.release, lv.debounce
        self.certain_contact, self.certain_release = lv.certain_contact, lv.certain_release
        self.noise_sigma = noise_sigma
        self.known_surface = known_surface
        self._hist: deque[tuple[float, float]] = deque(maxlen=max(2, history))
        self.surface: float | None = known_surface
        self.in_contact = False
        self._run = 0  # consecutive samples on the other side of the switching level

    def record(self, s: float, force: float) -> None:
        """Keep one (travel [m], force [N]) sample for the surface fit."""
        self._hist.append((s, force))

    def fit_surface(self, s: float) -> float:
        """The surface travel [m] at a new contact declared at travel ``s``: the hinge fit of
        the kept samples (:func:`surface_from_history`), ``s`` when it has none."""
        s0 = surface_from_history(list(self._hist), self.levels.floor)
        return s if s0 is None else s0

    def update(self, s: float, force: float) -> bool:
        """Feed one (travel [m], force [N]) sample; returns the contact state."""
        self.record(s, force)
        was = self.in_contact
        self.in_contact, self._run = contact_switch(was, self._run, force, self.levels)
        if self.in_contact and not was and self.surface is None:
            self.surface = self.fit_surface(s)
        return self.in_contact

    @property
    def floor(self) -> float:
        """Force [N] above which a sample counts as loaded for the surface fit's search."""
        return self.levels.floor
