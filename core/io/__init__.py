"""Map readers, writers and the one map argument form (``load_map``) every command accepts.

* :func:`load_map` / :func:`save_map`: dispatch on a file's extension or a generator spec
  (``random:SIZE:DENSITY:SEED``, ``tunnel:SEED``, ``preset:NAME``); see :mod:`core.io.dispatch`.
* Formats, one module each: :mod:`~core.io.movingai` (``.map``/``.scen``, read),
  :mod:`~core.io.ros` (map_server YAML + PGM), :mod:`~core.io.image` (PNG/PGM with a threshold),
  :mod:`~core.io.native` (``.npz`` with metadata), :mod:`~core.io.rosbag` (ROS 2 bags: the
  ``nav_msgs/OccupancyGrid`` of a rosbag2 folder or ``.mcap``/``.db3`` file; optional ``rosbags``).
  Every reader rejects a bad file with a :class:`MapFormatError` naming the file and what is wrong.
* Hardening shared by every reader and writer: one cell cap checked from headers before anything
  is decoded (:mod:`~core.io.limits`, :class:`MapTooLarge`), a bag's unpacking budget derived from
  it and checked before anything is unpacked (:mod:`~core.io.bagcheck`), YAML without aliases
  (:mod:`~core.io.yamlsafe`), atomic writes (:mod:`~core.io.atomic`).
"""

from .dispatch import ACCEPTED_FORMS as ACCEPTED_FORMS
from .dispatch import describe_map as describe_map
from .dispatch import list_presets as list_presets
from .dispatch import load_map as load_map
from .dispatch import save_map as save_map
from .errors import MapFormatError as MapFormatError
from .errors import MapLoadWarning as MapLoadWarning
from .errors import MapTooLarge as MapTooLarge
from .limits import DEFAULT_MAX_CELLS as DEFAULT_MAX_CELLS
from .limits import cell_limit as cell_limit
from .image import load_image_map as load_image_map
from .image import save_image_map as save_image_map
from .movingai import ScenEntry as ScenEntry
from .movingai import load_movingai_map as load_movingai_map
from .movingai import load_movingai_scen as load_movingai_scen
from .native import load_native_map as load_native_map
from .native import save_native_map as save_native_map
from .ros import load_ros_map as load_ros_map
from .ros import save_ros_map as save_ros_map
from .rosbag import load_bag_map as load_bag_map
