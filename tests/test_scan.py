"""Tunnel scans in 3-D (core.scan): loaders and their caps, the roadway frame, the grid, the
thickness to the design profile against exact values, the ray caster against brute force, the
coverage of the real surface against an independent oracle, and the CLI."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest

from spraypath.core.scan import (ScanFormatError, ScanLimits, ScanTooLarge, arch_profile, load_profile, load_scan, prepare_scan,
                       roadway_frame, thickness)
from spraypath.core.scan import synthetic as syn
from spraypath.core.scan.coverage import scan_coverage, scan_stations
from spraypath.core.scan.raycast import RayCaster
from spraypath.core.scan.surface import surface_from_mesh, tube_mesh
from spraypath.core.spray import SprayParams

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def roadway():
    """The default synthetic roadway (20 m, 0.1 m mesh, 5 mm noise)."""
    return syn.synthetic_roadway(seed=1)


@pytest.fixture(scope="module")
def small():
    """A coarse 20 m roadway (0.25 m mesh) for the loaders and the CLI."""
    return syn.synthetic_roadway(station_m=0.25, profile_step_m=0.25, seed=3)


# ---------------------------------------------------------------- loaders and caps

def _write_all(tmp: Path, s) -> dict[str, Path]:
    import trimesh

    pts = syn.transform(s.vertices, unit="mm", up="y")
    m = trimesh.Trimesh(vertices=pts, faces=s.faces, process=False)
    out = {}
    for ext in ("obj", "stl", "glb"):
        data = m.export(file_type=ext)
        out[ext] = tmp / f"r.{ext}"
        out[ext].write_bytes(data.encode() if isinstance(data, str) else data)
    out["ply"] = tmp / "r.ply"
    out["ply"].write_bytes(syn.ply_bytes(pts, s.faces))
    out["ply-points"] = tmp / "p.ply"
    out["ply-points"].write_bytes(syn.ply_bytes(pts))
    out["xyz"] = tmp / "p.xyz"
    out["xyz"].write_text("# x y z\n" + "\n".join(f"{a:.4f},{b:.4f},{c:.4f}" for a, b, c in pts))
    return out


def test_every_format_loads_in_metres_z_up_from_mm_and_y_up(tmp_path, small):
    files = _write_all(tmp_path, small)
    want = syn.transform(small.vertices)  # metres, z up, in the scanner's pose
    for kind, path in files.items():
        scan = load_scan(path, unit="mm", up="y")
        if kind in ("ply-points", "xyz"):
            assert not scan.is_mesh and len(scan.points) == len(want)
            assert np.abs(scan.points - want).max() < 2e-3, kind  # text keeps 0.1 mm
        else:
            assert scan.is_mesh, kind
            assert scan.faces is not None and len(scan.faces) == len(small.faces), kind
            if kind != "stl":  # STL stores triangle corners, the vertices come merged or repeated
                assert np.abs(scan.points - want).max() < 1e-4, kind
            else:
                tri = scan.points[scan.faces]
                assert np.abs(tri - want[small.faces]).max() < 1e-4


def test_size_caps_refuse_from_the_header_before_reading(tmp_path, small):
    huge = tmp_path / "huge.ply"
    huge.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 900000000\nproperty float x\n"
                     b"property float y\nproperty float z\nend_header\n" + b"\0" * 120)
    with pytest.raises(ScanTooLarge, match=r"declares 900,000,000 points, more than the cap"):
        load_scan(huge)
    # within the cap, the same header is refused as truncated, naming the sizes
    with pytest.raises(ScanFormatError, match="truncated"):
        load_scan(huge, limits=ScanLimits(max_points=10**9))
    stl = tmp_path / "lie.stl"
    stl.write_bytes(b"\0" * 80 + struct.pack("<I", 5_000_000) + b"\0" * 100)
    with pytest.raises(ScanFormatError, match="declares 5,000,000 faces"):
        load_scan(stl)
    obj = tmp_path / "many.obj"
    obj.write_text("v 0 0 0\n" * 50 + "f 1 2 3\n" * 30)
    with pytest.raises(ScanTooLarge, match="declares 30 faces"):
        load_scan(obj, limits=ScanLimits(max_faces=20))
    ply = tmp_path / "r.ply"
    ply.write_bytes(syn.ply_bytes(small.vertices, small.faces))
    with pytest.raises(ScanTooLarge, match="bytes is more than the cap"):
        load_scan(ply, limits=ScanLimits(max_file_bytes=1000))
    glb = tmp_path / "bad.glb"
    glb.write_bytes(b"glTF" + struct.pack("<II", 2, 40) + struct.pack("<I4s", 8, b"JSON") + b"{broken}" + b"\0" * 12)
    with pytest.raises(ScanFormatError, match="not valid glTF"):
        load_scan(glb)


@pytest.mark.parametrize("name,data,message", [
    ("garbage.ply", b"this is not a scan", "not a PLY file"),
    ("empty.xyz", b"", "the file is empty"),
    ("words.xyz", b"1 2 3\nfour five six\n", "not a point list"),
    ("few.xyz", b"1 2 3\n4 5 6\n", "usable points"),
    ("scan.las", b"LASF", "unknown scan file type"),
])
def test_bad_scan_files_are_one_line_errors(tmp_path, name, data, message):
    p = tmp_path / name
    p.write_bytes(data)
    with pytest.raises(ScanFormatError, match=message) as e:
        load_scan(p)
    assert "\n" not in str(e.value) and isinstance(e.value, ValueError)
    with pytest.raises(ValueError, match="unit must be one of"):
        load_scan(p, unit="cm")


# ---------------------------------------------------------------- frame and grid

def test_the_floor_and_axis_of_a_tilted_turned_moved_scan_are_recovered(small):
    pts = syn.transform(small.vertices, tilt_deg=4.0, yaw_deg=-70.0, offset_m=(300.0, -20.0, 7.0))
    frame = roadway_frame(pts, seed=5)
    back = frame.apply(pts)
    assert np.abs(back - small.vertices).max() < 5e-3  # the noise is 5 mm; the frame is far better
    assert abs(frame.floor_width_m - 5.0) < 0.05 and abs(frame.floor_length_m - 20.0) < 0.05
    # a different seed finds the same plane
    other = roadway_frame(pts, seed=11)
    assert np.allclose(other.matrix, frame.matrix, atol=1e-3)


def test_the_grid_is_free_on_the_floor_occupied_at_the_ribs_and_unknown_where_unseen(small):
    # cut a 1 m x 1 m hole out of the floor: the scan has no points there
    s = small
    cen = s.vertices[s.faces].mean(axis=1)
    hole = (np.abs(cen[:, 2]) < 0.05) & (np.abs(cen[:, 0] - 10.0) < 0.5) & (np.abs(cen[:, 1] - 1.0) < 0.5)
    from spraypath.core.scan.load import Scan

    scan = Scan(points=s.vertices, faces=s.faces[~hole], name="holed")
    pr = prepare_scan(scan)
    g = pr.grid
    assert g.resolution == 0.1 and g.yaw_rad == 0.0

    def cell(u, v):
        c = g.world_to_cell(np.array([[u, v]]))[0]
        return int(c[1]), int(c[0])

    assert g.known_free[cell(3.0, 0.0)] and g.known_free[cell(16.0, -1.5)]
    assert g.occupancy[cell(3.0, -2.5)] and g.occupancy[cell(3.0, 2.5)]
    assert g.occupancy[cell(6.5, -2.73)]  # the over-break pocket's back wall, 0.25 m into the rib
    assert g.unknown[cell(3.0, 2.75)] and g.unknown[cell(10.0, 1.0)]  # behind the rib; the hole
    assert not g.unknown[cell(10.0, -1.0)]
    # it goes through the planning pipeline like any map
    from spraypath.core.api import plan

    report = plan(g, planner="traditional")
    assert report.success and report.footprint_clear


# ---------------------------------------------------------------- thickness

def test_fill_layer_and_underbreak_match_the_exact_values_within_1_percent(roadway):
    s = roadway
    surf = surface_from_mesh(s.vertices, s.faces)
    th = thickness(surf, s.profile)
    summ = th.summary(surf.areas)
    assert summ["fill_m3"] == pytest.approx(s.fill_m3, rel=0.01)
    assert summ["underbreak_m3"] == pytest.approx(s.underbreak_m3, rel=0.01)
    # the layer: t times the design profile's sprayed length (rib and roof, not the floor) times the length
    sprayed_len = s.profile.perimeter_m - 5.0
    assert summ["layer_m3"] == pytest.approx(0.1 * sprayed_len * s.length_m, rel=0.01)
    # under-break: exactly the faces touching a moved-in vertex (depth 0.12 > 3 x the 0.03 tolerance)
    moved_in = s.displacement_m < 0
    touch = moved_in[s.faces].any(axis=1)
    assert summ["underbreak_m2"] == pytest.approx(float(surf.areas[touch].sum()), rel=1e-9)
    assert th.underbreak.sum() == touch.sum()
    assert 0.12 - 0.02 < summ["max_underbreak_depth_m"] < 0.12 + 0.02
    [patch] = th.patches  # one bump, one patch, where it is
    assert 5.0 < patch.centre_m[0] < 7.0 and patch.centre_m[1] > 2.0
    # over-break: faces touching a moved-out vertex, and nothing else (noise stays within tolerance)
    moved_out = (s.displacement_m > 0)[s.faces].any(axis=1)
    assert not (th.overbreak & ~moved_out).any()


def test_without_a_design_the_median_cross_section_is_the_design(roadway):
    s = roadway
    from spraypath.core.scan.profile import median_profile

    surf = surface_from_mesh(s.vertices, s.faces)
    med = median_profile(surf.centres, centre_z_m=surf.centre_z_m)
    assert med.source == "median cross-section"
    assert med.area_m2 == pytest.approx(s.profile.area_m2, rel=0.005)
    summ = thickness(surf, med).summary(surf.areas)
    assert summ["fill_m3"] == pytest.approx(s.fill_m3, rel=0.02)
    assert summ["underbreak_m3"] == pytest.approx(s.underbreak_m3, rel=0.05)


def test_a_point_cloud_is_meshed_as_a_tube_and_measured_close_to_the_exact_fill(roadway):
    cloud = syn.sample_cloud(roadway, count=300_000, seed=4)
    tube = tube_mesh(cloud, station_m=0.1, angle_step_m=0.1)
    assert tube.source == "tube" and (tube.face_index == -1).all()
    th = thickness(tube, roadway.profile)
    summ = th.summary(tube.areas)
    assert summ["fill_m3"] == pytest.approx(roadway.fill_m3, rel=0.03)
    assert summ["underbreak_m3"] == pytest.approx(roadway.underbreak_m3, rel=0.1)
    # the tube rounds the rib-to-floor corner into cm^2 slivers: below min_patch_m2 they are not scaled
    assert len(th.patches) == 1 and 5.0 < th.patches[0].centre_m[0] < 7.0
    from spraypath.core.scan import ThicknessParams

    raw = thickness(tube, roadway.profile, ThicknessParams(min_patch_m2=0.0))
    assert len(raw.patches) > 1 and all(p.area_m2 < 0.1 for p in raw.patches[1:])
    assert raw.underbreak.sum() > th.underbreak.sum()


def test_design_profile_files(tmp_path):
    csv = tmp_path / "d.csv"
    csv.write_text("v_m,z_m\n-2,0\n-2,2.5\n0,3.5  # crown\n2,2.5\n2,0\n")
    prof = load_profile(csv)
    assert prof.area_m2 == pytest.approx(4 * 2.5 + 0.5 * 4 * 1.0)
    js = tmp_path / "d.json"
    js.write_text(json.dumps({"arch": {"span_m": 5, "wall_height_m": 2.5, "rise_m": 1.5}}))
    a = load_profile(js)
    assert a.area_m2 == pytest.approx(arch_profile(span_m=5, wall_height_m=2.5, rise_m=1.5).area_m2)
    # exact: rectangle + half-ellipse, to the 64-segment polygon's accuracy
    assert a.area_m2 == pytest.approx(5 * 2.5 + math.pi * 2.5 * 1.5 / 2, rel=2e-3)
    bad = tmp_path / "bad.csv"
    bad.write_text("-2,0\n-2,x\n")
    with pytest.raises(ScanFormatError, match="line 2 is not two numbers"):
        load_profile(bad)
    star = tmp_path / "star.json"  # a U-turn: rays from the centre meet it three times
    star.write_text(json.dumps({"points": [[-2, 0], [-2, 3], [2, 3], [2, 2], [-1, 2], [-1, 1], [2, 1], [2, 0]]}))
    with pytest.raises(ScanFormatError, match="not star-shaped"):
        load_profile(star)


# ---------------------------------------------------------------- ray casting and coverage

def _brute_first_hit(o, d, v0, v1, v2):
    """Moller-Trumbore against every face, one ray at a time (numpy): the oracle."""
    d = d / np.linalg.norm(d, axis=1)[:, None]
    e1, e2 = v1 - v0, v2 - v0
    out = np.full(len(o), -1)
    for r in range(len(o)):
        p = np.cross(d[r], e2)
        det = (e1 * p).sum(1)
        ok = np.abs(det) > 1e-14
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        tv = o[r] - v0
        u = (tv * p).sum(1) * inv
        q = np.cross(tv, e1)
        w = (d[r] * q).sum(1) * inv
        t = (e2 * q).sum(1) * inv
        hit = ok & (u >= 0) & (u <= 1) & (w >= 0) & (u + w <= 1) & (t > 1e-9)
        if hit.any():
            out[r] = int(np.argmin(np.where(hit, t, np.inf)))
    return out


def test_the_grid_ray_caster_finds_the_same_first_face_as_brute_force(small):
    rc = RayCaster(small.vertices, small.faces, engine="grid")
    rng = np.random.default_rng(0)
    o = np.column_stack([rng.uniform(-1, 21, 300), rng.uniform(-2, 2, 300), rng.uniform(0.2, 3.5, 300)])
    d = rng.normal(size=(300, 3))
    face, t = rc.first_hit(o, d)
    assert (face >= 0).mean() > 0.8  # most rays from inside meet the tube
    assert (face == _brute_first_hit(o, d, rc.v0, rc.v1, rc.v2)).all()
    # a length limit and a skipped face
    hit = face >= 0
    face2, _ = rc.first_hit(o[hit], d[hit], max_t=t[hit] * 0.999)
    assert (face2 == -1).all()
    face3, _ = rc.first_hit(o[hit], d[hit], skip=face[hit])
    assert (face3 != face[hit]).all()


def _box_roadway():
    """A 4 m x 3 m box roadway, 12 m long (no arch, no noise), and a free-standing pillar in it."""
    import trimesh

    s = syn.synthetic_roadway(length_m=12.0, span_m=4.0, wall_height_m=3.0, rise_m=0.0, station_m=0.25,
                              profile_step_m=0.25, boxes=(), noise_m=0.0)
    pillar = trimesh.creation.box(extents=(1.2, 1.0, 2.8))
    pillar.apply_translation((6.0, -1.35, 1.4))
    v = np.vstack([s.vertices, pillar.vertices])
    f = np.vstack([s.faces, pillar.faces + len(s.vertices)])
    return v, f, len(s.faces), (np.array([5.4, -1.85, 0.0]), np.array([6.6, -0.85, 2.8]))


def _slab(o, d, lo, hi):
    """Ray parameters (t_enter, t_exit) of the axis-aligned box ahead of the ray (t_enter >= 0),
    inf where the ray misses it or it lies behind."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (lo - o) / d, (hi - o) / d
    tn = np.maximum(np.nanmax(np.minimum(t1, t2), axis=1), 0.0)
    tf = np.nanmin(np.maximum(t1, t2), axis=1)
    return np.where(tn <= tf, tn, np.inf), tf


