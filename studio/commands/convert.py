"""``spraypath convert IN OUT``: read a map in any accepted form, write it in the format OUT names."""

from __future__ import annotations

import argparse

from ._bagopts import add_map_source_options, map_source_kwargs


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "convert",
        help="convert a map between formats (MovingAI, ROS YAML+PGM, PNG/PGM, .npz; or a generator spec)",
        description="Read IN (a map file, random:SIZE:DENSITY:SEED, tunnel:SEED or preset:NAME) and write "
        "OUT by its extension: .yaml (ROS map_server YAML + PGM beside it), .npz (spraypath native, "
        "keeps all metadata), .png/.pgm (image, black = obstacle).",
    )
    p.add_argument("input", metavar="IN", help="map to read: a file path, a ROS 2 bag or a generator spec")
    p.add_argument("output", metavar="OUT", help="file to write (.yaml, .yml, .npz, .png, .pgm)")
    p.add_argument("--unknown-free", action="store_true",
                   help="treat unknown cells of a ROS map or bag as free (default: obstacles)")
    p.add_argument("--threshold", type=float, default=0.5, metavar="T",
                   help="for image input: brightness in [0, 1] below which a pixel is an obstacle (default 0.5)")
    add_map_source_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys
    import warnings

    from spraypath.core.io import describe_map, load_map, save_map

    with warnings.catch_warnings(record=True) as caught:  # a loader warning is one line, as in plan/track
        warnings.simplefilter("always")
        grid = load_map(args.input, unknown_is_obstacle=not args.unknown_free, image_threshold=args.threshold,
                        **map_source_kwargs(args))
    for msg in dict.fromkeys(str(w.message) for w in caught):
        print(f"spraypath convert: warning: {msg}", file=sys.stderr)
    written = save_map(grid, args.output)
    print(f"wrote {', '.join(str(p) for p in written)}: {describe_map(grid)}")
    return 0
