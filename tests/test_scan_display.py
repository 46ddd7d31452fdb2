"""Drawing a scan (core.scan.display): the decimated drawing mesh keeps the surface's shape and its
inward winding, every face's area goes to the colour of a triangle drawn where it lies, the class
areas are the whole surface's, and the shotcrete depth per face matches the synthetic roadway's
known over-break."""

from __future__ import annotations

import numpy as np
import pytest

from spraypath.core.scan import arch_profile, thickness
from spraypath.core.scan import synthetic as syn
from spraypath.core.scan.display import (FLOOR, class_areas, class_per_drawn, decimate, face_quality,
                                         shotcrete_depth_m)
from spraypath.core.scan.surface import surface_from_mesh


@pytest.fixture(scope="module")
def roadway():
    s = syn.synthetic_roadway(length_m=12.0, station_m=0.05, profile_step_m=0.05, noise_m=0.0, seed=2,
                              boxes=(syn.Box("left", (3.0, 7.0), (0.6, 2.0), 0.25),))
    return s, surface_from_mesh(s.vertices, s.faces)


def _normals(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cr = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    a = np.linalg.norm(cr, axis=1)
    return cr / np.maximum(a, 1e-12)[:, None], 0.5 * a


def test_a_small_surface_is_drawn_whole_wound_into_the_roadway(roadway):
    _s, surf = roadway
    dm = decimate(surf, max_faces=surf.n_faces)
    assert dm.cell_m == 0.0 and dm.n_faces == surf.n_faces and np.array_equal(dm.owner, np.arange(surf.n_faces))
    n, _ = _normals(dm.vertices.astype(np.float64), dm.faces)
    assert np.allclose((n * surf.normals).sum(axis=1), 1.0, atol=1e-4)  # every face wound along its inward normal
    assert set(map(tuple, np.sort(dm.faces, axis=1))) == set(map(tuple, np.sort(surf.faces, axis=1)))


@pytest.mark.parametrize("budget", [20_000, 5_000])
def test_decimation_keeps_the_budget_the_shape_and_the_winding(roadway, budget):
    _s, surf = roadway
    assert surf.n_faces > 4 * budget
    dm = decimate(surf, max_faces=budget)
    assert 0 < dm.n_faces <= budget and dm.cell_m > 0
    assert dm.owner.min() >= 0 and dm.owner.max() < dm.n_faces  # every scan face maps to a drawn triangle
    v = dm.vertices.astype(np.float64)
    n, a = _normals(v, dm.faces)
    # the drawn area is the surface's within a few per cent (clustering cuts corners)
    assert abs(a.sum() - surf.areas.sum()) / surf.areas.sum() < 0.05
    # winding: the drawn triangles face the way the faces merged into them face
    mean_n = np.zeros((dm.n_faces, 3))
    np.add.at(mean_n, dm.owner, surf.normals * surf.areas[:, None])
    agree = (n * mean_n).sum(axis=1) > 0
    assert np.average(agree, weights=a) > 0.98
    # every drawn vertex lies near the surface (within a cube's diagonal of some scan vertex)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(surf.vertices).query(v)
    assert d.max() <= np.sqrt(3) * dm.cell_m + 1e-9
    # a face maps to a triangle drawn near it
    cen = v[dm.faces].mean(axis=1)
    gap = np.linalg.norm(cen[dm.owner] - surf.centres, axis=1)
    assert np.percentile(gap, 99) < 2.5 * dm.cell_m


def test_classes_follow_the_area_where_they_lie_and_areas_are_the_whole_surface(roadway):
    _s, surf = roadway
    dm = decimate(surf, max_faces=5_000)
    cls = (surf.centres[:, 0] > 6.0).astype(np.int64)  # class 1 beyond x = 6 m
    drawn = class_per_drawn(cls, surf.areas, dm.owner, dm.n_faces, n_classes=2)
    cen = dm.vertices.astype(np.float64)[dm.faces].mean(axis=1)
    far = np.abs(cen[:, 0] - 6.0) > 2 * dm.cell_m
    assert np.array_equal(drawn[far], (cen[far, 0] > 6.0).astype(np.int64))
    ar = class_areas(cls, surf.areas, n_classes=2)
    assert ar[0] == pytest.approx(surf.areas[cls == 0].sum()) and ar.sum() == pytest.approx(surf.areas.sum())
    # the area-weighted vote: one big face outweighs two small ones
    owner = np.array([0, 0, 0])
    assert class_per_drawn(np.array([0, 1, 1]), np.array([3.0, 1.0, 1.0]), owner, 1, n_classes=2)[0] == 0
    assert class_per_drawn(np.array([0, 1, 1]), np.array([1.0, 1.0, 1.0]), owner, 1, n_classes=2)[0] == 1
    with pytest.raises(ValueError, match="classes must lie"):
        class_per_drawn(np.array([2]), np.ones(1), np.zeros(1, np.int64), 1, n_classes=2)


def test_face_quality_and_shotcrete_depth_match_the_known_roadway(roadway):
    s, surf = roadway
    q = face_quality(surf, np.nonzero(~surf.floor)[0], np.full(int((~surf.floor).sum()), 2))
    assert set(np.unique(q[surf.floor])) == {FLOOR} and (q[~surf.floor] == 2).all()
    design = arch_profile(span_m=5.0, wall_height_m=2.5, rise_m=1.5)
    th = thickness(surf, design)
    depth = shotcrete_depth_m(th)
    t = th.params.layer_thickness_m
    c = surf.centres
    left_rib = (c[:, 1] < -2.4) & (c[:, 2] > 0.3) & (c[:, 2] < 2.3)
    pocket = left_rib & (c[:, 0] > 3.3) & (c[:, 0] < 6.7) & (c[:, 2] > 0.8) & (c[:, 2] < 1.8) & (np.abs(surf.normals[:, 1]) > 0.99)
    plain = left_rib & ((c[:, 0] < 2.5) | (c[:, 0] > 7.5))
    assert pocket.sum() > 100 and plain.sum() > 100
    # on the plain rib only the layer; in the 0.25 m pocket the fill back to the profile + the layer
    assert np.allclose(depth[plain], t, atol=1e-9)
    assert np.allclose(depth[pocket], 0.25 + t, atol=1e-9)
    # the volumes stay the core's: the pocket's fill is its exact over-break volume
    assert th.fill_m3.sum() == pytest.approx(s.fill_m3, rel=0.01)
    assert (depth[surf.floor] == 0).all()
