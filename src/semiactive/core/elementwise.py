"""Two namespaces of elementwise operations, so that one function serves one trial and ten
thousand: :data:`SCALAR` (plain floats and bools, Python's own operators; what the trial loop
runs every period) and :data:`ARRAY` (numpy arrays of equal shape; what the batch simulator
runs). A caller picks the namespace once (per trial, per batch), never per call.

Only what the per-cycle functions need: ``where`` (both branches are evaluated: pure
expressions only), ``minimum``, ``maximum``, ``not_``, ``any``, ``isnan``, ``isfinite``,
``clip``, ``copysign``. Arithmetic and comparisons are the operators themselves, and ``abs``
is the builtin, which both kinds of number take; ``&`` and ``|`` on Python bools are bools, but
``~True`` is ``-2``: negate with ``not_``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ARRAY", "SCALAR", "Elementwise", "namespace_for"]


class Elementwise:
    """The operations, for floats (this class) or numpy arrays (:class:`_Arrays`)."""

    name = "scalar"

    @staticmethod
    def where(cond, a, b):
        return a if cond else b

    minimum = staticmethod(min)
    maximum = staticmethod(max)

    @staticmethod
    def not_(a):
        return not a

    any = staticmethod(bool)

    @staticmethod
    def isnan(a) -> bool:
        return a != a

    isfinite = staticmethod(math.isfinite)

    @staticmethod
    def clip(a, lo, hi):
        return lo if a < lo else (hi if a > hi else a)

    copysign = staticmethod(math.copysign)


class _Arrays(Elementwise):
    name = "array"
    where = staticmethod(np.where)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    not_ = staticmethod(np.logical_not)

    @staticmethod
    def any(a) -> bool:
        return bool(np.any(a))

    isnan = staticmethod(np.isnan)
    isfinite = staticmethod(np.isfinite)
    clip = staticmethod(np.clip)
    copysign = staticmethod(np.copysign)


SCALAR = Elementwise()
ARRAY = _Arrays()


def namespace_for(value) -> Elementwise:
    """:data:`ARRAY` for a numpy array, else :data:`SCALAR`."""
    return ARRAY if isinstance(value, np.ndarray) else SCALAR
