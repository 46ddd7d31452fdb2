"""Shotcrete to the design profile: over-break fill, the layer, and under-break to scale.

The design profile (:mod:`core.scan.profile`) is the excavation line: the lining's outer face. The
shotcrete a face needs is

* the **fill**: the rock that lies outside the design profile (over-break) is filled back to it;
* the **layer**: ``layer_thickness_m`` sprayed inside the design profile (the lining).

Where rock lies **inside** the design profile (under-break) the face must be scaled (rock removed)
before spraying; such faces are grouped into connected patches with their area and depth.
Deviations within ``tolerance_m`` (normal to the profile) count as on the profile, so sensor noise
is neither filled nor scaled; so do under-break patches smaller than ``min_patch_m2``.

**The volumes, face by face.** Rays are cast in the cross-section from the profile's centre ``c``.
The flux of the field ``F = (0, v - c_v, z - c_z) / 2`` (divergence 1 in the cross-section, no
component along the axis) through a face is the volume of the wedge from the axis line to the
face, ``W = area * (F(centre) . n_out)`` (exact for a flat face, ``F`` being linear). Along every
ray through the face the design profile lies at ``k = rho_design / rho_scan`` of the face's
distance, and the wedge to the profile is ``k^2 W``, so the face's fill is ``(1 - k^2) W`` (and
its under-break volume ``(k^2 - 1) W``), exact where ``k`` is constant over the face and of second
order in the face's size otherwise. The layer under a face is ``t`` times the area of the profile
the face covers, ``area * k * cos(gamma) / cos(beta)`` (``gamma``, ``beta``: the angles between the
ray and the face's and the profile's normals). Floor faces (:mod:`core.scan.surface`) need none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..params import param, validate_params
from .profile import DesignProfile
from .surface import Surface

__all__ = ["ThicknessParams", "Thickness", "UnderbreakPatch", "thickness"]


@dataclass(frozen=True)
class ThicknessParams:
    """The lining and what counts as off the profile."""

    layer_thickness_m: float = param(
        0.1, unit="m", lo=0.0, hi=1.0, lo_open=True, source="practice",
        doc="""Shotcrete layer inside the design profile [m], in (0, 1]. Practice: 75-150 mm (the spray
        model's ``SprayParams.layer_thickness_m`` is the same figure and is used when given).""")
    tolerance_m: float = param(
        0.03, unit="m", lo=0.0, hi=1.0,
        doc="""Deviations from the design profile (normal to it) within this are on the profile [m], in
        [0, 1]. Ours: above a survey scanner's range noise (a few mm to 1-2 cm), below what a crew scales.""")
    min_patch_m2: float = param(
        0.1, unit="m^2", lo=0.0, hi=1e6,
        doc="""Under-break patches smaller than this are on the profile (not scaled, not counted) [m^2], in [0, 1e6].
        Ours: a crew does not scale a hand's width; a point cloud's tube mesh rounds the rib-to-floor corner
        into slivers of a few cm^2 that would otherwise read as under-break.""")

    def __post_init__(self) -> None:
        validate_params(self)


@dataclass(frozen=True)
class UnderbreakPatch:
    """A connected group of faces inside the design profile: scale it before spraying."""

    faces: int
    area_m2: float
    max_depth_m: float
    """Deepest point inside the profile, normal to it [m]."""
    mean_depth_m: float
    """Area-weighted [m]."""
    volume_m3: float
    """Rock to remove [m^3]."""
    centre_m: tuple[float, float, float]
    """Area-weighted centre [m] (roadway frame)."""
    face_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64), repr=False, compare=False)
    """The surface's faces in the patch."""

    def to_dict(self) -> dict:
        return {"faces": self.faces, "area_m2": self.area_m2, "max_depth_m": self.max_depth_m,
                "mean_depth_m": self.mean_depth_m, "volume_m3": self.volume_m3, "centre_m": list(self.centre_m)}


@dataclass(frozen=True, eq=False)
class Thickness:
    """Per face (``(F,)`` arrays, read-only; floor faces hold 0) and in total."""

    profile: DesignProfile
    params: ThicknessParams
    deviation_m: np.ndarray
    """Distance of the face outside (+) or inside (-) the design profile, normal to it [m]."""
    fill_m3: np.ndarray
    layer_m3: np.ndarray
    underbreak_m3: np.ndarray
    overbreak: np.ndarray
    """bool: outside by more than the tolerance."""
    underbreak: np.ndarray
    """bool: inside by more than the tolerance."""
    sprayed: np.ndarray
    """bool: the faces that get shotcrete (not the floor)."""
    patches: tuple[UnderbreakPatch, ...]

    @property
    def volume_m3(self) -> np.ndarray:
        """Fill + layer per face [m^3]."""
        return self.fill_m3 + self.layer_m3

    def summary(self, areas: np.ndarray) -> dict:
        """The ``thickness`` figures of the report: totals [m^3, m^2] and the design it is measured to."""
        return {
            "fill_m3": float(self.fill_m3.sum()), "layer_m3": float(self.layer_m3.sum()),
            "total_m3": float(self.volume_m3.sum()),
            "underbreak_m2": float(areas[self.underbreak].sum()), "underbreak_m3": float(self.underbreak_m3.sum()),
            "max_underbreak_depth_m": float(-self.deviation_m[self.underbreak].min()) if self.underbreak.any() else 0.0,
            "overbreak_m2": float(areas[self.overbreak].sum()),
            "max_overbreak_m": float(self.deviation_m[self.overbreak].max()) if self.overbreak.any() else 0.0,
            "sprayed_area_m2": float(areas[self.sprayed].sum()),
            "layer_thickness_m": self.params.layer_thickness_m, "tolerance_m": self.params.tolerance_m,
            "design": {"source": self.profile.source, "area_m2": self.profile.area_m2,
                       "perimeter_m": self.profile.perimeter_m, "centre_m": [float(v) for v in self.profile.centre]},
            "scale": [p.to_dict() for p in self.patches],
        }