def test_coverage_of_the_real_surface_matches_an_exact_oracle():
    v, f, n_tunnel, (lo, hi) = _box_roadway()
    surf = surface_from_mesh(v, f)
    path = np.array([[0.5, 0.6], [11.5, 0.6]])
    params = SprayParams()
    cov = scan_coverage(surf, path, params=params, engine="grid")
    # the oracle: every pose, the boom's pivot 0.3 m ahead, the nozzle at the face's height rule,
    # reach, incidence, and the pillar (the only thing that can stand in the way in a box section)
    poses = cov.poses
    piv = poses[:, :2] + 0.3 * np.column_stack([np.cos(poses[:, 2]), np.sin(poses[:, 2])])
    test = np.nonzero(~surf.floor[:n_tunnel])[0]  # the roadway's own rib and roof faces
    c, n = surf.centres[test], surf.normals[test]
    nz = np.clip(c[:, 2] + 1.25 * n[:, 2], 0.5, 3.5)
    cos_max = math.cos(math.radians(45.0))
    expect = np.zeros(len(test), bool)
    open_sight = np.zeros(len(test), bool)  # the answer without the pillar
    ambiguous = np.zeros(len(test), bool)
    for p in piv:
        o = np.column_stack([np.full(len(test), p[0]), np.full(len(test), p[1]), nz])
        vec = c - o
        dist = np.linalg.norm(vec, axis=1)
        cosv = -(vec * n).sum(1) / dist
        tn, tf = _slab(o, vec / dist[:, None], lo, hi)
        blocked = tn < dist
        ok = (dist >= 0.5) & (dist <= 3.5) & (cosv >= cos_max)
        expect |= ok & ~blocked
        open_sight |= ok
        # decisions within 1 mm or 1e-6 of a threshold, or rays grazing the pillar, are left out
        near = (np.abs(dist - 3.5) < 1e-3) | (np.abs(dist - 0.5) < 1e-3) | (np.abs(cosv - cos_max) < 1e-6)
        graze = np.isfinite(tn) & (np.abs(tf - tn) < 1e-3)
        ambiguous |= near | graze
    pos = {int(face): k for k, face in enumerate(cov.targets)}
    got = np.array([cov.covered[pos[int(face)]] for face in test])
    sure = ~ambiguous
    assert sure.sum() > 0.9 * len(test)
    assert (got[sure] == expect[sure]).all()
    assert expect[sure].any() and (~expect[sure]).any()  # both answers occur: the pillar's shadow, the far roof
    shadow = sure & open_sight & ~expect  # in reach, only the pillar hides them
    assert shadow.sum() >= 10 and not got[shadow].any()
    assert (c[shadow, 1] < -1.9).all() and (np.abs(c[shadow, 0] - 6.0) < 1.0).all()  # the rib behind it


