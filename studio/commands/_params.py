"""Parameters from the command line: ``--safety``, ``--robot-radius``, ``--margin``, ``--set
section.field=VALUE`` (repeatable) and ``--params FILE.yaml``, for every field of every params
dataclass a command uses.

Values are parsed by the field's kind (the same :func:`studio.params_gui.param_fields` the studio's
forms are built from, i.e. the fields' metadata, :mod:`core.params`) and validated by the dataclass
itself (its ``__post_init__``, :func:`core.params.validate_params`), exactly as the studio's forms are.
``--list-params`` prints each field's default, unit, range and source from the same metadata. A bad section, field or value raises ``ValueError`` with one line naming
it, which the CLI prints with exit status 2.

A ``--params`` file is a YAML mapping ``section: {field: value}``; ``--set`` wins over the file, and
``--robot-radius``/``--robot-length``/``--robot-width``/``--robot-offset``/``--margin``/``--safety``/
``--unknown`` win over both. ``--robot-length`` with ``--robot-width`` make the robot a rectangle
with a heading (``robot.length_m``, ``robot.width_m``, ``robot.offset_m``), planned by the
heading-aware lattice (section ``lattice``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

__all__ = ["add_param_options", "add_unknown_value_option", "add_resolution_option", "sections_for", "params_from_args", "SECTION_HELP"]

SECTION_HELP = {
    "robot": "spraypath.core.robot.RobotParams: footprint (radius_m, or length_m/width_m/offset_m; margin_m) and speed limits",
    "safety": "spraypath.core.safety.SafetyParams: profile (robot|paper), unknown (obstacle|free)",
    "astar": "spraypath.core.planners.AStarParams: traditional and fixed-neighbourhood A*",
    "adaptive": "spraypath.core.planners.AdaptiveAStarParams: adaptive A* (Eq 3-7)",
    "pipeline": "spraypath.core.safety.PipelineParams: mode, segment_threshold_cells (paper profile)",
    "qlearning": "spraypath.core.safety.QLearningParams: the Q-learning repair (Eq 11-15)",
    "bspline": "spraypath.core.safety.BSplineParams: the B-spline (Eq 8-10)",
    "lattice": "spraypath.core.planners.lattice.LatticeParams: the heading-aware lattice (rectangular robots)",
    "dwa": "spraypath.core.control.DwaParams: the DWA (track only)",
    "sim": "spraypath.core.control.SimParams: the simulation loop (track only)",
    "scenario": "spraypath.core.control.ScenarioParams: the Sec 4.4 obstacles (track only)",
}


def _classes() -> dict[str, type]:
    from spraypath.core.control import DwaParams, ScenarioParams, SimParams
    from spraypath.core.planners import AdaptiveAStarParams, AStarParams
    from spraypath.core.planners.lattice import LatticeParams
    from spraypath.core.robot import RobotParams
    from spraypath.core.safety import BSplineParams, PipelineParams, QLearningParams
    from spraypath.core.safety.profile import SafetyParams

    return {
        "robot": RobotParams, "safety": SafetyParams, "astar": AStarParams, "adaptive": AdaptiveAStarParams,
        "pipeline": PipelineParams, "qlearning": QLearningParams, "bspline": BSplineParams,
        "lattice": LatticeParams, "dwa": DwaParams, "sim": SimParams, "scenario": ScenarioParams,
    }


def sections_for(command: str) -> tuple[str, ...]:
    """The ``--set`` sections a command accepts."""
    if command == "robustness":  # experiment robustness: the robot only (its sweep fixes the rest)
        return ("robot",)
    base = ("robot", "safety", "astar", "adaptive", "pipeline", "qlearning", "bspline", "lattice")
    return base + (("dwa", "sim", "scenario") if command == "track" else ())


def add_robot_options(g: Any, *, prefix: str = "") -> None:
    """The robot's footprint and margin options (``--robot-radius/-length/-width/-offset``,
    ``--margin``), shared by ``plan``/``track``/``spray`` and ``experiment robustness``; ``prefix``
    starts each help text (e.g. ``"robustness: "``)."""
    g.add_argument("--robot-radius", metavar="M", type=str, default=None,
                   help=prefix + "robot footprint radius [m] (default 0.4)")
    g.add_argument("--robot-length", metavar="M", type=str, default=None,
                   help=prefix + "body length [m] along the heading: with --robot-width the robot is a rectangle "
                        "with a heading, planned in (x, y, heading) instead of as the disc of --robot-radius")
    g.add_argument("--robot-width", metavar="M", type=str, default=None,
                   help=prefix + "body width [m] across the heading (with --robot-length)")
    g.add_argument("--robot-offset", metavar="M", type=str, default=None,
                   help=prefix + "where the rotation centre sits along the heading from the body centre [m]: "
                        "+ ahead, - behind (default 0; with --robot-length/--robot-width)")
    g.add_argument("--margin", metavar="M", type=str, default=None,
                   help=prefix + "safety margin on top of the footprint [m] (default 0.1)")


def add_param_options(p: argparse.ArgumentParser, command: str) -> None:
    """Add the safety/robot/parameter options to a subcommand's parser."""
    g = p.add_argument_group("robot and safety")
    g.add_argument("--safety", choices=("robot", "paper"), default=None,
                   help="safety profile: robot (default: configuration space of the robot's footprint, "
                        "unsafe = clearance < radius + margin, in metres) or paper (the paper's grid-cell "
                        "definitions, as the Table 4/5 reproduction uses)")
    add_robot_options(g)
    g.add_argument("--unknown", choices=("obstacle", "free"), default=None,
                   help="plan unknown (unmapped) cells as obstacles (default) or as free space")
    add_unknown_value_option(g)
    add_resolution_option(g)
    secs = sections_for(command)
    g.add_argument("--set", metavar="SECTION.FIELD=VALUE", action="append", default=[], dest="set_params",
                   help="set any parameter field, repeatable; sections: " + ", ".join(secs)
                        + " (see `spraypath " + command + " --list-params`)")
    g.add_argument("--params", metavar="FILE.yaml", default=None,
                   help="a YAML file of {section: {field: value}}; --set wins over it")
    g.add_argument("--list-params", action="store_true",
                   help="list every section and field with its default and unit, then exit")


