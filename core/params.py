"""One parameter helper for every params dataclass: each field's unit, range and source in
``dataclasses.field(metadata=...)``, and one validator.

A params class declares each field with :func:`param`::

    @dataclass(frozen=True)
    class DwaParams:
        horizon_s: float = param(0.5, unit="s", lo=0.0, lo_open=True, source="Sec 3.1",
                                 doc="Prediction horizon: how long each sampled (v, omega) is held.")

        def __post_init__(self) -> None:
            validate_params(self)

:func:`validate_params` checks every field against its :class:`ParamSpec` (type, finiteness,
range, choice) and raises one ``ValueError`` naming the class, the field, the range and the value
(``"DwaParams.dt_s must be in (0, 0.5] [s], got 0.0"``), as Nav2's parameter callback does. Every
number has a finite range: a sign alone does not stop ``1e-9`` m steps or ``1e8`` obstacles from
taking hours or gigabytes, so each bound says (``why``) what a value beyond it would cost. A
bound may name another field (``hi="v_max_mps"``). Float fields are stored as ``float``, int
fields as ``int``, pairs as ``(float, float)`` tuples. Rules across fields that a range cannot say
(``TunnelParams``' geometry) follow the call in the class's ``__post_init__``.

The studio's forms and the CLI's ``--set``/``--list-params`` read the same metadata
(:func:`param_specs`): label units, number input min/max/step, the hover text, the default.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import MISSING, dataclass
from functools import lru_cache
from typing import Any

import numpy as np

__all__ = ["ParamSpec", "param", "param_specs", "validate_params", "check_number", "check_pair", "KINDS"]

KINDS = ("float", "int", "bool", "choice", "pair", "text", "nested")
"""What a field holds: a number (``float``/``int``), ``bool``, one of ``choices``, a ``(low, high)``
pair of floats, free text, or a nested params dataclass."""

@dataclass(frozen=True)
class ParamSpec:
    """Unit, range, source and meaning of one params field (kept in the field's metadata)."""

    kind: str
    """One of :data:`KINDS`."""
    unit: str = ""
    """Unit, e.g. ``"m/s"``; ``""`` for a dimensionless value."""
    lo: float | int | str | None = None
    """Lower bound (None: none); a string names another field of the same class."""
    hi: float | int | str | None = None
    """Upper bound (None: none); a string names another field of the same class."""
    lo_open: bool = False
    """True: ``value > lo`` (else ``>=``)."""
    hi_open: bool = False
    """True: ``value < hi`` (else ``<=``)."""
    choices: tuple[Any, ...] = ()
    """The allowed values of a ``choice`` field."""
    optional: bool = False
    """None is allowed (and means what ``doc`` says)."""
    source: str = "ours"
    """Where the default comes from: a paper equation or section (``"Eq 14"``, ``"Sec 3.1"``),
    ``"practice"``, or ``"ours"``."""
    doc: str = ""
    """What the field means (the text the studio shows on hover)."""
    why: str = ""
    """Why the range is what it is, when that is not plain from ``doc`` (e.g. the cost a larger
    value would have); shown with the range."""

    @property
    def range_text(self) -> str:
        """``"(0, 1]"``-style range, or ``""`` when the field has no numeric bound."""
        if self.kind not in ("float", "int", "pair") or (self.lo is None and self.hi is None):
            return ""
        return _range_text(self.lo, self.hi, self.lo_open, self.hi_open)

    def describe(self) -> str:
        """One line: unit, range, choices, source (for ``--list-params`` and hover hints)."""
        parts = []
        if self.unit:
            parts.append(f"[{self.unit}]")
        if self.range_text:
            parts.append(f"in {self.range_text}")
        if self.choices:
            parts.append("one of " + "|".join(map(str, self.choices)))
        if self.optional:
            parts.append("or none")
        if self.why:
            parts.append(f"(bounds: {self.why})")
        parts.append(f"source: {self.source}")
        return " ".join(parts)


def _fmt(v: Any) -> str:
    return v if isinstance(v, str) else f"{v:g}"


def _range_text(lo: Any, hi: Any, lo_open: bool, hi_open: bool) -> str:
    """``"(0, 1]"``; a missing bound is an open infinity (``"[0, inf)"``)."""
    left = "(-inf" if lo is None else f"{'(' if lo_open else '['}{_fmt(lo)}"
    right = "inf)" if hi is None else f"{_fmt(hi)}{')' if hi_open else ']'}"
    return f"{left}, {right}"


def param(default: Any = MISSING, *, default_factory: Any = MISSING, kind: str | None = None, unit: str = "",
          lo: Any = None, hi: Any = None, lo_open: bool = False, hi_open: bool = False,
          choices: tuple[Any, ...] = (), optional: bool | None = None, source: str = "ours",
          doc: str = "", why: str = "") -> Any:
    """A dataclass field whose metadata holds its :class:`ParamSpec` (key ``"param"``).

    ``kind`` is inferred from the default when not given (bool, int, float, a tuple = pair, a str with
    ``choices`` = choice, a ``default_factory`` = nested); ``optional`` defaults to ``default is None``.
    """
    if kind is None:
        d = default
        if default_factory is not MISSING:
            kind = "nested"
        elif choices:
            kind = "choice"
        elif isinstance(d, bool):
            kind = "bool"
        elif isinstance(d, int):
            kind = "int"
        elif isinstance(d, float):
            kind = "float"
        elif isinstance(d, tuple):
            kind = "pair"
        elif isinstance(d, str):
            kind = "text"
        else:
            raise TypeError(f"param(): give kind= for default {d!r}")
    if kind not in KINDS:
        raise TypeError(f"param(): kind must be one of {KINDS}, got {kind!r}")
    spec = ParamSpec(kind=kind, unit=unit, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open, choices=tuple(choices),
                     optional=(default is None) if optional is None else optional, source=source,
                     doc=" ".join(doc.split()), why=" ".join(why.split()))
    if default_factory is not MISSING:
        return dataclasses.field(default_factory=default_factory, metadata={"param": spec})
    return dataclasses.field(default=default, metadata={"param": spec})


def param_specs(cls_or_obj: Any) -> dict[str, ParamSpec]:
    """``{field name: ParamSpec}`` of a params dataclass, in field order (fields without one are left out)."""
    return dict(_plan(cls_or_obj if isinstance(cls_or_obj, type) else type(cls_or_obj))[0])


@lru_cache(maxsize=None)
def _plan(cls: type) -> tuple[tuple[tuple[str, ParamSpec], ...], tuple[str, ...], dict[str, Any]]:
    """Per class, once: the specs in field order, the order to check them in (fields whose bound
    names another field last) and the nested fields' classes."""
    fs = [f for f in dataclasses.fields(cls) if "param" in f.metadata]
    specs = tuple((f.name, f.metadata["param"]) for f in fs)
    later = [n for n, s in specs if isinstance(s.lo, str) or isinstance(s.hi, str)]
    order = tuple([n for n, _ in specs if n not in later] + later)
    nested = {f.name: f.default_factory for f in fs if f.metadata["param"].kind == "nested"}
    return specs, order, nested


_INT_TYPES = (int, np.integer)
_NUM_TYPES = (int, float, np.integer, np.floating)


def check_number(name: str, value: Any, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
                 hi_open: bool = False, integer: bool = False, unit: str = "") -> float:
    """``value`` as a float (an int when ``integer``), or ValueError naming ``name``, the value and the range.

    Bools are refused; infinity passes only where it is the upper bound itself (``hi=math.inf``).
    """
    t = type(value)
    if t is float and not integer or t is int:  # the common case, without the numpy checks below
        f = float(value) if not integer else value
    else:
        if isinstance(value, np.ndarray) and value.ndim == 0:
            value = value.item()
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, _INT_TYPES if integer else _NUM_TYPES):
            raise _fail(name, "be an integer in" if integer else "be a number in", value, lo, hi, lo_open, hi_open, unit)
        f = int(value) if integer else float(value)
    if f != f or ((f == math.inf or f == -math.inf) and not (hi is not None and f == hi)):
        raise _fail(name, "be finite and in", value, lo, hi, lo_open, hi_open, unit)
    if (lo is not None and (f < lo or (lo_open and f <= lo))) or (hi is not None and (f > hi or (hi_open and f >= hi))):
        raise _fail(name, "be in", value, lo, hi, lo_open, hi_open, unit)
    return f


