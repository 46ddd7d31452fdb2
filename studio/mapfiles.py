"""Uploads and downloads of maps, GUI-free (the Map panel calls these).

Uploads accepted: a MovingAI ``.map``, a ROS map as its ``.yaml`` and image (``.pgm``/``.png``)
uploaded one after the other in either order, or both in one ``.zip``, a ``.png``/``.pgm`` image
on its own (dark = obstacle), a spraypath ``.npz``, or a ROS 2 bag: its ``.mcap``/``.db3`` file or
a ``.zip`` of the rosbag2 folder, or a 3-D scan (``.ply``, ``.obj``, ``.stl``, ``.glb``, ``.xyz``:
sliced into a grid at 0.1 m, :func:`core.scan.scan_grid`, its header caps checked first). A bag with several ``nav_msgs/OccupancyGrid`` topics is not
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
from typing import Any, Callable


from spraypath.core.grid import GridMap

__all__ = ["UploadCollector", "map_zip_bytes", "map_npz_bytes", "safe_stem", "UPLOAD_SUFFIXES", "MAX_UPLOAD_BYTES"]

UPLOAD_SUFFIXES = (".map", ".yaml", ".yml", ".pgm", ".png", ".npz", ".mcap", ".db3", ".ply", ".obj", ".stl", ".glb", ".xyz", ".zip")
"""Endings an upload may have (``.zip`` last: a zip's members may have the others)."""
MAX_UPLOAD_BYTES = 256 * 1024 * 1024
SCAN_SUFFIXES = (".ply", ".obj", ".stl", ".glb", ".xyz")
"""Upload endings read as a 3-D scan (:mod:`studio.scanfiles`)."""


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


def _zip_member_suffix(name: str) -> str:
    """A zip member's map suffix: ``.mcap`` for ``x.mcap`` and for a rosbag2 file-compressed
    ``x.mcap.zstd`` (likewise ``.db3``), else the last suffix."""
    p = Path(name.lower())
    if p.suffix == ".zstd" and Path(p.stem).suffix in (".mcap", ".db3"):
        return Path(p.stem).suffix
    return p.suffix


class UploadCollector:
    """Turns uploaded files into a map. ``add(name, content)`` returns ``(grid, message)``:
    a :class:`GridMap` once a map is complete, or ``(None, what is still needed)`` after the
    first half of a ROS pair. Raises ``ValueError`` (``MapFormatError``) for a bad file.

    Files are kept in a temporary folder only while a later upload may need them: the YAML of a
    ROS pair waiting for its image, a bag waiting for a topic pick, and images (a later YAML may
    name one). Everything else, and every file of a rejected upload, is deleted as soon as
    :meth:`add` returns. With ``account`` (a :class:`studio.guard.UploadAccount`) every byte
    written is taken from its ``"disk"`` budget first; when that is full, files no pending upload
    needs are dropped to make room, and if it is still full the upload is refused.
    """

    def __init__(self, *, account: Any = None) -> None:
        self._dir = Path(tempfile.mkdtemp(prefix="spraypath-upload-"))
        self._pending_yaml: Path | None = None
        self._pending_bag: Path | None = None
        self._pending_label = ""
        self.last_reread: Callable[[int | None], GridMap] | None = None
        """Reads the last ROS map loaded again with an ``unknown_value`` (None for other maps)."""
        self._reread_yaml: Path | None = None
        """The YAML :attr:`last_reread` reads (kept on disk while it is the last ROS map)."""
        self._account = account
        self._kept: dict[Path, int] = {}
        """Files written and still on disk -> their size, oldest first."""
        self.bag_topics: list[str] = []
        """OccupancyGrid topics of the last uploaded bag, when it has several (else empty)."""
        self.last_scan: Any = None
        """The :class:`studio.scanfiles.ScanDoc` of the last map loaded, when it was a 3-D scan (else None)."""

    def close(self) -> None:
        shutil.rmtree(self._dir, ignore_errors=True)
        if self._account is not None:
            self._account.give("disk", sum(self._kept.values()))
        self._kept.clear()

    @property
    def kept_bytes(self) -> int:
        """Bytes of uploaded files on disk now."""
        return sum(self._kept.values())

    def _needed(self) -> set[Path]:
        """Files a later upload, a topic pick or a re-read (the SLAM-grey switch) still reads."""
        out = {self._pending_yaml} if self._pending_yaml is not None else set()
        ros = self._reread_yaml
        if ros is not None:  # the last ROS map loaded: its YAML, and the image beside it in an unpacked zip
            out |= {p for p in self._kept if p == ros or (ros.parent != self._dir and p.parent == ros.parent)}
        bag = self._pending_bag
        if bag is not None:
            out |= {p for p in self._kept if p == bag or bag in p.parents}
        return out

    def _forget(self, p: Path) -> None:
        n = self._kept.pop(p, None)
        try:
            p.unlink()
        except OSError:
            pass
        if n is not None and self._account is not None:
            self._account.give("disk", n)

    def _write(self, p: Path, content: bytes, base: str) -> Path:
        from spraypath.core.io import MapFormatError

        if p in self._kept:
            self._forget(p)
        if self._account is not None:
            why = self._account.take("disk", len(content))
            if why is not None:
                for old in [q for q in self._kept if q not in self._needed()]:  # make room, oldest first
                    self._forget(old)
                why = self._account.take("disk", len(content))
            if why is not None:
                raise MapFormatError(f"{base}: not stored: {why}")
        try:
            p.write_bytes(content)
        except BaseException:
            if self._account is not None:
                self._account.give("disk", len(content))
            raise
        self._kept[p] = len(content)
        return p

    def _tidy(self, written: set[Path], *, failed: bool) -> None:
        """Delete what no later upload needs: every file of a failed upload, and all but the
        pending ones and the images (top level) of a successful one."""
        keep = self._needed()
        for p in list(self._kept):
            if p in keep:
                continue
            image = p.parent == self._dir and p.suffix.lower() in (".png", ".pgm")
            if image and not (failed and p in written):
                continue
            self._forget(p)
        subdirs = [d for d in self._dir.iterdir() if d.is_dir()] if self._dir.is_dir() else []
        for d in subdirs:  # an unpacked zip or a bag's folder that holds no kept file any more
            if not any(d in q.parents for q in self._kept):
                shutil.rmtree(d, ignore_errors=True)

    def _store(self, name: str, content: bytes) -> Path:
        return self._write(self._dir / Path(name).name, content, Path(name).name)

    def add(self, name: str, content: bytes) -> tuple[GridMap | None, str]:
        before = set(self._kept)
        try:
            out = self._add(name, content)
        except BaseException:
            self._tidy(set(self._kept) - before, failed=True)
            raise
        self._tidy(set(self._kept) - before, failed=False)
        return out

    def _add(self, name: str, content: bytes) -> tuple[GridMap | None, str]:
        from spraypath.core.io import MapFormatError, load_map

        base = Path(name or "").name
        suffix = Path(base).suffix.lower()
        if not base or suffix not in UPLOAD_SUFFIXES:
            raise MapFormatError(
                f"{base or '(no name)'}: not a map file; upload a MovingAI .map, a ROS .yaml and its .pgm/.png "
                f"(or both in a .zip), a .png/.pgm image, a spraypath .npz, a ROS 2 bag (.mcap, .db3, "
                f"or its folder in a .zip), or a 3-D scan (.ply, .obj, .stl, .glb, .xyz)"
            )
        if len(content) == 0:
            raise MapFormatError(f"{base}: the file is empty")
        if len(content) > MAX_UPLOAD_BYTES:
            raise MapFormatError(f"{base}: {len(content) / 2**20:.0f} MiB is too large (limit {MAX_UPLOAD_BYTES // 2**20} MiB)")
        if suffix == ".zip":
            return self._add_zip(base, content)
        p: Path | PurePosixPath  # the stored bag here, the YAML's image reference below
        if suffix in (".mcap", ".db3"):
            d = Path(tempfile.mkdtemp(dir=self._dir))
            p = self._write(d / base, content, base)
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
            raise MapFormatError(self._named(str(exc), path, label)) from None
        if len(topics) > 1:
            self.bag_topics, self._pending_bag = topics, path
            self._pending_label = label
            return None, f"{label} has {len(topics)} map topics ({', '.join(topics)}); pick one and press Open topic"
        return self._load(path, lambda p: load_map(p, map_topic=topics[0] if topics else "/map"), label=label), ""

    def open_bag_topic(self, topic: str) -> GridMap:
        """The map on ``topic`` of the bag awaiting a pick; ValueError for a topic not offered."""
        from spraypath.core.io import MapFormatError, load_map

        if self._pending_bag is None or topic not in self.bag_topics:
            raise MapFormatError(f"{topic!r} is not a map topic of the uploaded bag; upload the bag again")
        path = self._pending_bag
        return self._load(path, lambda p: load_map(p, map_topic=topic), label=self._pending_label)

    def _named(self, msg: str, path: Path, label: str) -> str:
        """``msg`` naming the uploaded file ``label``, never our temporary copy or folder."""
        import tempfile

        msg = msg.replace(str(path), label).replace(str(path.parent) + "/", "").replace(str(self._dir) + "/", "")
        return msg.replace(tempfile.gettempdir() + "/", "")

    def _load(self, path: Path, load_map, *, label: str | None = None) -> GridMap:
        from spraypath.core.io import MapFormatError

        if path.suffix.lower() in (".yaml", ".yml"):
            _image_inside(path, self._dir, path.name)
        self.last_scan = None
        try:
            if path.suffix.lower() in SCAN_SUFFIXES:  # a 3-D scan: kept whole for the Scan tab, the upload's caps
                from .scanfiles import UPLOAD_LIMITS, open_scan

                self.last_scan = open_scan(path, label=label or path.name, limits=UPLOAD_LIMITS)
                grid = self.last_scan.grid
            else:
                grid = load_map(path)
        except (ValueError, OSError) as exc:  # name the uploaded file, not our temporary copy
            raise MapFormatError(self._named(str(exc), path, label or path.name)) from None
        if not grid.name:
            grid = dataclasses.replace(grid, name=path.stem)
        self.last_reread = None
        self._reread_yaml = None
        if path.suffix.lower() in (".yaml", ".yml"):
            self._reread_yaml = path
            def reread(unknown_value: int | None, path: Path = path, label: str | None = label) -> GridMap:
                from spraypath.core.io import load_map as load

                return self._load(path, lambda p: load(p, unknown_value=unknown_value), label=label)

            self.last_reread = reread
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
                if info.is_dir() or not n or _zip_member_suffix(n) not in UPLOAD_SUFFIXES[:-1]:
                    continue
                total += info.file_size
                if total > MAX_UPLOAD_BYTES:
                    raise MapFormatError(f"{base}: unpacks to more than {MAX_UPLOAD_BYTES // 2**20} MiB")
                self._write(out / n, zf.read(info), base)
                names.append(n)
        if "metadata.yaml" in names and any(_zip_member_suffix(n) in (".mcap", ".db3") for n in names):
            return self._add_bag(out, base)  # a rosbag2 folder (its files are named in metadata.yaml)
        for pref in ((".yaml", ".yml"), (".map",), (".npz",), (".pgm", ".png")):
            for n in sorted(names):
                if Path(n).suffix.lower() in pref:
                    return self._load(out / n, load_map), ""
        raise MapFormatError(f"{base}: the zip holds no map file (.yaml+.pgm, .map, .npz, .png, or a rosbag2 folder)")
