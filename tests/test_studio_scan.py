"""A 3-D scan in the studio (a real server on 127.0.0.1, a headless tab): the Scan tab draws the
scan opened on the command line, from the Map tab's bundled files or as an upload; colour modes
and the grid/scan switch; figures from the whole scan; uploads held to the size caps before they
are parsed, one-line refusals naming only the uploaded file, and nothing read outside the upload."""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from spraypath.core.scan import synthetic as syn
from spraypath.core.scan.display import class_areas
from spraypath.studio.app import StudioApp
from spraypath.studio.testing import FakeClient, wait_for

REPO = Path(__file__).resolve().parents[1]
BUNDLED = REPO / "assets" / "roadway_scan.ply"


def connect(app):
    before = set(app.sessions)
    c = FakeClient(app.port)
    (cid,) = wait_for(lambda: [k for k in app.sessions if k not in before][:1])
    s = app.sessions[cid]
    wait_for(lambda: "ready" in s.extras)
    return c, s


def notes_of(session):
    out = []
    session.on("notify", lambda title, body="", level="info": out.append((title, body, level)))
    return out


@pytest.fixture(scope="module")
def scan_app(tmp_path_factory):
    import spraypath.studio.scanfiles as sf

    orig = sf.DRAW_FACES
    sf.DRAW_FACES = 6_000  # the bundled scan (23,000 faces) is drawn decimated here
    app = StudioApp(str(BUNDLED), port=0, workspace=tmp_path_factory.mktemp("ws"), verbose=False, plan_on_connect=False,
                    session_lookup_timeout_s=1.0)
    yield app
    app.stop()
    sf.DRAW_FACES = orig


def test_the_command_line_scan_is_drawn_with_both_colourings_and_the_grid_switch(scan_app):
    c, s = connect(scan_app)
    try:
        panel = s.extras["scan"]
        assert panel.doc is scan_app.initial_scan and panel.doc.label == "roadway_scan.ply"
        assert wait_for(lambda: "thickness" in panel.layer.drawn, 90)
        wait_for(lambda: not panel.progress.visible)
        mesh = panel.doc.draw_mesh()
        surf = panel.doc.prepared.surface
        assert 0 < mesh.n_faces <= 6_000 < surf.n_faces
        assert sum(panel.layer.class_faces["thickness"]) == mesh.n_faces  # every drawn triangle in one class mesh
        names = wait_for(lambda: {n for _, _, n in c.named if n.startswith("/sp/ext/scan/thickness/c")})
        assert len(names) == len(panel.layer.class_faces["thickness"])
        # the scan view: the grid's walls, roof and unknown layer off; the grid view brings them back
        assert wait_for(lambda: (s.view.walls, s.view.unknown) == (False, False)) and panel.layer.root.visible
        panel.set_show("grid")
        assert (s.view.walls, s.view.unknown) == (True, True) and not panel.layer.root.visible
        panel.set_show("scan")
        assert s.view.walls is False and panel.layer.root.visible
        # the legend's areas are the whole scan's, and the drawn (decimated) triangles keep their shares
        th_cl = panel.classes["thickness"]
        full = class_areas(th_cl.per_face, surf.areas, n_classes=len(th_cl.labels))
        assert full.sum() == pytest.approx(surf.areas.sum())
        assert f"{full[0]:,.1f} m²" in panel.legend.content
        # coverage quality: not computed yet, then the fused pipeline's own path on the scan's grid
        panel.set_mode("quality")
        assert "not computed yet" in panel.legend.content and panel.layer.mode == "quality"
        task = panel.compute_coverage(use_plan=False)
        assert task is not None and wait_for(lambda: "quality" in panel.layer.drawn, 180), panel.status.content
        q = panel.classes["quality"]
        good_full = class_areas(q.per_face, surf.areas, n_classes=4) / surf.areas.sum()
        v = mesh.vertices.astype(np.float64)
        tri_area = 0.5 * np.linalg.norm(np.cross(v[mesh.faces[:, 1]] - v[mesh.faces[:, 0]], v[mesh.faces[:, 2]] - v[mesh.faces[:, 0]]), axis=1)
        drawn_cls = np.array([{(120, 114, 106): 0, (214, 40, 40): 1, (236, 176, 36): 2, (46, 184, 92): 3}[tuple(x)]
                              for x in panel.layer.colours()])
        drawn_share = np.bincount(drawn_cls, weights=tri_area, minlength=4) / tri_area.sum()
        assert np.abs(drawn_share - good_full).max() < 0.05, (drawn_share, good_full)
        assert panel.spray is not None and panel.spray.coverage.area_coverage > 0.9
        assert panel.layer.frames["quality"].visible and not panel.layer.frames["thickness"].visible
        panel.set_mode("thickness")
        assert panel.layer.frames["thickness"].visible and not panel.layer.frames["quality"].visible
        # the report: the thickness figures of the whole scan
        name, data = panel.export_file("json")
        doc = json.loads(data)
        assert name.endswith(".json") and doc["thickness"]["fill_m3"] > 0 and doc["faces"] == surf.n_faces
        assert panel.export_file("csv")[1].decode().startswith("station,")
        # another map: the scan goes (the grid's layers back); undo: it comes back
        from spraypath.core.io import load_map

        s.load(load_map("tunnel:7"), "tunnel:7")
        assert wait_for(lambda: panel.doc is None)
        assert s.view.walls is True and "No scan open" in panel.status.content
        s.undo()
        assert wait_for(lambda: panel.doc is scan_app.initial_scan and "thickness" in panel.layer.drawn, 60)
    finally:
        c.close()


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    a = StudioApp("random:30x24:0.1:5", port=0, workspace=tmp_path_factory.mktemp("ws2"), verbose=False,
                  plan_on_connect=False, max_upload_bytes=4 * 2**20, session_lookup_timeout_s=1.0)
    yield a
    a.stop()


