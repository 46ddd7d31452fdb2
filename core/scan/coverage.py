"""Spraying the real surface: which scanned faces the robot's nozzle can spray from a path.

The targets are the scan's own faces (the floor's left out, :mod:`core.scan.surface`), the model
and its figures those of :mod:`core.spray` (:class:`~core.spray.params.SprayParams`), with the
section's real geometry in place of the assumed rib and arch:

* the robot's poses every ``pose_step_m`` along the path, the boom's pivot from
  :func:`core.spray.coverage.nozzle_points`;
* for each face the nozzle is lifted to where a jet along the face's normal has the mid stand-off,
  ``clip(z + s_mid * n_z, nozzle_lift_m)`` (the rule :func:`core.spray.coverage.band_nozzle_heights`
  applies to a band), so the jet is horizontal at a rib and rises to the roof;
* a (pose, face) pair can spray when the **stand-off** (nozzle to face centre, real distance) is
  within ``reach_m``, the **incidence** (between the jet and the face's real normal) is at most
  ``max_incidence_deg``, and the **line of sight** is clear: a 3-D ray from the nozzle to the face's
  centre meets no other face first (:class:`~core.scan.raycast.RayCaster`);
* per face the best pair (least stand-off error, then smallest incidence:
  :func:`core.spray._kernel.best_per_element`) gives its quality: good within ``standoff_m`` and
  ``good_incidence_deg``, else fair; uncovered without a pair.

Stations are :func:`core.spray.plan.plan_stations` over the faces, with each face's shotcrete
volume (over-break fill + layer, :mod:`core.scan.thickness`) setting the spraying time and material.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..spray import _kernel as spray_kernel
from ..spray.coverage import nozzle_points, poses_along
from ..spray.params import SprayParams
from ..spray.plan import SprayPlan, plan_stations
from .raycast import RayCaster
from .surface import Surface

__all__ = ["ScanCoverage", "scan_coverage", "scan_stations", "face_nozzle_heights"]


def face_nozzle_heights(surface: Surface, faces: np.ndarray, params: SprayParams) -> np.ndarray:
    """Nozzle height [m] for each of ``faces`` (see the module docstring)."""
    s_mid = 0.5 * (params.standoff_m[0] + params.standoff_m[1])
    lo, hi = params.nozzle_lift_m
    return np.clip(surface.centres[faces, 2] + s_mid * surface.normals[faces, 2], lo, hi)


@dataclass(frozen=True, eq=False)
class ScanCoverage:
    """What a path lets the robot spray of a scanned surface. ``(T,)`` arrays are per target face."""

    params: SprayParams
    surface: Surface
    targets: np.ndarray
    """``(T,)`` indices into the surface's faces of the faces to spray (not the floor)."""
    poses: np.ndarray
    """``(P, 3)`` ``[x_m, y_m, yaw_rad]`` along the path (roadway frame)."""
    pose_s_m: np.ndarray
    nozzle_m: np.ndarray
    """``(P, 2)`` boom pivots [m]."""
    nozzle_z_m: np.ndarray
    """``(T,)`` nozzle height for each target [m]."""
    covered: np.ndarray
    best_pose: np.ndarray
    best_standoff_m: np.ndarray
    best_incidence_deg: np.ndarray
    quality: np.ndarray
    """int8: 0 uncovered, 1 fair, 2 good (:data:`core.spray.QUALITY`)."""
    pair_pose: np.ndarray
    pair_elem: np.ndarray
    """Every (pose, target) pair that can spray: ``pair_elem`` indexes :attr:`targets`."""
    candidates: int
    """Pairs within reach and incidence, before the line of sight."""
    rays: int
    """Rays cast."""
    engine: str
    """The ray engine used (:func:`core.scan.raycast.pick_engine`)."""
    path_length_m: float
    time_s: float

    @property
    def area_m2(self) -> float:
        return float(self.surface.areas[self.targets].sum())

    @property
    def covered_area_m2(self) -> float:
        return float(self.surface.areas[self.targets][self.covered].sum())

    @property
    def area_coverage(self) -> float:
        a = self.area_m2
        return self.covered_area_m2 / a if a > 0 else 0.0

    @property
    def good_area_fraction(self) -> float:
        c = self.covered_area_m2
        return float(self.surface.areas[self.targets][self.quality == 2].sum()) / c if c > 0 else 0.0

    def pair_standoff(self, pp: np.ndarray, pe: np.ndarray) -> np.ndarray:
        """Stand-off [m] of pairs (pose ``pp``, target ``pe``)."""
        c = self.surface.centres[self.targets[pe]]
        noz = np.column_stack([self.nozzle_m[pp], self.nozzle_z_m[pe]])
        return np.linalg.norm(c - noz, axis=1)