def _fail(name: str, problem: str, value: Any, lo: Any, hi: Any, lo_open: bool, hi_open: bool, unit: str) -> ValueError:
    u = f" [{unit}]" if unit else ""
    return ValueError(f"{name} must {problem} {_range_text(lo, hi, lo_open, hi_open)}{u}, got {value!r}")


def check_pair(name: str, value: Any, *, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
               unit: str = "") -> tuple[float, float]:
    """``value`` as a ``(low, high)`` float pair with ``lo <= low <= high <= hi``, or ValueError naming it."""
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high){' [' + unit + ']' if unit else ''}, got {value!r}") from None
    a = check_number(name, a, lo=lo, hi=hi, lo_open=lo_open, unit=unit)
    b = check_number(name, b, lo=lo, hi=hi, lo_open=lo_open, unit=unit)
    if a > b:
        raise ValueError(f"{name} must have min <= max, got {value!r}")
    return (a, b)


def validate_params(obj: Any) -> None:
    """Check every :func:`param` field of frozen dataclass ``obj`` against its spec and store the
    normalised value (float, int, float pair). Raises ValueError naming ``Class.field``, the value
    and the range. Fields whose bound names another field are checked after the others."""
    klass: type = obj.__class__
    cls = klass.__name__
    pairs, order, nested = _plan(klass)
    specs = dict(pairs)
    for name in order:
        s = specs[name]
        v = getattr(obj, name)
        label = f"{cls}.{name}"
        if v is None and s.optional:
            continue
        if s.kind in ("float", "int", "pair"):
            lo = getattr(obj, s.lo) if isinstance(s.lo, str) else s.lo
            hi = getattr(obj, s.hi) if isinstance(s.hi, str) else s.hi
            if s.kind == "pair":
                out: Any = check_pair(label, v, lo=lo, hi=hi, lo_open=s.lo_open, unit=s.unit)
            else:
                out = check_number(label, v, lo=lo, hi=hi, lo_open=s.lo_open, hi_open=s.hi_open,
                                   integer=s.kind == "int", unit=s.unit)
            object.__setattr__(obj, name, out)
        elif s.kind == "bool":
            if not isinstance(v, (bool, np.bool_)):
                raise ValueError(f"{label} must be True or False, got {v!r}")
            object.__setattr__(obj, name, bool(v))
        elif s.kind == "choice":
            if isinstance(v, bool) or v not in s.choices:
                raise ValueError(f"{label} must be one of {', '.join(map(str, s.choices))}, got {v!r}")
        elif s.kind == "text":
            if not isinstance(v, str):
                raise ValueError(f"{label} must be a string, got {v!r}")
        elif s.kind == "nested":
            want = nested[name]
            if not isinstance(v, want):
                raise ValueError(f"{label} must be a {want.__name__}, got a {type(v).__name__}")