def test_stations_time_and_material_follow_the_spray_figures(roadway):
    s = roadway
    surf = surface_from_mesh(s.vertices, s.faces)
    th = thickness(surf, s.profile)
    path = np.array([[0.5, 0.0], [19.5, 0.0]])
    params = SprayParams()
    cov = scan_coverage(surf, path, params=params, caster=RayCaster(surf.vertices, surf.faces, engine="grid"))
    assert cov.area_coverage > 0.95
    plan = scan_stations(cov, th.volume_m3)
    owned = np.concatenate([st.elements for st in plan.stations])
    assert len(owned) == len(np.unique(owned)) == int(cov.covered.sum())  # every covered face once
    vol = th.volume_m3[cov.targets[owned]].sum()
    rate = params.spray_rate_m2pmin * params.layer_thickness_m / 60.0  # m^3/s
    assert plan.spray_s == pytest.approx(vol / rate)
    assert plan.material_m3 == pytest.approx(vol / (1 - params.rebound_fraction))
    assert plan.lower_bound <= len(plan.stations)
    # more over-break, more time: the stations over the pocket spray longer per area than elsewhere
    per_area = [st.spray_s / st.area_m2 for st in plan.stations if st.area_m2 > 0]
    assert max(per_area) > 1.2 * min(per_area)


