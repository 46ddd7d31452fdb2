"""``spraypath generate SPEC --out FILE``: write a generated map (random or coal-mine roadway)."""

from __future__ import annotations

import argparse


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "generate",
        help="write a generated map: random:SIZE:DENSITY:SEED or tunnel:SEED[:RESOLUTION]",
        description="Generate a map and write it by the extension of --out (.yaml = ROS YAML + PGM, "
        ".npz, .png, .pgm). The start and goal go into the file (spraypath_start/spraypath_goal in "
        "a ROS YAML). The bundled map is: spraypath generate tunnel:7 --out assets/tunnel_default.yaml",
    )
    p.add_argument("spec", metavar="SPEC",
                   help="random:SIZE:DENSITY:SEED[:RESOLUTION] (SIZE = N or WxH) or tunnel:SEED[:RESOLUTION]")
    p.add_argument("--out", required=True, metavar="FILE", help="file to write (.yaml, .yml, .npz, .png, .pgm)")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", dest="overrides",
                   help="tunnel only: override a TunnelParams field, e.g. --set length_m=60 (repeatable)")
    p.set_defaults(func=run)


def _parse_overrides(items: list[str]) -> dict:
    import dataclasses

    from spraypath.core.generators import TunnelParams

    fields = {f.name: f for f in dataclasses.fields(TunnelParams)}
    out: dict = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or name not in fields:
            raise ValueError(f"--set {item!r}: expected NAME=VALUE with NAME one of {', '.join(fields)}")
        kind = fields[name].type
        try:
            if kind in ("bool", bool):
                if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                    raise ValueError
                out[name] = text.lower() in ("true", "1", "yes")
            elif kind in ("int", int):
                out[name] = int(text)
            else:
                out[name] = float(text)
        except ValueError:
            what = {"bool": "true or false", "int": "an integer"}.get(str(kind), "a number")
            raise ValueError(f"--set {item!r}: {name} must be {what}, got {text!r}") from None
    return out


def run(args: argparse.Namespace) -> int:
    from spraypath.core.io import describe_map, load_map, save_map

    spec = args.spec.strip()
    kind = spec.split(":", 1)[0].lower()
    if kind not in ("random", "tunnel") or ":" not in spec:
        raise ValueError(f"SPEC must be random:SIZE:DENSITY:SEED[:RESOLUTION] or tunnel:SEED[:RESOLUTION], got {spec!r}")
    if args.overrides:
        if kind != "tunnel":
            raise ValueError("--set applies to tunnel:SEED specs only")
        from spraypath.core.io.dispatch import load_tunnel_spec

        grid = load_tunnel_spec(spec, **_parse_overrides(args.overrides))
    else:
        grid = load_map(spec)
    written = save_map(grid, args.out)
    print(f"wrote {', '.join(str(p) for p in written)}: {describe_map(grid)}")
    return 0
