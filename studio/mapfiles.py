"""Uploads and downloads of maps, GUI-free (the Map panel calls these).

Uploads accepted: a MovingAI ``.map``, a ROS map as its ``.yaml`` and image (``.pgm``/``.png``)
uploaded one after the other in either order, or both in one ``.zip``, a ``.png``/``.pgm`` image
on its own (dark = obstacle), a spraypath ``.npz``, or a ROS 2 bag: its ``.mcap``/``.db3`` file or
a ``.zip`` of the rosbag2 folder. A bag with several ``nav_msgs/OccupancyGrid`` topics is not
loaded at once: :attr:`UploadCollector.bag_topics` lists them and :meth:`UploadCollector.open_bag_topic`
opens the one picked (checked against that list). Reading is ``core.io.load_map``'s: a bad
file raises :class:`core.io.MapFormatError` (a ValueError) with a message naming the problem, and
the caller keeps the current map.

Downloads: the edited map as ROS YAML + PGM in a zip, or as the native ``.npz``; start and goal
travel in the map's metadata.
"""

from __future__ import annotations

import dataclasses
import io
import re
import shutil
import tempfile
import zipfile
from pathlib import Path, PurePosixPath


from spraypath.core.grid import GridMap

__all__ = ["UploadCollector", "map_zip_bytes", "map_npz_bytes", "safe_stem", "UPLOAD_SUFFIXES", "MAX_UPLOAD_BYTES"]

UPLOAD_SUFFIXES = (".map", ".yaml", ".yml", ".pgm", ".png", ".npz", ".mcap", ".db3", ".zip")
MAX_UPLOAD_BYTES = 256 * 1024 * 1024


def safe_stem(name: str, default: str = "map") -> str:
    """A file-name-safe stem from a map name (``tunnel:7`` -> ``tunnel_7``)."""
    s = re.sub(r"[^A-Za-z0-9._-]+", "_", (name or "").strip()).strip("._")
    s = re.sub(r"\.(map|ya?ml|pgm|png|npz)$", "", s, flags=re.I)
    return s[:80] or default


def _with_endpoints(grid: GridMap, start, goal) -> GridMap:
    meta = {k: v for k, v in grid.meta.items() if k not in ("format", "source", "ros", "image", "native")}
    if start is not None:
        meta["start"] = tuple(int(v) for v in start)
    if goal is not None:
        meta["goal"] = tuple(int(v) for v in goal)
    return dataclasses.replace(grid, meta=meta)  # keeps unknown cells and the origin yaw


def map_zip_bytes(grid: GridMap, *, start=None, goal=None, stem: str | None = None) -> tuple[str, bytes]:
    """``(file name, bytes)`` of a zip holding ``<stem>.yaml`` and ``<stem>.pgm`` (ROS map_server)."""
    from spraypath.core.io import save_map

    stem = stem or safe_stem(grid.name)
    g = _with_endpoints(grid, start, goal)
    with tempfile.TemporaryDirectory(prefix="spraypath-dl-") as tmp:
        files = save_map(g, Path(tmp) / f"{stem}.yaml")
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for f in files:
                z.write(f, arcname=Path(f).name)
    return f"{stem}.zip", buf.getvalue()


def map_npz_bytes(grid: GridMap, *, start=None, goal=None, stem: str | None = None) -> tuple[str, bytes]:
    """``(file name, bytes)`` of the native ``.npz``."""
    from spraypath.core.io import save_map

    stem = stem or safe_stem(grid.name)
    g = _with_endpoints(grid, start, goal)
    with tempfile.TemporaryDirectory(prefix="spraypath-dl-") as tmp:
        (f,) = save_map(g, Path(tmp) / f"{stem}.npz")
        return f"{stem}.npz", Path(f).read_bytes()