# ---------------------------------------------------------------- the bundled scan and the CLI

def test_the_bundled_scan_is_small_and_is_what_its_generator_writes():
    path = REPO / "assets" / "roadway_scan.ply"
    assert path.stat().st_size < 2_000_000
    assert path.read_bytes() == syn.bundled_scan_bytes()


def _cli(argv, capsys):
    from spraypath.studio.cli import main

    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_scan_writes_a_ros_map_with_unknown_as_205(tmp_path, capsys):
    from PIL import Image

    from spraypath.core.io import load_map

    scan = REPO / "assets" / "roadway_scan.ply"
    rc, out, err = _cli(["scan", str(scan), "--resolution", "0.2", "--out", str(tmp_path / "g.yaml")], capsys)
    assert rc == 0, err
    assert "floor" in out and (tmp_path / "g.pgm").is_file()
    px = np.array(Image.open(tmp_path / "g.pgm"))
    assert set(np.unique(px)) == {0, 205, 254}
    g = load_map(str(tmp_path / "g.yaml"))
    assert g.resolution == 0.2 and g.unknown.any() and g.occupancy.any()
    # the scan itself is a MAP: the same grid at the default resolution
    direct = load_map(str(scan))
    assert direct.resolution == 0.1 and direct.meta["format"] == "scan" and direct.unknown.any()
    # the same roadway written in mm with y up gives the same grid with --unit mm --up y
    yup = tmp_path / "yup.ply"
    known = syn.bundled_scan()
    yup.write_bytes(syn.ply_bytes(syn.transform(known.vertices, unit="mm", up="y"), known.faces))
    rc, out, err = _cli(["scan", str(yup), "--unit", "mm", "--up", "y", "--resolution", "0.2",
                         "--out", str(tmp_path / "y.npz")], capsys)
    assert rc == 0, err
    gy = load_map(str(tmp_path / "y.npz"))
    assert gy.shape == g.shape and (gy.occupancy != g.occupancy).mean() < 0.01


