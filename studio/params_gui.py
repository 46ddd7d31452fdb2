"""Parameter panels generated from core's frozen parameter dataclasses.

Every field of a params class (``AStarParams``, ``AdaptiveAStarParams``, ``PipelineParams`` and
the stage classes nested in it) becomes one GUI input: a checkbox for ``bool``, a number for
``int``/``float`` (its min/max from the field's range, its step from the default), a dropdown for
a choice, a text box for an optional value (empty = None) or a ``(low, high)`` pair, and a folder
for a nested dataclass. Label, unit, range, source, hover text and default all come from the
field's metadata (:func:`core.params.param_specs`), the same the core validates with and the CLI's
``--set``/``--list-params`` read. So the GUI follows the core automatically: a field added there
appears here.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import Any, Callable

from spraypath.core.params import ParamSpec, param_specs

__all__ = ["FieldSpec", "field_docs", "field_hints", "param_fields", "ParamsForm", "unit_of"]


def field_docs(cls: type) -> dict[str, str]:
    """``{field name: doc}`` of a params dataclass, from its fields' metadata."""
    return {name: s.doc for name, s in param_specs(cls).items()}


def field_hints(cls: type) -> dict[str, str]:
    """``{field name: hover text}`` (doc, unit, range, source) of a params dataclass, as its form shows."""
    return {f.name: f.hint for f in param_fields(cls)}


_UNIT = re.compile(r"\[([^\]]{1,24})\]")


def unit_of(doc: str) -> str:
    """The first bracketed unit of a text (``"Max speed [m/s]. ..."`` -> ``"m/s"``), else "" (for
    free text; a params field's unit is :attr:`FieldSpec.unit`, from its metadata)."""
    for m in _UNIT.finditer(doc or ""):
        u = m.group(1).strip()
        if "," in u or re.fullmatch(r"[-+0-9._eE ]*(inf)?", u) and u != "-":
            continue  # a range such as [0, 1.5] or a bare number, not a unit
        return u
    return ""


@dataclass(frozen=True)
class FieldSpec:
    """What the GUI and the CLI need to know about one parameter field (from its :class:`ParamSpec`)."""

    name: str
    kind: str
    """``"bool"``, ``"int"``, ``"float"``, ``"choice"``, ``"optional"``, ``"pair"``, ``"text"`` or ``"nested"``."""
    default: Any
    doc: str
    unit: str
    choices: tuple[Any, ...] = ()
    inner: str = ""
    """For ``"optional"``: the kind of the non-None value (``"int"``, ``"float"``)."""
    nested: type | None = None
    spec: ParamSpec | None = None
    """The field's metadata: unit, range, source."""

    @property
    def label(self) -> str:
        return f"{self.name} [{self.unit}]" if self.unit else self.name

    @property
    def hint(self) -> str:
        """Hover text: the doc, then unit, range and source."""
        tail = self.spec.describe() if self.spec is not None else ""
        return " ".join(p for p in (self.doc, f"({tail})" if tail else "") if p)

    def bounds(self, obj: Any = None) -> tuple[float | None, float | None]:
        """``(min, max)`` for a number input: the field's range (a bound naming another field read
        from ``obj``, else left open); infinite bounds are None."""
        if self.spec is None:
            return None, None
        out = []
        for b in (self.spec.lo, self.spec.hi):
            if isinstance(b, str):
                b = getattr(obj, b, None) if obj is not None else None
            ok = b is not None and math.isfinite(float(b)) and abs(float(b)) <= 2.0**53  # what a browser number holds
            out.append(float(b) if ok else None)
        return out[0], out[1]


def param_fields(cls: type) -> list[FieldSpec]:
    """The :class:`FieldSpec` of every init field of params dataclass ``cls``, in order."""
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)):
        raise TypeError(f"{cls!r} is not a dataclass type")
    specs = param_specs(cls)
    defaults = cls()
    nested = {f.name: f.default_factory for f in dataclasses.fields(cls)}
    out = []
    for f in dataclasses.fields(cls):
        if not f.init or f.name.startswith("_"):
            continue
        s = specs.get(f.name)
        if s is None:
            raise TypeError(f"{cls.__name__}.{f.name} has no param() metadata (core.params)")
        kind, inner = s.kind, ""
        if s.optional and kind in ("int", "float"):
            kind, inner = "optional", s.kind
        out.append(FieldSpec(f.name, kind, getattr(defaults, f.name), s.doc, s.unit, s.choices, inner,
                             nested[f.name] if kind == "nested" else None, s))
    return out


def parse_pair(text: Any, name: str) -> Any:
    """``"0.4, 0.7"`` (brackets allowed) -> ``(0.4, 0.7)``; anything else is left for the dataclass to refuse."""
    if not isinstance(text, str):
        return text
    parts = [p for p in re.split(r"[,\s]+", text.strip().strip("()[]")) if p]
    try:
        return tuple(float(p) for p in parts)
    except ValueError:
        raise ValueError(f"{name} must be two numbers 'low, high', got {text!r}") from None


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
            hint = spec.hint or None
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
                lo, hi = spec.bounds(initial)
                h = self.gui.add_number(spec.label, int(val), min=None if lo is None else math.ceil(lo),
                                        max=None if hi is None else math.floor(hi), step=1, hint=hint)
            elif spec.kind == "float":
                f = float(val)
                lo, hi = spec.bounds(initial)
                h = self.gui.add_number(spec.label, f, min=lo, max=hi, step=_step_for(f), hint=hint)
            elif spec.kind == "choice":
                opts = tuple(str(c) for c in spec.choices)
                h = self.gui.add_dropdown(spec.label, opts, initial_value=str(val), hint=hint)
            elif spec.kind == "pair":
                h = self.gui.add_text(spec.label, ", ".join(f"{v:g}" for v in val), hint=hint)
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
            elif spec.kind == "pair":
                v = parse_pair(v, f"{self.cls.__name__}.{name}")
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
            elif spec.kind == "pair":
                h.value = ", ".join(f"{x:g}" for x in v)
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