def _yaml_image_ref(path: Path) -> str | None:
    """The raw ``image:`` value of a ROS map YAML (None if it has none or is not YAML)."""
    from spraypath.core.io import MapFormatError
    from spraypath.core.io.yamlsafe import YAMLAliasRefused, YAMLRefused, load_yaml

    try:  # the one YAML reader: no aliases, bounded size and depth (core.io.yamlsafe)
        doc = load_yaml(path.read_text(errors="replace"), source=path.name)
    except YAMLAliasRefused:
        raise MapFormatError(f"{path.name}: YAML aliases (*name) are not accepted in an uploaded map") from None
    except YAMLRefused:
        return None
    img = doc.get("image") if isinstance(doc, dict) else None
    return str(img) if img not in (None, "") else None


def _yaml_image_name(path: Path) -> str | None:
    img = _yaml_image_ref(path)
    return PurePosixPath(img.replace("\\", "/")).name if img else None


IMAGE_REF_REFUSED = "the YAML's image: must name a file inside the upload (a relative name, no absolute path, no '..')"
"""The one message for any ``image:`` that points outside the upload: it says nothing about
whether such a file exists on the server."""


def _image_inside(yaml_path: Path, root: Path, base: str) -> None:
    """Raise MapFormatError unless the YAML's ``image:`` names a file inside ``root``."""
    from spraypath.core.io import MapFormatError

    img = _yaml_image_ref(yaml_path)
    if img is None:
        raise MapFormatError(f"{base}: not a ROS map YAML (no 'image:' key)")
    p = PurePosixPath(img.replace("\\", "/"))
    if p.is_absolute() or ".." in p.parts or re.match(r"^[A-Za-z]:", img) or "\x00" in img or img.startswith("~"):
        raise MapFormatError(f"{base}: {IMAGE_REF_REFUSED}")
    target = (yaml_path.parent / Path(*p.parts)).resolve()
    try:
        target.relative_to(root.resolve())
    except ValueError:
        raise MapFormatError(f"{base}: {IMAGE_REF_REFUSED}") from None
    if not target.is_file():
        raise MapFormatError(f"{base}: its image {p.name} is not in the upload; upload it too (or both in a .zip)")