def add_unknown_value_option(p: Any) -> None:
    """``--unknown-value V`` (``plan``, ``track``, ``spray``, ``convert``, ``studio``: one meaning)."""
    p.add_argument("--unknown-value", metavar="V", type=str, default=None,
                   help="read ROS map pixels of exactly this value as unknown whatever the YAML's thresholds "
                        "say (205 is SLAM's unknown grey)")


def add_resolution_option(p: Any) -> None:
    """``--resolution M``: the metres per cell of a map that stores no scale."""
    p.add_argument("--resolution", metavar="M", type=str, default=None,
                   help="metres per cell of a map that stores no scale (a MovingAI .map, a plain .png/.pgm; "
                        "default: 1 m/cell is assumed, and said); for a 3-D scan (spray), its grid's cell "
                        "(default 0.1 m)")


def map_resolution(args: argparse.Namespace) -> float | None:
    """``--resolution`` as a finite number > 0 [m/cell], or None."""
    import math

    v = getattr(args, "resolution", None)
    if v is None:
        return None
    try:
        r = float(str(v).strip())
    except ValueError:
        r = math.nan
    if not (math.isfinite(r) and r > 0):
        raise ValueError(f"--resolution must be a number of metres per cell > 0 (e.g. 0.05), got {v!r}")
    return r


def scale_text(grid: Any) -> str:
    """``"1 m/cell"``, with ``(assumed: the map stores no scale)`` for a map read without one."""
    text = f"{grid.resolution:g} m/cell"
    return text + (" (assumed: the map stores no scale)" if grid.meta.get("resolution_assumed") else "")


def scale_hint(grid: Any) -> str:
    """For a map read without a scale: what the CLI offers (``--resolution``, ``--safety paper``), else ""."""
    if not grid.meta.get("resolution_assumed"):
        return ""
    return (f" ({grid.resolution:g} m/cell was assumed: pass --resolution M for the map's real metres per cell, "
            "or --safety paper to judge safety in grid cells as the paper does)")


