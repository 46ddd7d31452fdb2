"""Options shared by the commands that read maps from, or write results to, ROS 2 bags."""

from __future__ import annotations

import argparse

BAG_FORMATS = ("mcap", "sqlite3", "db3")


def add_map_source_options(p: argparse.ArgumentParser) -> None:
    """``--map-topic`` and ``--map-time``, for a MAP that is a ROS 2 bag."""
    g = p.add_argument_group("maps from ROS 2 bags (MAP a rosbag2 directory, .mcap or .db3; needs spraypath[bags])")
    g.add_argument("--map-topic", default="/map", metavar="TOPIC",
                   help="the nav_msgs/OccupancyGrid topic to read (default /map)")
    g.add_argument("--map-time", type=float, default=None, metavar="SECONDS",
                   help="take the latest map message recorded at or before SECONDS after the bag's start "
                        "(default: the bag's latest)")


def map_source_kwargs(args: argparse.Namespace) -> dict:
    """``load_map`` keywords from :func:`add_map_source_options`' options."""
    return {"map_topic": args.map_topic, "map_time_s": args.map_time}


def add_bag_out_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--out-bag DIR`` and ``--bag-format``."""
    p.add_argument("--out-bag", metavar="DIR",
                   help=f"write {what} as a ROS 2 bag (a new rosbag2 directory; ros2 bag play, Foxglove; needs spraypath[bags])")
    p.add_argument("--bag-format", choices=BAG_FORMATS, default="mcap",
                   help="storage of --out-bag: mcap (default) or sqlite3 (.db3; 'db3' is the same)")


def check_bag_out(args: argparse.Namespace):
    """The validated ``--out-bag`` path (before any work is done), or None."""
    if not getattr(args, "out_bag", None):
        return None
    from spraypath.core.io.rosbag import check_bag_target

    return check_bag_target(args.out_bag, storage=args.bag_format)