class UploadCollector:
    """Turns uploaded files into a map. ``add(name, content)`` returns ``(grid, message)``:
    a :class:`GridMap` once a map is complete, or ``(None, what is still needed)`` after the
    first half of a ROS pair. Raises ``ValueError`` (``MapFormatError``) for a bad file."""

    def __init__(self) -> None:
        self._dir = Path(tempfile.mkdtemp(prefix="spraypath-upload-"))
        self._pending_yaml: Path | None = None
        self._pending_bag: Path | None = None
        self.bag_topics: list[str] = []
        """OccupancyGrid topics of the last uploaded bag, when it has several (else empty)."""

    def close(self) -> None:
        shutil.rmtree(self._dir, ignore_errors=True)

    def _store(self, name: str, content: bytes) -> Path:
        p = self._dir / Path(name).name
        p.write_bytes(content)
        return p

    def add(self, name: str, content: bytes) -> tuple[GridMap | None, str]:
        from spraypath.core.io import MapFormatError, load_map

        base = Path(name or "").name
        suffix = Path(base).suffix.lower()
        if not base or suffix not in UPLOAD_SUFFIXES:
            raise MapFormatError(
                f"{base or '(no name)'}: not a map file; upload a MovingAI .map, a ROS .yaml and its .pgm/.png "
                f"(or both in a .zip), a .png/.pgm image, a spraypath .npz, or a ROS 2 bag (.mcap, .db3, "
                f"or its folder in a .zip)"
            )
        if len(content) == 0:
            raise MapFormatError(f"{base}: the file is empty")
        if len(content) > MAX_UPLOAD_BYTES:
            raise MapFormatError(f"{base}: {len(content) / 2**20:.0f} MiB is too large (limit {MAX_UPLOAD_BYTES // 2**20} MiB)")
        if suffix == ".zip":
            return self._add_zip(base, content)
        if suffix in (".mcap", ".db3"):
            d = Path(tempfile.mkdtemp(dir=self._dir))
            p = d / base
            p.write_bytes(content)
            return self._add_bag(p, p.name)
        path = self._store(base, content)
        if suffix in (".yaml", ".yml"):
            ref = _yaml_image_ref(path)
            if ref is None:
                raise MapFormatError(f"{base}: not a ROS map YAML (no 'image:' key)")
            p = PurePosixPath(ref.replace("\\", "/"))
            if p.is_absolute() or ".." in p.parts or re.match(r"^[A-Za-z]:", ref) or ref.startswith("~"):
                raise MapFormatError(f"{base}: {IMAGE_REF_REFUSED}")
            img = p.name
            if not (self._dir / img).is_file():
                self._pending_yaml = path
                return None, f"{base} received; now upload its image {img}"
            self._pending_yaml = None
            return self._load(path, load_map), ""
        if suffix in (".pgm", ".png") and self._pending_yaml is not None and _yaml_image_name(self._pending_yaml) == base:
            y = self._pending_yaml
            self._pending_yaml = None
            return self._load(y, load_map), ""
        return self._load(path, load_map), ""

    def _add_bag(self, path: Path, label: str) -> tuple[GridMap | None, str]:
        """A bag: its one OccupancyGrid topic, ``/map``'s error if it has none, or a pick."""
        from spraypath.core.io import MapFormatError, load_map
        from spraypath.core.io.rosbag import grid_topics

        self.bag_topics, self._pending_bag = [], None
        try:
            topics = grid_topics(path)
        except (ValueError, OSError) as exc:
            raise MapFormatError(str(exc).replace(str(path.parent) + "/", "")) from None
        if len(topics) > 1:
            self.bag_topics, self._pending_bag = topics, path
            return None, f"{label} has {len(topics)} map topics ({', '.join(topics)}); pick one and press Open topic"
        return self._load(path, lambda p: load_map(p, map_topic=topics[0] if topics else "/map")), ""

    def open_bag_topic(self, topic: str) -> GridMap:
        """The map on ``topic`` of the bag awaiting a pick; ValueError for a topic not offered."""
        from spraypath.core.io import MapFormatError, load_map

        if self._pending_bag is None or topic not in self.bag_topics:
            raise MapFormatError(f"{topic!r} is not a map topic of the uploaded bag; upload the bag again")
        path = self._pending_bag
        return self._load(path, lambda p: load_map(p, map_topic=topic))

    def _load(self, path: Path, load_map) -> GridMap:
        from spraypath.core.io import MapFormatError

        if path.suffix.lower() in (".yaml", ".yml"):
            _image_inside(path, self._dir, path.name)
        try:
            grid = load_map(path)
        except (ValueError, OSError) as exc:  # name the uploaded file, not our temporary copy
            msg = str(exc).replace(str(path), path.name).replace(str(path.parent) + "/", "").replace(str(self._dir) + "/", "")
            raise MapFormatError(msg) from None
        if not grid.name:
            grid = dataclasses.replace(grid, name=path.stem)
        return grid

    def _add_zip(self, base: str, content: bytes) -> tuple[GridMap | None, str]:
        from spraypath.core.io import MapFormatError, load_map

        try:
            zf = zipfile.ZipFile(io.BytesIO(content))
        except zipfile.BadZipFile:
            raise MapFormatError(f"{base}: not a valid zip file") from None
        out = Path(tempfile.mkdtemp(dir=self._dir))
        names = []
        total = 0
        with zf:
            for info in zf.infolist():
                n = Path(info.filename).name
                if info.is_dir() or not n or Path(n).suffix.lower() not in UPLOAD_SUFFIXES[:-1]:
                    continue
                total += info.file_size
                if total > MAX_UPLOAD_BYTES:
                    raise MapFormatError(f"{base}: unpacks to more than {MAX_UPLOAD_BYTES // 2**20} MiB")
                (out / n).write_bytes(zf.read(info))
                names.append(n)
        if "metadata.yaml" in names and any(Path(n).suffix.lower() in (".mcap", ".db3") for n in names):
            return self._add_bag(out, base)  # a rosbag2 folder (its files are named in metadata.yaml)
        for pref in ((".yaml", ".yml"), (".map",), (".npz",), (".pgm", ".png")):
            for n in sorted(names):
                if Path(n).suffix.lower() in pref:
                    return self._load(out / n, load_map), ""
        raise MapFormatError(f"{base}: the zip holds no map file (.yaml+.pgm, .map, .npz, .png, or a rosbag2 folder)")
