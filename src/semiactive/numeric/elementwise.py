"""Two namespaces of elementwise operations, so that one function serves one trial and ten
thousand: :data:`SCALAR` (plain floats and bools, Python's own operators; what the trial loop
runs every period) and :data:`ARRAY` (numpy arrays of equal shape; what the batch simulator
runs). A caller picks the namespace once (per trial, per batch), never per call.

A function written this way and marked :func:`elementwise` also gets a ``.scalar`` variant:
the same source with those operations inlined for floats, which the one-trial path calls
(a function call per ``where`` cost more than the law itself).

Only what the per-cycle functions need: ``where`` (for arrays both branches are evaluated,
the scalar variant evaluates one: pure expressions only, valid for every element),
``minimum``, ``maximum``, ``not_``, ``any``, ``isnan``, ``isfinite``, ``clip``, ``copysign``,
``sqrt``, ``log``, ``exp``, ``floor``, ``index`` (to integers), ``take`` (a table's entries).
Arithmetic and comparisons are the operators themselves, and ``abs`` is the builtin, which
both kinds of number take; ``&`` and ``|`` on Python bools are bools, but ``~True`` is
``-2``: negate with ``not_``.
"""

from __future__ import annotations

import ast
import inspect
import math
import textwrap

import numpy as np

__all__ = ["ARRAY", "SCALAR", "Elementwise", "elementwise", "namespace_for"]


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
    sqrt = staticmethod(math.sqrt)
    log = staticmethod(math.log)
    exp = staticmethod(math.exp)
    floor = staticmethod(math.floor)
    index = staticmethod(int)

    @staticmethod
    def take(table, i):
        return table[i]


class _Arrays(Elementwise):
    name = "array"
    where = staticmethod(np.where)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)
    not_ = staticmethod(np.logical_not)

    @staticmethod
    def any(a) -> bool:
        return bool(a.any()) if isinstance(a, np.ndarray) else bool(a)

    isnan = staticmethod(np.isnan)
    isfinite = staticmethod(np.isfinite)
    clip = staticmethod(np.clip)
    copysign = staticmethod(np.copysign)
    sqrt = staticmethod(np.sqrt)
    log = staticmethod(np.log)
    exp = staticmethod(np.exp)
    floor = staticmethod(np.floor)

    @staticmethod
    def index(a):
        return np.asarray(a).astype(np.int64)

    @staticmethod
    def take(table, i):
        return np.take(np.asarray(table), i)


SCALAR = Elementwise()
ARRAY = _Arrays()


def namespace_for(value) -> Elementwise:
    """:data:`ARRAY` for a numpy array, else :data:`SCALAR`."""
    return ARRAY if isinstance(value, np.ndarray) else SCALAR


# -- the scalar specialisation ---------------------------------------------------------------
#: the functions :func:`elementwise` has specialised, by name
_SCALAR_VARIANTS: dict[str, object] = {}


class _Specialise(ast.NodeTransformer):
    """``xp.where(c, a, b)`` -> ``a if c else b``, ``xp.not_(a)`` -> ``not a``, ``xp.any(a)``
    -> ``a``, ``xp.isnan(a)`` -> ``a != a``, ``xp.minimum``/``maximum`` -> ``min``/``max``
    (also through local aliases such as ``w = xp.where``), and a call of another
    :func:`elementwise` function -> a call of its scalar variant."""

    def __init__(self, xp_name: str) -> None:
        self.xp = xp_name
        self.alias: dict[str, str] = {}

    def _op(self, func: ast.expr) -> str | None:
        if isinstance(func, ast.Attribute) and isinstance(func.value, ast.Name) \
                and func.value.id == self.xp:
            return func.attr
        if isinstance(func, ast.Name):
            return self.alias.get(func.id)
        return None

    def visit_Assign(self, node: ast.Assign):
        # w, not_ = xp.where, xp.not_  ->  aliases (the statement goes)
        targets, values = node.targets[0], node.value
        pairs = (list(zip(targets.elts, values.elts)) if isinstance(targets, ast.Tuple)
                 and isinstance(values, ast.Tuple) else [(targets, values)])
        if all(isinstance(t, ast.Name) and self._op(v) is not None for t, v in pairs):
            for t, v in pairs:
                self.alias[t.id] = self._op(v)
            return None
        return self.generic_visit(node)

    def visit_Call(self, node: ast.Call):
        self.generic_visit(node)
        op = self._op(node.func)
        a = node.args
        if op == "where" and len(a) == 3:
            return ast.copy_location(ast.IfExp(test=a[0], body=a[1], orelse=a[2]), node)
        if op == "not_" and len(a) == 1:
            return ast.copy_location(ast.UnaryOp(op=ast.Not(), operand=a[0]), node)
        if op == "any" and len(a) == 1:
            return a[0]
        if op == "isnan" and len(a) == 1:
            return ast.copy_location(ast.Compare(left=a[0], ops=[ast.NotEq()],
                                                 comparators=[a[0]]), node)
        if op in ("minimum", "maximum"):
            return ast.copy_location(ast.Call(func=ast.Name(id=op[:3], ctx=ast.Load()),
                                              args=a, keywords=[]), node)
        if isinstance(node.func, ast.Name) and node.func.id in _SCALAR_VARIANTS:
            node.func = ast.copy_location(ast.Name(id=f"_scalar_{node.func.id}",
                                                   ctx=ast.Load()), node.func)
        return node


def elementwise(fn):
    """Mark ``fn`` (which takes an :class:`Elementwise` namespace as its parameter ``xp``) as
    written once for floats and arrays, and give it ``fn.scalar``: the same source compiled
    with the namespace's operations inlined for plain floats (:class:`_Specialise`), so
    that the one-trial path pays no function call per ``where``. ``fn`` itself serves
    arrays (and floats, slowly). Helpers it calls must be marked before it."""
    source = textwrap.dedent(inspect.getsource(fn))
    tree = ast.parse(source)
    func = tree.body[0]
    func.decorator_list = []
    func.name = f"_scalar_{fn.__name__}"
    _Specialise("xp").visit(func)
    ast.increment_lineno(tree, fn.__code__.co_firstlineno - 1)
    ast.fix_missing_locations(tree)
    scope = dict(fn.__globals__)
    scope.update({f"_scalar_{k}": v for k, v in _SCALAR_VARIANTS.items()})
    exec(compile(tree, inspect.getsourcefile(fn) or "<elementwise>", "exec"), scope)
    scalar = scope[func.name]
    scalar.__doc__ = fn.__doc__
    _SCALAR_VARIANTS[fn.__name__] = scalar
    fn.scalar = scalar
    return fn