def list_params(command: str) -> str:
    """Every section and field with its default, unit, range and source (the field's metadata) and
    the first sentence of its doc."""
    from spraypath.studio.params_gui import param_fields

    classes = _classes()
    lines = []
    for sec in sections_for(command):
        lines.append(f"[{sec}]  {SECTION_HELP[sec]}")
        for f in param_fields(classes[sec]):
            if f.kind == "nested":
                continue
            doc = f.doc.split(". ")[0].rstrip(".") if f.doc else ""
            meta = f.spec.describe() if f.spec is not None else ""
            lines.append(f"  {sec}.{f.name} = {f.default!r}  {meta}  {doc}".rstrip())
    return "\n".join(lines)


def _parse_value(sec: str, spec, text: Any) -> Any:
    name = f"{sec}.{spec.name}"
    if not isinstance(text, str):
        return text  # from YAML: already typed; the dataclass validates it
    t = text.strip()
    if spec.kind == "bool":
        low = t.lower()
        if low in ("1", "true", "yes", "on"):
            return True
        if low in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"--set {name} must be true or false, got {text!r}")
    if spec.kind == "int":
        try:
            return int(t)
        except ValueError:
            raise ValueError(f"--set {name} must be an integer, got {text!r}") from None
    if spec.kind == "float":
        try:
            return float(t)
        except ValueError:
            raise ValueError(f"--set {name} must be a number, got {text!r}") from None
    if spec.kind == "optional":
        if t.lower() in ("", "none", "null"):
            return None
        try:
            return int(t) if spec.inner == "int" else float(t) if spec.inner == "float" else t
        except ValueError:
            raise ValueError(f"--set {name} must be a number or none, got {text!r}") from None
    if spec.kind == "pair":
        from spraypath.studio.params_gui import parse_pair

        return parse_pair(t, f"--set {name}")
    if spec.kind == "choice":
        for c in spec.choices:
            if str(c) == t:
                return c
        raise ValueError(f"--set {name} must be one of {', '.join(map(str, spec.choices))}, got {text!r}")
    return t


def _read_params_file(path: str) -> dict[str, dict[str, Any]]:
    from spraypath.core.io.yamlsafe import load_yaml as _load_yaml

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"--params {path}: cannot read it ({exc.strerror or exc})") from None
    doc = _load_yaml(text, source=f"--params {path}")
    if doc is None:
        return {}
    if not isinstance(doc, dict) or not all(isinstance(v, dict) for v in doc.values()):
        raise ValueError(f"--params {path}: expected a mapping of section: {{field: value}}")
    return {str(k): {str(f): v for f, v in d.items()} for k, d in doc.items()}


def params_from_args(args: argparse.Namespace, command: str) -> dict[str, Any]:
    """The params objects a command runs with, one per section, from ``--params``, ``--set`` and
    the short options; ValueError (one line) for a bad section, field or value."""
    from spraypath.studio.params_gui import param_fields

    classes = _classes()
    allowed = sections_for(command)
    raw: dict[str, dict[str, Any]] = {}
    if getattr(args, "params", None):
        for sec, d in _read_params_file(args.params).items():
            raw.setdefault(sec, {}).update(d)
    for item in getattr(args, "set_params", []) or []:
        if "=" not in item or "." not in item.split("=", 1)[0]:
            raise ValueError(f"--set expects SECTION.FIELD=VALUE (e.g. robot.radius_m=0.45), got {item!r}")
        key, value = item.split("=", 1)
        sec, fld = key.strip().split(".", 1)
        raw.setdefault(sec, {})[fld] = value
    short: dict[str, dict[str, Any]] = {"robot": {}, "safety": {}}  # Any: a value as the CLI gave it
    for opt, fld in (("robot_radius", "radius_m"), ("robot_length", "length_m"), ("robot_width", "width_m"),
                     ("robot_offset", "offset_m")):
        if getattr(args, opt, None) is not None:
            short["robot"][fld] = getattr(args, opt)
    if args.margin is not None:
        short["robot"]["margin_m"] = args.margin
    if args.safety is not None:
        short["safety"]["profile"] = args.safety
    if args.unknown is not None:
        short["safety"]["unknown"] = args.unknown
    for sec, d in short.items():
        if d:
            raw.setdefault(sec, {}).update(d)
    out: dict[str, Any] = {}
    for sec in raw:
        if sec not in allowed:
            raise ValueError(f"unknown parameter section {sec!r}; sections: {', '.join(allowed)}")
    for sec in allowed:
        cls = classes[sec]
        specs = {f.name: f for f in param_fields(cls) if f.kind != "nested"}
        kw = {}
        for fld, value in raw.get(sec, {}).items():
            if fld not in specs:
                raise ValueError(f"unknown parameter {sec}.{fld}; fields: {', '.join(specs)}")
            kw[fld] = _parse_value(sec, specs[fld], value)
        try:
            out[sec] = cls(**kw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"bad parameter in section {sec}: {exc}") from None
    return out