def _small_ply() -> bytes:
    s = syn.synthetic_roadway(length_m=8.0, station_m=0.25, profile_step_m=0.25, seed=3)
    return syn.ply_bytes(syn.transform(s.vertices), s.faces)


def test_the_bundled_scan_opens_from_the_map_tabs_presets(app):
    c, s = connect(app)
    try:
        mp, panel = s.extras["panels"]["map"], s.extras["scan"]
        assert panel.doc is None and "roadway_scan.ply" in mp.preset._impl.props.options
        c.send_gui(mp.preset._impl.uuid, {"value": "roadway_scan.ply"})
        wait_for(lambda: mp.preset.value == "roadway_scan.ply")
        c.send_gui(mp.load_preset._impl.uuid, {"value": True})
        assert wait_for(lambda: panel.doc is not None and "thickness" in panel.layer.drawn, 90)
        assert panel.doc.label == "roadway_scan.ply" and s.grid is panel.doc.grid
    finally:
        c.close()


def test_scan_uploads_are_capped_before_parsing_and_read_nothing_outside_the_upload(app, tmp_path):
    secret = tmp_path / "server_secret.mtl"
    secret.write_text("newmtl rock\nKd 1 0 0\n")
    buf = tmp_path / "server_secret.bin"
    buf.write_bytes(b"\0" * 36)
    opened: list[str] = []
    watch = {"on": False}

    def audit(event, args):  # every file this process opens while the uploads are read
        if watch["on"] and event == "open" and args and isinstance(args[0], (str, bytes, Path)):
            opened.append(str(args[0]))

    sys.addaudithook(audit)
    c, s = connect(app)
    try:
        notes = notes_of(s)
        up = s.extras["panels"]["map"].upload
        panel = s.extras["scan"]

        def send(name: str, content: bytes) -> tuple:
            n = len(notes)
            c.upload(up._impl.uuid, name, content)
            wait_for(lambda: len(notes) > n, 60)
            return notes[-1]

        watch["on"] = True
        title, body, level = send("site/roadway.ply", _small_ply())
        assert title == "Map uploaded" and level == "info", (title, body)
        assert wait_for(lambda: panel.doc is not None and "thickness" in panel.layer.drawn, 90)
        assert panel.doc.label == "roadway.ply" and s.grid is panel.doc.grid
        good = panel.doc
        grid = s.grid
        # declared sizes are refused from the header, at the studio's cap (tighter than the core's 20 M)
        head = (b"ply\nformat binary_little_endian 1.0\nelement vertex %d\nproperty float x\n"
                b"property float y\nproperty float z\nend_header\n")
        for n_points, cap in ((900_000_000, "4,000,000"), (5_000_000, "4,000,000")):
            title, body, level = send("huge.ply", head % n_points + b"\0" * 64)
            assert title.startswith("Upload rejected") and level == "error"
            assert body == f"huge.ply: declares {n_points:,} points, more than the cap of {cap}", body
        # an OBJ naming a material library on the server: read from its bytes alone (no resolver)
        r = syn.synthetic_roadway(length_m=8.0, station_m=0.25, profile_step_m=0.25, seed=1)
        v = "\n".join(f"v {x} {y} {z}" for x, y, z in syn.transform(r.vertices))
        f = "\n".join(f"f {a + 1} {b + 1} {c + 1}" for a, b, c in r.faces)
        title, body, level = send("evil.obj", f"mtllib {secret}\nusemtl rock\n{v}\n{f}\n".encode())
        assert title == "Map uploaded", (title, body)
        assert wait_for(lambda: panel.doc is not None and panel.doc.label == "evil.obj" and "thickness" in panel.layer.drawn, 60)
        obj_doc, obj_grid = panel.doc, s.grid
        assert obj_doc.prepared.surface.n_faces == len(r.faces)
        # a glTF whose buffer is a file on the server: refused, the buffer never opened
        gltf = {"asset": {"version": "2.0"}, "buffers": [{"uri": str(buf), "byteLength": 36}],
                "bufferViews": [{"buffer": 0, "byteLength": 36}],
                "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"}],
                "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}]}
        js = json.dumps(gltf).encode()
        js += b" " * (-len(js) % 4)
        glb = b"glTF" + struct.pack("<II", 2, 12 + 8 + len(js)) + struct.pack("<I4s", len(js), b"JSON") + js
        title, body, level = send("evil.glb", glb)
        assert title.startswith("Upload rejected") and "\n" not in body and body.startswith("evil.glb: ")
        watch["on"] = False
        assert not [p for p in opened if "server_secret" in p], opened
        assert all("spraypath-upload" not in n[1] and str(tmp_path) not in n[1] for n in notes)
        # the refused uploads left the map and its scan alone
        assert s.grid is obj_grid and panel.doc is obj_doc
        assert good is not obj_doc and grid is not obj_grid
    finally:
        watch["on"] = False
        c.close()


def test_a_scans_grid_without_its_scan_gets_the_grid_layers_back(app):
    """A workspace saved in the scan view and restored without its scan (scans are not saved): the
    grid's walls and unknown layer come back, and the tab says why the scan is missing."""
    from spraypath.studio.scanfiles import open_scan

    c, s = connect(app)
    try:
        panel = s.extras["scan"]
        grid = open_scan(BUNDLED).grid  # its grid, the scan not registered with the tab
        s.set_view("walls", False)
        s.set_view("unknown", False)
        s.load(grid, "restored")
        assert wait_for(lambda: s.view.walls is True and s.view.unknown is True)
        assert panel.doc is None and "no longer holds" in panel.status.content
    finally:
        c.close()
