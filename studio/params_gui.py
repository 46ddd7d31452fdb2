"""Parameter panels generated from core's frozen parameter dataclasses.

Every field of a params class (``AStarParams``, ``AdaptiveAStarParams``, ``PipelineParams`` and
the stage classes nested in it) becomes one GUI input: a checkbox for ``bool``, a number for
``int``/``float``, a dropdown for a ``Literal``, a text box for an optional value (empty = None)
and a folder for a nested dataclass. The label carries the unit (parsed from ``[...]`` in the
field's docstring), the hover hint is the docstring itself, and the initial value is the paper's
default. So the GUI follows the core automatically: a field added there appears here.

Field docstrings are attribute docstrings (a string literal under the field), which Python does
not keep at run time; :func:`field_docs` reads them from the class source with :mod:`ast`.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import math
import re
import textwrap
import types
import typing
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Callable

__all__ = ["FieldSpec", "field_docs", "param_fields", "ParamsForm", "unit_of"]


@lru_cache(maxsize=None)
def field_docs(cls: type) -> dict[str, str]:
    """``{field name: docstring}`` of a dataclass's attribute docstrings (inherited ones too)."""
    out: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if klass is object or not dataclasses.is_dataclass(klass):
            continue
        try:
            src = textwrap.dedent(inspect.getsource(klass))
        except (OSError, TypeError):
            continue
        try:
            tree = ast.parse(src)
        except SyntaxError:
            continue
        body = next((n.body for n in tree.body if isinstance(n, ast.ClassDef)), [])
        for a, b in zip(body, body[1:]):
            if (
                isinstance(a, ast.AnnAssign)
                and isinstance(a.target, ast.Name)
                and isinstance(b, ast.Expr)
                and isinstance(b.value, ast.Constant)
                and isinstance(b.value.value, str)
            ):
                out[a.target.id] = " ".join(b.value.value.split())
    return out


_UNIT = re.compile(r"\[([^\]]{1,24})\]")


def unit_of(doc: str) -> str:
    """The first bracketed unit of a docstring (``"Max speed [m/s]. ..."`` -> ``"m/s"``), else ""."""
    for m in _UNIT.finditer(doc or ""):
        u = m.group(1).strip()
        if "," in u or re.fullmatch(r"[-+0-9._eE ]*(inf)?", u) and u != "-":
            continue  # a range such as [0, 1.5] or a bare number, not a unit
        return u
    return ""


@dataclass(frozen=True)
class FieldSpec:
    """What the GUI needs to know about one parameter field."""

    name: str
    kind: str
    """``"bool"``, ``"int"``, ``"float"``, ``"choice"``, ``"optional"``, ``"text"`` or ``"nested"``."""
    default: Any
    doc: str
    unit: str
    choices: tuple[Any, ...] = ()
    inner: str = ""
    """For ``"optional"``: the kind of the non-None value (``"int"``, ``"float"``)."""
    nested: type | None = None

    @property
    def label(self) -> str:
        return f"{self.name} [{self.unit}]" if self.unit else self.name


def _kind_of(tp: Any) -> tuple[str, tuple[Any, ...], str, type | None]:
    origin = typing.get_origin(tp)
    if tp is bool:
        return "bool", (), "", None
    if tp is int:
        return "int", (), "", None
    if tp is float:
        return "float", (), "", None
    if tp is str:
        return "text", (), "", None
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return "nested", (), "", tp
    if origin is typing.Literal:
        return "choice", tuple(typing.get_args(tp)), "", None
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(tp)) == 2:
            k, _, _, _ = _kind_of(args[0])
            if k in ("int", "float", "text"):
                return "optional", (), k, None
        if all(a in (int, float) for a in args):
            return "float", (), "", None
    return "text", (), "", None


def param_fields(cls: type) -> list[FieldSpec]:
    """The :class:`FieldSpec` of every init field of params dataclass ``cls``, in order."""
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)):
        raise TypeError(f"{cls!r} is not a dataclass type")
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    defaults = cls()
    out = []
    for f in dataclasses.fields(cls):
        if not f.init or f.name.startswith("_"):
            continue
        kind, choices, inner, nested = _kind_of(hints.get(f.name, Any))
        default = getattr(defaults, f.name)
        if kind == "float" and isinstance(default, bool):
            kind = "bool"
        doc = docs.get(f.name, "")
        out.append(FieldSpec(f.name, kind, default, doc, unit_of(doc), choices, inner, nested))
    return out


def _parse_optional(text: str, inner: str, name: str) -> Any:
    t = (text or "").strip()
    if t == "" or t.lower() == "none":
        return None
    try:
        return int(t) if inner == "int" else float(t) if inner == "float" else t
    except ValueError:
        raise ValueError(f"{name} must be {'an integer' if inner == 'int' else 'a number'} or empty (None), got {text!r}") from None


