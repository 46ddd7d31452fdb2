"""Shared fixtures: paths to the shared benchmark maps."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared" / "benchmarks"
MOVINGAI = SHARED / "movingai"
ROS_MAPS = SHARED / "ros_maps"


@pytest.fixture(scope="session")
def movingai_dir() -> Path:
    if not MOVINGAI.is_dir():
        pytest.skip(f"shared benchmarks not found at {MOVINGAI}")
    return MOVINGAI


@pytest.fixture(scope="session")
def ros_maps_dir() -> Path:
    if not ROS_MAPS.is_dir():
        pytest.skip(f"shared ROS maps not found at {ROS_MAPS}")
    return ROS_MAPS


def pytest_sessionstart(session) -> None:
    """Compile (or load from the cache) every numba kernel once, before any test starts a studio or
    CLI subprocess: those load the kernels from the cache, and their time limits (a browser test
    waits at most a minute for the first plan) are for the studio's work, not for the JIT."""
    from spraypath.core.warmup import warmup

    warmup()