def scan_coverage(surface: Surface, path_m: np.ndarray, *, params: SprayParams = SprayParams(),
                  caster: RayCaster | None = None, engine: str = "auto", chunk: int = 500_000) -> ScanCoverage:
    """Coverage of ``surface`` from the polyline ``path_m`` ``(N, 2)`` [m, roadway frame] (see the
    module docstring). ``caster``: a :class:`RayCaster` of the surface built already."""
    from scipy.spatial import cKDTree

    t0 = time.perf_counter()
    p = np.asarray(path_m, np.float64).reshape(-1, 2)
    poses, s = poses_along(p, params.pose_step_m)
    length = float(np.hypot(*np.diff(p, axis=0).T).sum()) if len(p) > 1 else 0.0
    noz = nozzle_points(poses, params)
    targets = np.nonzero(~surface.floor)[0]
    T = len(targets)
    nz = face_nozzle_heights(surface, targets, params)
    cen = surface.centres[targets]
    nrm = surface.normals[targets]
    lo, hi = params.reach_m
    cos_min = math.cos(math.radians(params.max_incidence_deg)) - 1e-12
    caster = caster if caster is not None else RayCaster(surface.vertices, surface.faces, engine=engine)
    tree = cKDTree(cen[:, :2])
    pp_all, pe_all, pd_all, pc_all = [], [], [], []
    buf_p: list[np.ndarray] = []
    buf_e: list[np.ndarray] = []
    candidates = rays = 0

    def flush() -> None:
        nonlocal rays
        if not buf_p:
            return
        pp, pe = np.concatenate(buf_p), np.concatenate(buf_e)
        buf_p.clear()
        buf_e.clear()
        o = np.column_stack([noz[pp], nz[pe]])
        v = cen[pe] - o
        d = np.linalg.norm(v, axis=1)
        face, _ = caster.first_hit(o, v, max_t=d - 1e-3, skip=targets[pe])
        rays += len(pp)
        ok = face < 0
        pp_all.append(pp[ok].astype(np.int32))
        pe_all.append(pe[ok])
        pd_all.append(d[ok])
        pc_all.append(-(v[ok] * nrm[pe[ok]]).sum(axis=1) / d[ok])

    pending = 0
    for i in range(len(poses)):
        near = np.asarray(tree.query_ball_point(noz[i], hi), dtype=np.int64)
        if len(near) == 0:
            continue
        o = np.array([noz[i, 0], noz[i, 1], 0.0])
        v = cen[near] - o
        v[:, 2] -= nz[near]
        d = np.linalg.norm(v, axis=1)
        cosv = -(v * nrm[near]).sum(axis=1) / np.maximum(d, 1e-12)
        keep = (d >= lo) & (d <= hi) & (cosv >= cos_min)
        e = near[keep]
        candidates += len(e)
        buf_p.append(np.full(len(e), i, np.int64))
        buf_e.append(e)
        pending += len(e)
        if pending >= chunk:
            flush()
            pending = 0
    flush()
    op = np.concatenate(pp_all) if pp_all else np.zeros(0, np.int32)
    oe = np.concatenate(pe_all) if pe_all else np.zeros(0, np.int64)
    od = np.concatenate(pd_all) if pd_all else np.zeros(0)
    oc = np.concatenate(pc_all) if pc_all else np.zeros(0)
    bp = np.full(T, -1, np.int64)
    bd = np.full(T, np.nan)
    bc = np.full(T, -np.inf)
    spray_kernel.best_per_element(T, op, oe, od, oc, params.standoff_m[0], params.standoff_m[1], bp, bd, bc)
    covered = bp >= 0
    inc = np.where(covered, np.degrees(np.arccos(np.clip(bc, -1.0, 1.0))), np.nan)
    s_lo, s_hi = params.standoff_m
    good = covered & (bd >= s_lo - 1e-9) & (bd <= s_hi + 1e-9) & (inc <= params.good_incidence_deg + 1e-9)
    quality = np.where(good, 2, np.where(covered, 1, 0)).astype(np.int8)
    for a in (targets, poses, s, noz, nz, covered, bp, bd, inc, quality, op, oe):
        a.setflags(write=False)
    return ScanCoverage(params=params, surface=surface, targets=targets, poses=poses, pose_s_m=s, nozzle_m=noz,
                        nozzle_z_m=nz, covered=covered, best_pose=bp, best_standoff_m=bd, best_incidence_deg=inc,
                        quality=quality, pair_pose=op, pair_elem=oe, candidates=int(candidates), rays=int(rays),
                        engine=caster.engine, path_length_m=length, time_s=time.perf_counter() - t0)


def scan_stations(cov: ScanCoverage, volume_m3: np.ndarray | None = None) -> SprayPlan:
    """Spray stations over the target faces (:func:`core.spray.plan.plan_stations`); ``volume_m3``
    per surface face (fill + layer; None: the layer alone) sets each station's time and material.
    A station's ``elements`` index :attr:`ScanCoverage.targets`."""
    vol = None if volume_m3 is None else np.asarray(volume_m3, np.float64)[cov.targets]
    return plan_stations(params=cov.params, area_m2=cov.surface.areas[cov.targets], pair_pose=cov.pair_pose,
                         pair_elem=cov.pair_elem, pair_standoff=cov.pair_standoff, poses=cov.poses,
                         pose_s_m=cov.pose_s_m, target_m=cov.surface.centres[cov.targets],
                         path_length_m=cov.path_length_m, volume_m3=vol)
