"""``spraypath studio [MAP]``: the interactive 3D studio in the browser (viser)."""

from __future__ import annotations

import argparse
import sys
import time

from ._bagopts import add_map_source_options, map_source_kwargs
from ._params import add_resolution_option, add_unknown_value_option, map_resolution, unknown_value


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "studio",
        help="open the interactive 3D studio (edit maps, plan, inspect, export) in the browser",
        description="Start the spraypath studio and print its URL. Each browser tab gets its own "
        "workspace; edits are autosaved and restored after a restart.",
    )
    p.add_argument(
        "map", nargs="?", default=None, metavar="MAP",
        help="map to open: a file (.map, .yaml, .pgm, .png, .npz), a ROS 2 bag (directory, .mcap, .db3), "
        "a 3-D scan (.ply, .obj, .stl, .glb, .xyz: drawn in the Scan tab, its grid the map), "
        "random:SIZE:DENSITY:SEED, tunnel:SEED or preset:NAME (default: the bundled coal-mine roadway map)",
    )
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1; anything else opens it to the network, needs a token: "
                   "see SECURITY.md)")
    p.add_argument("--port", type=int, default=8080, help="port (default 8080; the next free one if it is in use)")
    p.add_argument("--token", default=None, metavar="TOKEN",
                   help="access token required in every URL (/t/TOKEN/); generated and printed when --host is not "
                   "loopback, off on loopback unless given")
    p.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                   help="another host name browsers may use to reach the studio (e.g. behind a proxy); repeatable")
    p.add_argument("--workspace", default=None, metavar="DIR",
                   help="autosave folder (default ~/.spraypath/workspace or $SPRAYPATH_WORKSPACE)")
    p.add_argument("--no-autosave", action="store_true", help="do not save or restore workspaces")
    add_unknown_value_option(p)
    add_resolution_option(p)
    add_map_source_options(p)
    p.set_defaults(func=run)


def _warm_in_background() -> None:
    """Compile (first run on a machine) or cache-load the numba kernels off the event loop, so the
    first Plan or animation does not wait for the JIT. The planning forkserver starts after that
    (or with the first plan, whichever comes first) and prepares only the pipeline's kernels
    (:func:`studio.plan_service._warm_up`), not every planner's."""
    import threading

    def job() -> None:
        from spraypath.core.warmup import warmup

        try:
            took = warmup()
            from spraypath.studio.plan_service import prestart_children

            prestart_children()  # plans run in children of the forkserver: start it before the first Plan
        except Exception as exc:  # a failed warm-up only costs speed; planning reports real errors
            print(f"  (kernel warm-up failed: {exc}; the first plan will compile instead)", file=sys.stderr, flush=True)
            return
        if took > 3.0:
            print(f"  compiled the numba kernels in {took:.0f} s (cached for the next start)", flush=True)

    threading.Thread(target=job, name="spraypath-warmup", daemon=True).start()


def run(args: argparse.Namespace) -> int:
    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port must be in [0, 65535], got {args.port}")
    import signal

    from spraypath.studio.app import StudioApp
    from spraypath.studio.guard import is_loopback_host

    import warnings

    from ._common import print_load_warnings

    from spraypath.core.io import MapLoadWarning

    options = {**map_source_kwargs(args), "unknown_value": unknown_value(args), "resolution": map_resolution(args)}
    caught: list = []
    try:
        with warnings.catch_warnings(record=True) as caught:  # the map's warnings: one line each, CLI wording
            warnings.simplefilter("always")
            app = StudioApp(args.map, host=args.host, port=args.port, workspace=args.workspace,
                            autosave=not args.no_autosave, token=args.token, allowed_hosts=tuple(args.allow_host),
                            map_options=options)
    finally:  # also when the studio cannot start: the map's warning may be why
        print_load_warnings([w for w in caught if isinstance(w.message, MapLoadWarning)], "studio")
        for w in caught:  # anything else as Python shows it
            if not isinstance(w.message, MapLoadWarning):
                warnings.showwarning(w.message, w.category, w.filename, w.lineno)

    def _term(_signum, _frame) -> None:  # SIGTERM flushes the autosave like Ctrl+C
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _term)
    g = app.initial_grid
    if not is_loopback_host(args.host):
        bar = "!" * 78
        print(f"{bar}\n  WARNING: the studio listens on {args.host}, not only on this machine. Anyone who can reach\n"
              f"  this address and has the URL below (with its token) can use the studio: edit maps,\n"
              f"  upload files, run planners. Traffic is plain HTTP (use an SSH tunnel or a TLS proxy). See SECURITY.md.\n{bar}",
              file=sys.stderr, flush=True)
    print(f"spraypath studio: {app.url}" + (f"  ({app.port_note})" if app.port_note else ""), flush=True)
    print(
        f"  map {g.name or args.map or 'default'}: {g.width} x {g.height} cells at {g.resolution:g} m/cell"
        + (f"; workspace {app.workspace.root}" if app.workspace else "; autosave off"),
        flush=True,
    )
    print("  open the URL in a browser; Ctrl+C stops the server", flush=True)
    _warm_in_background()
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        print("spraypath studio: stopping", file=sys.stderr, flush=True)
    finally:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)  # a second SIGTERM must not cut the final save short
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        alarm = getattr(signal, "SIGALRM", None)
        if alarm is not None:  # the stop itself is bounded (a minute of final saves): past that, the kernel ends it
            signal.signal(alarm, signal.SIG_DFL)
            signal.alarm(STOP_DEADLINE_S)
        try:
            saved = app.stop() is not False
        finally:
            if alarm is not None:
                signal.alarm(0)
    if not saved:
        errors = list(getattr(app, "final_save_errors", None) or ["unknown error"])
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        print(f"spraypath studio: error: the final save failed: {errors[0]}{more}; recent edits may be lost",
              file=sys.stderr, flush=True)
        return 1
    return 0


STOP_DEADLINE_S = 90
"""Longest a stop (SIGTERM, Ctrl+C) may take [s]: the final saves wait up to 60 s for a slow disk;
if the stop has not returned after this, SIGALRM's default action ends the process. Planning
children are killed at the stop's start and edits run on daemon threads, so nothing else holds
the studio open."""