def unknown_value(args: argparse.Namespace) -> int | None:
    """``--unknown-value`` as an int in [0, 255], or None."""
    v = getattr(args, "unknown_value", None)
    if v is None:
        return None
    try:
        n = int(str(v).strip())
    except ValueError:
        raise ValueError(f"--unknown-value must be a pixel value 0..255, got {v!r}") from None
    if not 0 <= n <= 255:
        raise ValueError(f"--unknown-value must be a pixel value 0..255, got {v!r}")
    return n




def load_map_for_cli(args: argparse.Namespace, command: str):
    """Load ``args.map`` with ``--unknown-value``; print each loader warning once as one line."""
    import warnings

    from spraypath.core.io import load_map

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        grid = load_map(args.map, unknown_value=unknown_value(args), map_topic=getattr(args, "map_topic", "/map"),
                        map_time_s=getattr(args, "map_time", None),  # a bag's topic and time (--map-topic/--map-time)
                        resolution=map_resolution(args))
    from ._common import print_load_warnings

    print_load_warnings(caught, command)
    return grid


def endpoints_for_cli(grid, start_text: str | None, goal_text: str | None, *, robot, parse_cell) -> tuple[tuple[int, int], tuple[int, int], str]:
    """Start and goal cells: the options, else the map's own, else :func:`default_endpoints`
    (a long geodesic through the largest free region the footprint fits); and a note saying which."""
    from spraypath.core.safety.profile import default_endpoints

    s = parse_cell(start_text, "start") if start_text is not None else grid.meta.get("start")
    g = parse_cell(goal_text, "goal") if goal_text is not None else grid.meta.get("goal")
    note = ""
    if s is None or g is None:
        if robot.footprint is not None:
            from spraypath.core.safety.oriented import footprint_endpoints

            ds, dg = footprint_endpoints(grid, robot=robot)
        else:
            ds, dg = default_endpoints(grid, robot=robot)
        note = "(the map has no start/goal of its own: chose the ends of a long route through its largest free region)"
        s = s if s is not None else ds
        g = g if g is not None else dg
    return (int(s[0]), int(s[1])), (int(g[0]), int(g[1])), note


def check_endpoints_for_cli(grid, start, goal, *, safety, robot, lattice=None) -> None:
    """Check start and goal as the planners will (on the map, free, known, room for the footprint)
    before any kernel is compiled or any work is done, so a bad cell fails at once with the named
    :class:`~core.errors.PlanningError`."""
    from spraypath.core.safety.profile import safety_model

    if robot.footprint is not None:  # a rectangle: room for the polygon at some heading
        from spraypath.core.safety.oriented import check_footprint_endpoint, disc_model

        model = disc_model(grid, robot=robot, safety=safety)
        on = grid if safety.unknown == "obstacle" else model.map_grid
        kw = {} if lattice is None else {"params": lattice}
        check_footprint_endpoint(model, robot, start, name="start", grid=on, **kw)
        check_footprint_endpoint(model, robot, goal, name="goal", grid=on, **kw)
        return
    model = safety_model(grid, safety=safety, robot=robot)
    on = grid if safety.unknown == "obstacle" else model.map_grid
    model.check_endpoint(start, name="start", grid=on)
    model.check_endpoint(goal, name="goal", grid=on)