def _patches(surface: Surface, mask: np.ndarray, depth: np.ndarray, vol: np.ndarray) -> tuple[UnderbreakPatch, ...]:
    """Connected groups (faces sharing an edge) of ``mask``, largest area first."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    idx = np.nonzero(mask)[0]
    if len(idx) == 0:
        return ()
    f = surface.faces[idx]
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    owner = np.tile(np.arange(len(idx)), 3)
    key = edges[:, 0] * (int(edges.max()) + 1) + edges[:, 1]
    order = np.argsort(key, kind="stable")
    same = key[order][1:] == key[order][:-1]
    a, b = owner[order][:-1][same], owner[order][1:][same]
    g = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(idx), len(idx)))
    n, lab = connected_components(g, directed=False)
    out = []
    area = surface.areas[idx]
    for k in range(n):
        m = lab == k
        ar = float(area[m].sum())
        ctr = (surface.centres[idx[m]] * area[m, None]).sum(0) / ar
        out.append(UnderbreakPatch(faces=int(m.sum()), area_m2=ar, max_depth_m=float(depth[idx[m]].max()),
                                   mean_depth_m=float((depth[idx[m]] * area[m]).sum() / ar),
                                   volume_m3=float(vol[idx[m]].sum()),
                                   centre_m=(float(ctr[0]), float(ctr[1]), float(ctr[2])), face_ids=idx[m]))
    out.sort(key=lambda p: -p.area_m2)
    return tuple(out)


def thickness(surface: Surface, profile: DesignProfile, params: ThicknessParams = ThicknessParams()) -> Thickness:
    """Fill, layer and under-break of every face of ``surface`` to ``profile`` (see the module
    docstring)."""
    c = profile.centre
    cen = surface.centres
    dv, dz = cen[:, 1] - c[0], cen[:, 2] - c[1]
    rho = np.hypot(dv, dz)
    th = np.arctan2(dz, dv)
    rho_d, cos_b = profile.radius_at(th)
    radial = np.column_stack([dv, dz]) / np.maximum(rho, 1e-12)[:, None]
    n_out = -surface.normals[:, 1:]  # the cross-section part of the outward normal
    wedge = surface.areas * 0.5 * (dv * n_out[:, 0] + dz * n_out[:, 1])
    cos_g = (radial * n_out).sum(axis=1)
    k = rho_d / np.maximum(rho, 1e-12)
    dev = (rho - rho_d) * cos_b
    sprayed = ~surface.floor
    tol = params.tolerance_m
    over = sprayed & (dev > tol)
    under = sprayed & (dev < -tol)
    fill = np.where(over, (1.0 - k * k) * wedge, 0.0)
    ub_vol = np.where(under, (k * k - 1.0) * wedge, 0.0)
    layer = np.where(sprayed, params.layer_thickness_m * surface.areas * k * cos_g / np.maximum(cos_b, 1e-6), 0.0)
    dev = np.where(sprayed, dev, 0.0)
    patches = _patches(surface, under, -dev, ub_vol)
    if params.min_patch_m2 > 0 and any(p.area_m2 < params.min_patch_m2 for p in patches):
        keep = np.zeros(len(dev), bool)
        for p in patches:
            if p.area_m2 >= params.min_patch_m2:
                keep[p.face_ids] = True
        under = under & keep
        ub_vol = np.where(under, ub_vol, 0.0)
        patches = tuple(p for p in patches if p.area_m2 >= params.min_patch_m2)
    for arr in (dev, fill, layer, ub_vol, over, under, sprayed):
        arr.setflags(write=False)
    if not math.isfinite(float(fill.sum() + layer.sum())):
        raise ValueError("thickness: a face lies on the profile's centre line (no direction to measure along)")
    return Thickness(profile=profile, params=params, deviation_m=dev, fill_m3=fill, layer_m3=layer, underbreak_m3=ub_vol,
                     overbreak=over, underbreak=under, sprayed=sprayed, patches=patches)
