"""The one parameter helper (core.params): every params dataclass carries unit, range and source in
its fields' metadata, and the one validator refuses every value outside that range, naming it."""

from __future__ import annotations

import ast
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from spraypath.core.control import DwaParams, RecoveryParams, ScenarioParams, SimParams
from spraypath.core.control.disturbances import (Actuation, Disturbances, Pedestrians, PoseNoise, RangeSensing,
                                                 SmallObstacles)
from spraypath.core.control.estimation import EkfParams
from spraypath.core.control.safety_filter import SafetyFilterParams
from spraypath.core.control.strategies import ReplanAdvice
from spraypath.core.control.tracking_metrics import OscillationParams
from spraypath.core.generators import TunnelParams
from spraypath.core.params import ParamSpec, check_number, param_specs, validate_params
from spraypath.core.planners import AdaptiveAStarParams, AStarParams
from spraypath.core.planners.lattice import LatticeParams
from spraypath.core.robot import RobotParams
from spraypath.core.safety import BSplineParams, PipelineParams, QLearningParams
from spraypath.core.safety.profile import SafetyParams
from spraypath.core.scan.occupancy import GridParams
from spraypath.core.scan.thickness import ThicknessParams
from spraypath.core.spray.params import SprayParams

CORE = Path(__file__).resolve().parent.parent / "core"

CLASSES = [GridParams, ThicknessParams, RobotParams, QLearningParams, SafetyParams, PipelineParams, BSplineParams, SprayParams, OscillationParams,
           SimParams, ScenarioParams, DwaParams, RecoveryParams, TunnelParams, AStarParams, AdaptiveAStarParams,
           PoseNoise, Actuation, RangeSensing, Pedestrians, Disturbances, LatticeParams, SmallObstacles, SafetyFilterParams,
           EkfParams, ReplanAdvice]


def _params_classes_in_core() -> set[str]:
    """Every ``@dataclass(frozen=True)`` class named ``*Params`` in core/, read from the source."""
    out = set()
    for path in CORE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ClassDef) and node.name.endswith("Params"):
                out.add(node.name)
    return out


def test_every_params_class_in_core_is_covered_here():
    assert _params_classes_in_core() <= {c.__name__ for c in CLASSES}


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_every_field_has_a_spec_with_a_source_and_a_doc(cls):
    specs = param_specs(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    assert list(specs) == names, f"{cls.__name__}: fields without param(): {set(names) - set(specs)}"
    for name, s in specs.items():
        assert isinstance(s, ParamSpec)
        assert s.source, f"{cls.__name__}.{name} has no source"
        if s.kind != "nested" or cls is PipelineParams:
            assert s.doc, f"{cls.__name__}.{name} has no doc"
        if s.kind == "choice":
            assert getattr(cls(), name) in s.choices


def _outside(s: ParamSpec, obj) -> list:
    """Values just outside the spec's numeric range (bounds naming a field read from ``obj``)."""
    lo = getattr(obj, s.lo) if isinstance(s.lo, str) else s.lo
    hi = getattr(obj, s.hi) if isinstance(s.hi, str) else s.hi
    out = []
    step = 1 if s.kind == "int" else 1e-6 * max(1.0, abs(lo or 0.0), abs(hi or 0.0))
    if lo is not None:
        out.append(lo if s.lo_open else lo - step)
    if hi is not None and math.isfinite(hi):
        out.append(hi if s.hi_open else hi + step)
    if s.kind == "float":
        out += [math.nan, "1.0", True]
    if s.kind == "int":
        out += [1.5, True]
    return out


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_values_outside_the_declared_range_are_refused_naming_the_field(cls):
    base = cls()
    checked = 0
    for name, s in param_specs(cls).items():
        if s.kind not in ("float", "int"):
            continue
        for bad in _outside(s, base):
            with pytest.raises(ValueError, match=rf"{cls.__name__}\.{name} must be "):
                cls(**{name: bad})
            checked += 1
        # the bounds themselves pass unless open
        for bound, is_open in ((s.lo, s.lo_open), (s.hi, s.hi_open)):
            v = getattr(base, bound) if isinstance(bound, str) else bound
            if v is None or is_open or not math.isfinite(v) or (s.kind == "int" and v > 2**62):
                continue
            try:
                obj = cls(**{name: int(v) if s.kind == "int" else float(v)})
            except ValueError as exc:  # a rule across fields of the class (TunnelParams' geometry)
                assert "must be in" not in str(exc) or not str(exc).startswith(f"{cls.__name__}.{name} ="), exc
            else:
                assert getattr(obj, name) == v
    assert checked > 0 or not any(s.kind in ("float", "int") for s in param_specs(cls).values())


def test_choices_pairs_bools_and_nested_are_checked():
    with pytest.raises(ValueError, match=r"SafetyParams\.profile must be one of robot, paper, got 'car'"):
        SafetyParams(profile="car")
    with pytest.raises(ValueError, match=r"ScenarioParams\.static_fraction must have min <= max"):
        ScenarioParams(static_fraction=(0.7, 0.4))
    with pytest.raises(ValueError, match=r"ScenarioParams\.static_fraction .*\[0, 1\]"):
        ScenarioParams(static_fraction=(0.4, 1.2))
    with pytest.raises(ValueError, match=r"AStarParams\.corner_cutting must be True or False, got 1"):
        AStarParams(corner_cutting=1)
    with pytest.raises(ValueError, match=r"PipelineParams\.qlearning must be a QLearningParams"):
        PipelineParams(qlearning=BSplineParams())


def test_a_bound_naming_another_field_follows_that_field():
    assert RobotParams(v_max_mps=0.5, v_min_mps=0.5).v_min_mps == 0.5
    with pytest.raises(ValueError, match=r"RobotParams\.v_min_mps must be in \[0, 0.5\] \[m/s\], got 0.6"):
        RobotParams(v_max_mps=0.5, v_min_mps=0.6)
    with pytest.raises(ValueError, match=r"DwaParams\.dt_s"):
        DwaParams(horizon_s=0.2, dt_s=0.3)


def test_values_are_normalised():
    r = RobotParams(radius_m=1)
    assert type(r.radius_m) is float
    q = QLearningParams(episodes=np.int64(10))
    assert type(q.episodes) is int
    assert ScenarioParams(static_fraction=[0.1, 0.2]).static_fraction == (0.1, 0.2)


def test_check_number_refuses_bools_strings_and_nan_and_allows_inf_only_as_the_bound():
    for bad in (True, "1", None, math.nan, math.inf):
        with pytest.raises(ValueError, match="x must be "):
            check_number("x", bad, lo=0.0)
    assert check_number("x", math.inf, lo=0.0, hi=math.inf) == math.inf


def test_validate_params_works_on_any_param_dataclass():
    from spraypath.core.params import param

    @dataclasses.dataclass(frozen=True)
    class Demo:
        k: int = param(2, lo=1, hi=3, doc="a count")

        def __post_init__(self) -> None:
            validate_params(self)

    assert Demo().k == 2
    with pytest.raises(ValueError, match=r"Demo\.k must be in \[1, 3\], got 4"):
        Demo(k=4)


def test_no_private_validators_are_left():
    """robot._check, qlearning._check, scenario._range, segments._number: replaced by core.params."""
    for path in CORE.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        names = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}
        assert not names & {"_check", "_range", "_nonneg"}, path
        if path.name in ("segments.py", "params.py", "robot.py", "qlearning.py"):
            assert not names & {"_number", "_num", "_pair"}, path