def test_cli_bad_scans_and_options_exit_2_in_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.ply"
    bad.write_bytes(b"nope")
    for argv in (["scan", str(bad)], ["plan", str(bad)], ["spray", str(bad)],
                 ["scan", str(REPO / "assets" / "roadway_scan.ply"), "--resolution", "0"],
                 ["scan", str(REPO / "assets" / "roadway_scan.ply"), "--band-m", "2,1"]):
        rc, out, err = _cli(argv, capsys)
        assert rc == 2, argv
        assert err.count("\n") == 1 and "Traceback" not in err, err


def test_cli_spray_on_a_scan_writes_the_thickness_figures(tmp_path, capsys):
    scan = REPO / "assets" / "roadway_scan.ply"
    design = tmp_path / "design.json"
    design.write_text(json.dumps({"arch": {"span_m": 5, "wall_height_m": 2.5, "rise_m": 1.5}}))
    rc, out, err = _cli(["spray", str(scan), "--design-profile", str(design), "--resolution", "0.2",
                         "--out", str(tmp_path / "s.json"), "--csv", str(tmp_path / "s.csv")], capsys)
    assert rc == 0, err
    doc = json.loads((tmp_path / "s.json").read_text())
    th = doc["thickness"]
    known = syn.bundled_scan()
    assert th["fill_m3"] == pytest.approx(known.fill_m3, rel=0.01)
    assert th["underbreak_m3"] == pytest.approx(known.underbreak_m3, rel=0.02)
    assert th["underbreak_m2"] > 0 and th["layer_m3"] > 0 and doc["design"].startswith("design profile: arch")
    assert doc["coverage"] > 0.9 and doc["stations"]
    rows = (tmp_path / "s.csv").read_text().splitlines()
    assert rows[0].startswith("station,x_m,y_m") and "fill_m3" in rows[0] and len(rows) == len(doc["stations"]) + 1
    total = sum(float(r.split(",")[9]) for r in rows[1:])
    assert total == pytest.approx(sum(st["volume_m3"] for st in doc["stations"]), rel=1e-3)
    # without a design the output says the median cross-section is the design
    rc, out, err = _cli(["spray", str(scan), "--resolution", "0.2", "--out", str(tmp_path / "m.json")], capsys)
    assert rc == 0, err
    assert "median cross-section" in json.loads((tmp_path / "m.json").read_text())["design"]
    assert "median cross-section" in out




def test_a_scan_uploaded_to_the_studio_becomes_its_grid_with_the_same_checks(tmp_path):
    from spraypath.core.io import MapFormatError
    from spraypath.studio.mapfiles import UploadCollector

    up = UploadCollector()
    try:
        data = (REPO / "assets" / "roadway_scan.ply").read_bytes()
        grid, msg = up.add("site/roadway.ply", data)
        assert grid is not None and msg == "" and grid.resolution == 0.1 and grid.unknown.any()
        huge = (b"ply\nformat binary_little_endian 1.0\nelement vertex 900000000\nproperty float x\n"
                b"property float y\nproperty float z\nend_header\n")
        with pytest.raises(MapFormatError, match=r"^huge\.ply: declares 900,000,000 points") as e:
            up.add("huge.ply", huge)
        assert "spraypath-upload" not in str(e.value)  # the uploaded name, never the server's path
        with pytest.raises(MapFormatError, match="not a map file"):
            up.add("scan.las", b"LASF")
    finally:
        up.close()