class ParamsForm:
    """GUI inputs for one params dataclass, inside the current GUI container.

    ``form = ParamsForm(gui, AdaptiveAStarParams, on_change=...)``; ``form.value()`` builds the
    params object from the inputs (raising the dataclass's own ValueError on a bad value);
    ``form.set(obj)`` writes an object back; ``form.reset()`` restores the paper's defaults.
    """

    def __init__(
        self,
        gui: Any,
        cls: type,
        *,
        initial: Any = None,
        on_change: Callable[[], None] | None = None,
        choices: dict[str, tuple] | None = None,
        skip: tuple[str, ...] | frozenset[str] = (),
    ) -> None:
        self.cls = cls
        self._skip = frozenset(skip)
        """Fields with no input (another panel sets them): :meth:`value` keeps their initial value."""
        self._fixed: dict[str, Any] = {}
        self.gui = gui
        self._on_change = on_change
        self._choices = dict(choices or {})
        """Field name -> allowed values, for ``str`` fields that name one of a set (a mode)."""
        self._inputs: dict[str, tuple[FieldSpec, Any]] = {}
        self._nested: dict[str, ParamsForm] = {}
        self._build(initial if initial is not None else cls())

    def _build(self, initial: Any) -> None:
        for spec in param_fields(self.cls):
            if spec.name in self._choices and spec.kind in ("text", "choice"):
                spec = dataclasses.replace(spec, kind="choice", choices=tuple(self._choices[spec.name]))
            val = getattr(initial, spec.name)
            if spec.name in self._skip:
                self._fixed[spec.name] = val
                continue
            hint = spec.doc or None
            if spec.kind == "nested":
                title = f"{spec.name} ({spec.nested.__name__})"
                with self.gui.add_folder(title, expand_by_default=False):
                    if spec.doc:
                        self.gui.add_markdown(f"<small>{spec.doc}</small>")
                    self._nested[spec.name] = ParamsForm(self.gui, spec.nested, initial=val, on_change=self._on_change,
                                                         choices=self._choices)
                continue
            if spec.kind == "bool":
                h = self.gui.add_checkbox(spec.label, bool(val), hint=hint)
            elif spec.kind == "int":
                h = self.gui.add_number(spec.label, int(val), step=1, hint=hint)
            elif spec.kind == "float":
                f = float(val)
                step = _step_for(f)
                h = self.gui.add_number(spec.label, f, step=step, hint=hint)
            elif spec.kind == "choice":
                opts = tuple(str(c) for c in spec.choices)
                h = self.gui.add_dropdown(spec.label, opts, initial_value=str(val), hint=hint)
            else:
                h = self.gui.add_text(spec.label, "" if val is None else str(val), hint=hint)
            if self._on_change is not None:
                h.on_update(lambda _e: self._on_change())
            self._inputs[spec.name] = (spec, h)

    def value(self) -> Any:
        """The params object the inputs describe (the dataclass validates it)."""
        kwargs: dict[str, Any] = {}
        for name, (spec, h) in self._inputs.items():
            v = h.value
            if spec.kind == "int":
                if isinstance(v, float) and not v.is_integer():
                    raise ValueError(f"{self.cls.__name__}.{name} must be an integer, got {v!r}")
                v = int(v)
            elif spec.kind == "float":
                v = float(v)
            elif spec.kind == "choice":
                v = next((c for c in spec.choices if str(c) == v), v)
            elif spec.kind == "optional":
                v = _parse_optional(v, spec.inner, f"{self.cls.__name__}.{name}")
            kwargs[name] = v
        for name, form in self._nested.items():
            kwargs[name] = form.value()
        kwargs.update(self._fixed)
        return self.cls(**kwargs)

    def set(self, obj: Any) -> None:
        for name, (spec, h) in self._inputs.items():
            v = getattr(obj, name)
            if spec.kind in ("optional", "text"):
                h.value = "" if v is None else str(v)
            elif spec.kind == "choice":
                h.value = str(v)
            else:
                h.value = v
        for name, form in self._nested.items():
            form.set(getattr(obj, name))
        for name in self._fixed:
            self._fixed[name] = getattr(obj, name)

    def reset(self) -> None:
        self.set(self.cls())


def _step_for(v: float) -> float:
    if v == 0 or not math.isfinite(v):
        return 0.01
    mag = 10 ** math.floor(math.log10(abs(v)))
    return float(min(1.0, mag / 10 if abs(v) / mag < 2 else mag / 10))
