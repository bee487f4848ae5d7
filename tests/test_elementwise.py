"""One source, two paths: every per-cycle function written elementwise gives, through its
specialised scalar variant (``fn.scalar``), exactly what its array form gives element by
element; and the specialisation really removes the namespace's calls."""

import dis
import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from semiactive.config import load
from semiactive.core.contact import ContactLevels, contact_switch
from semiactive.core.control import semi_active_damping
from semiactive.core.cycle import reference, retract_command
from semiactive.core.supervisor import Limits, clamp_speed, limits_code
from semiactive.estimation.lsq import RunningSums
from semiactive.estimation.setpoint import SetPoint, set_point_of
from semiactive.estimation.windowed import windowed_fit
from semiactive.numeric.elementwise import ARRAY, SCALAR, Elementwise, elementwise

LIM = Limits.from_config(load("config/balloon.yaml"))
LEVELS = ContactLevels.make(1.0, 0.5, 0.2, 4.0, 3)
finite = st.floats(-1e3, 1e3, allow_nan=False)
small = st.floats(-0.1, 0.1, allow_nan=False)


def same(a, b) -> bool:
    """Equal as floats, NaN equal to NaN."""
    return (a == b) or (isinstance(a, float) and math.isnan(a) and math.isnan(float(b)))


def agree(fn, rows, *consts):
    """fn.scalar on each row == fn on the rows as arrays, element by element."""
    cols = [np.array(c) for c in zip(*rows)]
    arr = fn(*cols, *consts, ARRAY)
    arr = arr if isinstance(arr, tuple) else (arr,)
    for i, row in enumerate(rows):
        one = fn.scalar(*row, *consts, SCALAR)
        one = one if isinstance(one, tuple) else (one,)
        for a, b in zip(one, arr):
            assert same(a, np.broadcast_to(b, (len(rows),))[i]), (fn.__name__, row, one)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.integers(0, 4), finite), min_size=1, max_size=8))
def test_contact_switch(rows):
    agree(contact_switch, rows, LEVELS)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(finite, st.booleans(), small, st.one_of(small, st.just(math.nan))),
                min_size=1, max_size=8))
def test_limits_code(rows):
    agree(limits_code, rows, LIM)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.one_of(small, st.just(math.inf), st.just(math.nan)),
                          st.integers(0, 60)), min_size=1, max_size=8))
def test_clamp_speed(rows):
    agree(clamp_speed, rows, LIM)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 5), st.floats(0, 2), small, small), min_size=1,
                max_size=8))
def test_reference(rows):
    agree(reference, rows, 0.03, 0.5)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(small, small, small), min_size=1, max_size=8))
def test_retract_command(rows):
    agree(retract_command, rows, 0.03, 0.5, 0.01)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(small, small, st.floats(0, 1e6), st.floats(0, 1e3),
                          st.booleans()), min_size=1, max_size=8))
def test_semi_active_damping(rows):
    agree(semi_active_damping, rows)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(-1e4, 1e5), small, st.booleans()), min_size=1,
                max_size=8))
def test_set_point(rows):
    agree(set_point_of, rows, SetPoint(10.0, 50.0, 1.0, 1e7))


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(1e-4, 0.05), st.floats(-0.05, 0.05),
                          st.floats(0.0, 50.0)), min_size=1, max_size=12),
       st.booleans())
def test_windowed_fit(samples, offset):
    """The estimator's fit on one trial's float sums and on the same sums as arrays."""
    one = RunningSums(offset)
    for x, v, f in samples:
        one.add(x, v, f)
    many = RunningSums(offset, 2)
    for name in ("n", "xx", "xv", "vv", "x", "v", "xf", "vf", "f", "ff"):
        setattr(many, name, np.full(2, getattr(one, name)))
    z = (500.0, 5.0, -1.0 if offset else 0.0)
    a = windowed_fit.scalar(one, *z, offset, 5e-5, 2e-3, True, True)
    b = windowed_fit(many, *(np.full(2, v) for v in z), offset, 5e-5, 2e-3, True, True,
                     ARRAY)
    for x, y in zip(a, b):
        assert same(x, np.broadcast_to(y, (2,))[0])


def test_the_scalar_variant_calls_no_namespace_operation():
    """The specialisation inlines where/not_/any/isnan/minimum/maximum: the scalar cycle
    code loads none of them."""
    from semiactive.core.cycle import cycle

    names = {i.argval for i in dis.get_instructions(cycle.scalar)
             if i.opname.startswith("LOAD")}
    assert not names & {"where", "not_", "any", "isnan", "minimum", "maximum", "w"}
    assert "_scalar_contact_switch" in names   # helpers go to their own scalar variants


def test_a_where_on_floats_evaluates_like_numpy_where():
    @elementwise
    def pick(c, a, b, xp: Elementwise = SCALAR):
        w = xp.where
        return w(c, a, b) + xp.maximum(a, b) - xp.minimum(a, b) + w(xp.not_(c), 1.0, 0.0)

    agree(pick, [(True, 1.0, 2.0), (False, 3.0, -1.0)])
