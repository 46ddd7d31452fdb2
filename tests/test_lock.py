"""requirements/test.txt, the lock the README's test command installs through, still satisfies
pyproject's requirements, and the environment running these tests is the locked one."""

from __future__ import annotations

import re
import sys
from importlib import metadata
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python 3.11+
from packaging.markers import Marker  # noqa: E402
from packaging.requirements import Requirement  # noqa: E402
from packaging.utils import canonicalize_name  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
LOCK = REPO / "requirements" / "test.txt"
PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s;\\]+)\s*(?:;\s*([^\\]+?))?\s*\\?$")


def locked() -> dict[str, list[tuple[str, str | None]]]:
    """name -> [(version, marker)], every pin of the lock (a universal lock may pin one name twice)."""
    out: dict[str, list[tuple[str, str | None]]] = {}
    for line in LOCK.read_text().splitlines():
        m = PIN.match(line.strip())
        if m:
            out.setdefault(canonicalize_name(m.group(1)), []).append((m.group(2), m.group(3)))
    return out


def pinned_here(pins: list[tuple[str, str | None]]) -> str | None:
    """The version of those pins that applies to this interpreter and platform."""
    for version, marker in pins:
        if marker is None or Marker(marker).evaluate():
            return version
    return None


def requirements() -> list[Requirement]:
    project = tomllib.loads((REPO / "pyproject.toml").read_text())
    reqs = [Requirement(r) for r in project["project"]["dependencies"]]
    reqs += [Requirement(r) for r in project["project"]["optional-dependencies"]["test"]]
    reqs += [Requirement(r) for r in project["build-system"]["requires"]]
    build_in = (REPO / "requirements" / "build.in").read_text().splitlines()
    reqs += [Requirement(r) for r in build_in if r.strip() and not r.startswith("#")]
    return reqs


def test_every_line_of_the_lock_is_an_exact_pin_with_hashes():
    text = LOCK.read_text()
    pins = locked()
    assert len(pins) > 20
    blocks = re.split(r"\n(?=[A-Za-z0-9])", text.split("\n", 1)[1])
    for block in blocks:
        if not block.strip() or block.lstrip().startswith("#"):
            continue
        assert "==" in block.splitlines()[0], block.splitlines()[0]
        assert "--hash=sha256:" in block, f"no hash for {block.splitlines()[0]}"


@pytest.mark.parametrize("req", requirements(), ids=str)
def test_the_lock_satisfies_each_requirement(req: Requirement):
    pins = locked()
    name = canonicalize_name(req.name)
    assert name in pins, f"{req} is not in {LOCK.name}: refresh the lock (README, 'The lock')"
    version = pinned_here(pins[name])
    assert version is not None, f"no pin of {name} applies to Python {sys.version.split()[0]}"
    assert req.specifier.contains(version, prereleases=True), \
        f"{LOCK.name} pins {name}=={version}, pyproject asks for {req}: refresh the lock"
    for extra in req.extras:  # dask[distributed]: what the extra brings is locked too
        dist_reqs = [Requirement(r) for r in (metadata.requires(req.name) or [])]
        for dr in dist_reqs:
            if dr.marker is not None and dr.marker.evaluate({"extra": extra}) and not dr.marker.evaluate({"extra": ""}):
                assert canonicalize_name(dr.name) in pins, f"{dr.name} (from {req}) is not locked"


def test_this_environment_is_the_locked_one():
    """The test command installs through the lock: every locked package here has its pinned version."""
    wrong = []
    for name, pins in locked().items():
        want = pinned_here(pins)
        if want is None:
            continue
        try:
            have = metadata.version(name)
        except metadata.PackageNotFoundError:
            wrong.append(f"{name}: not installed (lock {want})")
            continue
        if have != want:
            wrong.append(f"{name}: {have} installed, lock {want}")
    if wrong and not __import__("os").environ.get("CI"):
        pytest.skip("not the locked environment (a developer's own venv): " + "; ".join(wrong[:5]))
    assert not wrong, wrong
