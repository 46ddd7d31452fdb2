"""Issue 16, the studio server: each test reproduces one attack or fault and checks it now fails safe.

Everything talks to 127.0.0.1 only (the unbindable-address case binds, sends nothing)."""

from __future__ import annotations

import io
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
import zipfile
import zlib
from pathlib import Path

import numpy as np
import pytest

from spraypath.core.io import load_map
from spraypath.studio.app import STORAGE_KEY, StudioApp
from spraypath.studio.mapfiles import IMAGE_REF_REFUSED, UploadCollector, map_npz_bytes
from spraypath.studio.session import MapState, Session, new_secret, session_id_from_secret
from spraypath.studio.testing import FakeClient, wait_for
from spraypath.studio.workspace import Workspace

REPO = Path(__file__).resolve().parents[1]



@pytest.fixture(scope="module")
def app(tmp_path_factory):
    ws = tmp_path_factory.mktemp("ws")
    a = StudioApp("random:30x24:0.1:5", port=0, workspace=ws, verbose=False, session_lookup_timeout_s=2.0,
                  plan_on_connect=False, max_upload_bytes=4 * 2**20)
    yield a
    a.stop()


def connect(app, storage=None, **kw):
    before = set(app.sessions)
    c = FakeClient(app.port, storage=storage, **kw)
    (cid,) = wait_for(lambda: [k for k in app.sessions if k not in before][:1])
    s = app.sessions[cid]
    wait_for(lambda: "ready" in s.extras)
    c.wait_quiet()
    return c, s


def notes_of(session):
    out = []
    session.on("notify", lambda title, body="", level="info": out.append((title, body, level)))
    return out


def ros_yaml(image: str) -> bytes:
    return (f"image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
            "occupied_thresh: 0.65\nfree_thresh: 0.196\n").encode()


def zip_of(files: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for n, b in files.items():
            z.writestr(n, b)
    return buf.getvalue()


# ---------------------------------------------------------------------------------------------- 1
def test_upload_yaml_image_pointing_at_server_files_is_refused_without_revealing_them(app, tmp_path):
    from PIL import Image

    secret_png = tmp_path / "server_secret.png"
    Image.fromarray(np.zeros((8, 8), np.uint8)).save(secret_png)
    missing = tmp_path / "no_such_file.png"
    c, s = connect(app)
    try:
        notes = notes_of(s)
        up = s.extras["panels"]["map"].upload
        before = s.grid
        messages = []
        for image in (str(secret_png), str(missing), "../" * 12 + str(secret_png).lstrip("/"),
                      "x/../../" + secret_png.name, "~/" + secret_png.name):
            for name, content in (("x.zip", zip_of({"x.yaml": ros_yaml(image)})), ("x.yaml", ros_yaml(image))):
                n = len(notes)
                c.upload(up._impl.uuid, name, content)
                wait_for(lambda: len(notes) > n)
                title, body, level = notes[-1]
                assert title.startswith("Upload rejected") and level == "error", notes[-1]
                messages.append(body)
        assert s.grid is before  # the server file never became the tab's map
        # one message, the same whether the server file exists or not, naming no server path
        assert {m.split(": ", 1)[1] for m in messages} == {IMAGE_REF_REFUSED}
        assert not any(str(tmp_path) in m or "server_secret" in m for m in messages)
    finally:
        c.close()
    # a legitimate pair (image next to the YAML inside the upload) still loads
    png = io.BytesIO()
    Image.fromarray(np.full((6, 9), 255, np.uint8)).save(png, format="PNG")
    col = UploadCollector()
    try:
        grid, _ = col.add("ok.zip", zip_of({"ok.yaml": ros_yaml("ok.png"), "ok.png": png.getvalue()}))
        assert grid.shape == (6, 9)
    finally:
        col.close()


# ---------------------------------------------------------------------------------------------- 2
def test_preset_traversal_and_out_of_range_gui_values_are_refused_on_the_server(app, tmp_path):
    c, s = connect(app)
    try:
        notes = notes_of(s)
        mp = s.extras["panels"]["map"]
        grid_before = s.grid
        cases = []
        if mp.preset is not None:
            cases.append((mp.preset, {"value": "../../../../tmp/x.map"}))
            cases.append((mp.preset, {"options": ["../../../../tmp/x.map"], "value": "../../../../tmp/x.map"}))
        cases += [
            (mp.width, {"value": 5000}),           # GUI max 4000
            (mp.height, {"value": -3}),
            (mp.width, {"value": 12.5}),           # whole cells only
            (mp.width, {"max": 100000}),           # a property, not a value
            (mp.density, {"value": float("nan")}),
            (mp.resolution, {"value": "1e-300"}),
            (mp.mode, {"value": "Delete server"}),
            (s.extras["panels"]["plan"].planner, {"value": "os.system"}),
            (s.extras["panels"]["view"].toggles["walls"], {"value": "yes"}),
            (mp.new_random, {"value": False}),
        ]
        for handle, updates in cases:
            before = handle._impl.value
            props_max = getattr(handle._impl.props, "max", None)
            n = len(notes)
            c.send_gui(handle._impl.uuid, updates)
            wait_for(lambda: len(notes) > n)
            assert notes[-1][0] == "Value refused", (updates, notes[-1])
            assert handle._impl.value == before and getattr(handle._impl.props, "max", None) == props_max
        assert s.grid is grid_before
        # values the GUI offers still pass
        c.send_gui(mp.width._impl.uuid, {"value": 25})
        c.send_gui(mp.height._impl.uuid, {"value": 4000})
        wait_for(lambda: mp.width.value == 25 and mp.height.value == 4000)
        if mp.preset is not None:
            c.send_gui(mp.load_preset._impl.uuid, {"value": True})
            wait_for(lambda: s.history_labels and s.history_labels[-1] == mp.preset.value, timeout=60)
    finally:
        c.close()


# ---------------------------------------------------------------------------------------------- 3
def _handshake(port, *, origin=None, host=None, path=""):
    """Status of a raw websocket handshake to 127.0.0.1 (101 = accepted)."""
    import viser
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    headers = {}
    if origin is not None:
        headers["Origin"] = origin
    if host is not None:
        headers["Host"] = host
    try:
        ws = connect(f"ws://127.0.0.1:{port}{path}", subprotocols=[f"viser-v{viser.__version__}"],
                     additional_headers=headers or None, open_timeout=10)
    except InvalidStatus as exc:
        return exc.response.status_code
    ws.close()
    return 101


def _raw_status(port, host, *, websocket=False):
    """HTTP status of a GET (or websocket upgrade) to 127.0.0.1 sent with exactly this Host."""
    import base64

    import viser

    lines = ["GET / HTTP/1.1", f"Host: {host}"]
    if websocket:
        lines += ["Upgrade: websocket", "Connection: Upgrade", "Sec-WebSocket-Version: 13",
                  f"Sec-WebSocket-Key: {base64.b64encode(os.urandom(16)).decode()}",
                  f"Sec-WebSocket-Protocol: viser-v{viser.__version__}"]
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sk:
        sk.sendall(("\r\n".join(lines) + "\r\n\r\n").encode())
        return int(sk.recv(100).split(b" ")[1])


def test_cross_site_websocket_and_dns_rebinding_are_refused(app):
    p = app.port
    assert _handshake(p, origin="http://evil.example") == 403
    assert _handshake(p, origin=f"http://evil.example:{p}") == 403
    assert _handshake(p, origin=f"http://localhost:{p + 1}") == 403  # another local web page
    assert _handshake(p, origin="null") == 403
    assert _raw_status(p, f"evil.example:{p}", websocket=True) == 403  # DNS rebinding
    assert _raw_status(p, f"127.0.0.1:{p}", websocket=True) == 101
    assert _handshake(p, host=f"127.0.0.1:{p}") == 403  # two Host headers
    assert _handshake(p, origin=f"http://127.0.0.1:{p}") == 101
    assert _handshake(p, origin=f"http://localhost:{p}") == 101
    assert _handshake(p) == 101  # no Origin: not a web page
    assert "Origin 'http://evil.example' is not this studio" in app.gate.refusals
    # plain HTTP with a foreign Host is refused too (the page is not served to a rebound name)
    assert _raw_status(p, f"evil.example:{p}") == 403
    assert _raw_status(p, f"localhost:{p}") == 200


def test_wildcard_bind_accepts_its_own_addresses_but_not_other_origins_or_rebound_names():
    from websockets.datastructures import Headers

    from spraypath.studio.guard import ConnectionGate

    g = ConnectionGate("0.0.0.0", token="x" * 20, extra_hosts=("studio.example.org",))
    g.port = 8080
    tok = "/t/" + "x" * 20

    def check(host, origin=None, path=tok):
        h = Headers(Host=host) if origin is None else Headers(Host=host, Origin=origin)
        return g.check(h, path, websocket=True)

    assert check("192.168.1.7:8080", "http://192.168.1.7:8080") is None  # the page it served
    assert check("192.168.1.7:8080", "http://1.2.3.4:8080") is not None  # a page elsewhere, same port
    assert check("evil.example:8080", "http://evil.example:8080") is not None  # rebinding
    assert check("studio.example.org", "https://studio.example.org") is None  # --allow-host (a TLS proxy)
    assert check("192.168.1.7:8080", "http://192.168.1.7:8080", path="/") == "missing or wrong access token"


def test_access_token_is_required_when_given_and_generated_off_loopback(tmp_path, monkeypatch, capsys):
    a = StudioApp("random:12:0.1:1", port=0, workspace=tmp_path, verbose=False, plan_on_connect=False,
                  token="t0ken-for-this-test-only")
    try:
        p = a.port
        assert a.url == f"http://127.0.0.1:{p}/t/t0ken-for-this-test-only/"
        assert _handshake(p) == 403
        assert _handshake(p, path="/t/wrong-token-xxxxxxxxxxx") == 403
        assert _handshake(p, path="/t/t0ken-for-this-test-only") == 101
    finally:
        a.stop()
    with pytest.raises(ValueError, match="--token"):
        StudioApp("random:12:0.1:1", port=0, workspace=tmp_path, token="short")
    # off loopback: a token is generated, the URL carries it, and the CLI warns loudly
    from spraypath.studio.commands import studio as cmd

    seen = {}

    class FakeApp:
        def __init__(self, map_spec, **kw):
            seen.update(kw)
            from spraypath.studio.guard import is_loopback_host, new_token

            self.token = kw["token"] or (None if is_loopback_host(kw["host"]) else new_token())
            self.initial_grid, self.workspace, self.port_note = load_map("random:5:0.0:1"), None, ""
            self.url = f"http://{kw['host']}:8080/t/{self.token}/"

        def stop(self):
            seen["stopped"] = True

    monkeypatch.setattr("spraypath.studio.app.StudioApp", FakeApp)
    monkeypatch.setattr(cmd, "_warm_in_background", lambda: None)
    monkeypatch.setattr(cmd.time, "sleep", lambda s: (_ for _ in ()).throw(KeyboardInterrupt()))
    from spraypath.studio.cli import main

    assert main(["studio", "--host", "10.1.2.3"]) == 0
    out, err = capsys.readouterr()
    assert "WARNING" in err and "10.1.2.3" in err
    url = next(line for line in out.splitlines() if line.startswith("spraypath studio: "))
    assert url.startswith("spraypath studio: http://10.1.2.3:8080/t/") and len(url.split("/t/")[1]) > 30
    assert seen["stopped"]


# ---------------------------------------------------------------------------------------------- 4
def test_setting_the_stored_id_to_another_tabs_session_does_not_take_it_over(app):
    storage_a: dict = {}
    a, sa = connect(app, storage_a)
    try:
        cell = next((x, y) for y in range(sa.grid.height) for x in range(sa.grid.width)
                    if not sa.grid.occupancy[y, x] and (x, y) not in (sa.start, sa.goal))
        sa.toggle(cell)
        app.workspace.flush(10)
        secret_a = storage_a[STORAGE_KEY]
        assert sa.id not in secret_a and session_id_from_secret(secret_a) == sa.id
        state_text = (app.workspace.session_dir(sa.id) / "state.json").read_text()
        assert secret_a not in state_text and storage_a["spraypath-browser"] not in state_text
        a.close()
        wait_for(lambda: sa.id not in app._live_ids)
        # the attacker knows A's id (shown in A's GUI, the folder name) and stores it as its own
        for stolen in (sa.id, sa.id + "x" * 20, "../" + sa.id):
            b, sb = connect(app, {STORAGE_KEY: stolen})
            try:
                assert sb.id != sa.id and not sb.grid.occupancy[cell[1], cell[0]]
                mp = sb.extras["panels"]["map"]
                assert not any(sa.id in o for o in mp.saved.options)  # not listed to other browsers
                notes = notes_of(sb)
                n = len(notes)
                b.send_gui(mp.saved._impl.uuid, {"value": f"{sa.id}  2026-01-01 00:00"})
                wait_for(lambda: len(notes) > n)
                assert notes[-1][0] == "Value refused"
                b.send_gui(mp.open_saved._impl.uuid, {"value": True})
                time.sleep(0.3)
                assert not sb.grid.occupancy[cell[1], cell[0]]
            finally:
                b.close()
                wait_for(lambda: sb.id not in app._live_ids)
        # A comes back with its secret: its own work, listed under its own browser
        a, sa2 = connect(app, storage_a)
        assert sa2.id == sa.id and sa2.grid.occupancy[cell[1], cell[0]]
        assert any(o.split()[0] == sa.id for o in sa2.extras["panels"]["map"].saved.options)
        # an explicit share: a secret link opens a copy in another browser; a forged one does not
        link = app.share_link(sa2)
        app.workspace.flush(10)
        share_path = link.split(str(app.port), 1)[1].rstrip("/")
        storage_c: dict = {}
        c, sc = connect(app, storage_c, path=share_path)
        try:
            assert sc.id != sa.id and sc.grid.occupancy[cell[1], cell[0]]
            other = next((x, y) for y in range(sc.grid.height) for x in range(sc.grid.width)
                         if not sc.grid.occupancy[y, x] and (x, y) not in (sc.start, sc.goal, cell))
            sc.toggle(other)  # the copy is the recipient's own: the owner's map does not change
            app.workspace.flush(10)
            assert not sa2.grid.occupancy[other[1], other[0]]
        finally:
            c.close()
            wait_for(lambda: sc.id not in app._live_ids)
        c, sc2 = connect(app, storage_c, path=share_path)  # reloading the link keeps the recipient's edits
        try:
            assert sc2.id == sc.id and sc2.grid.occupancy[other[1], other[0]]
        finally:
            c.close()
        forged = share_path.rsplit(".", 1)[0] + "." + new_secret()
        d, sd = connect(app, {}, path=forged)
        try:
            assert sd.id != sa.id and not sd.grid.occupancy[cell[1], cell[0]]
        finally:
            d.close()
    finally:
        a.close()


# ---------------------------------------------------------------------------------------------- 7
def _bomb_png(w=30000, h=30000) -> bytes:
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", w, h, 1, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00" * 1000)) + chunk(b"IEND", b"")


def test_oversized_stalled_and_bomb_uploads_are_refused_with_a_notice(app):
    c, s = connect(app)
    try:
        notes = notes_of(s)
        up = s.extras["panels"]["map"].upload
        uid = up._impl.uuid
        states = s.client.gui._current_file_upload_states
        before = s.grid
        # declared 300 MiB: refused at the first message, nothing buffered
        n = len(notes)
        c.start_upload(uid, "huge.map", size_bytes=300 * 2**20, part_count=600)
        wait_for(lambda: len(notes) > n)
        assert "over the upload limit" in notes[-1][1] and not states
        # parts beyond the declared size drop the transfer
        tid = c.start_upload(uid, "liar.map", size_bytes=10, part_count=2)
        wait_for(lambda: tid in states)
        c.send_part(uid, tid, 0, b"x" * 100_000)
        wait_for(lambda: tid not in states)
        assert "more data than the declared" in notes[-1][1]
        # an unfinished upload is dropped after the timeout (the reaper, driven with a later clock)
        tid = c.start_upload(uid, "slow.map", size_bytes=2000, part_count=2)
        c.send_part(uid, tid, 0, b"y" * 1000)
        wait_for(lambda: tid in states and states[tid]["transferred_bytes"] == 1000)
        gate = s.extras["upload_gate"]
        assert gate.reap(time.monotonic()) == 0  # not yet
        assert gate.reap(time.monotonic() + app.upload_timeout_s + 1) == 1
        assert tid not in states and "not finished within" in notes[-1][1]
        # a decompression bomb (a 30000 x 30000 PNG in 1 KB) gives the tab a notice, map unchanged
        n = len(notes)
        c.upload(uid, "bomb.png", _bomb_png())
        wait_for(lambda: len(notes) > n)
        assert notes[-1][0].startswith("Upload rejected") and "bomb.png" in notes[-1][1] and notes[-1][2] == "error"
        # a YAML alias bomb (600 bytes that expand to 10^9 nodes) is refused, not expanded
        bomb = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
            f"{chr(98 + i)}: &{chr(98 + i)} [" + ", ".join([f"*{chr(97 + i)}"] * 10) + "]\n" for i in range(8))
        n = len(notes)
        c.upload(uid, "bomb.zip", zip_of({"bomb.yaml": (bomb + "image: bomb.pgm\nresolution: 0.05\n").encode(),
                                         "bomb.pgm": b"P5 2 2 255\n\x00\x00\x00\x00"}))
        wait_for(lambda: len(notes) > n)
        assert notes[-1][0].startswith("Upload rejected") and "aliases" in notes[-1][1]
        assert s.grid is before
    finally:
        c.close()


# ---------------------------------------------------------------------------------------------- 10
def _session(grid_spec="random:20:0.1:3", sid=None):
    from spraypath.studio.session import default_endpoints

    g = load_map(grid_spec)
    st, gl = default_endpoints(g)
    return Session(MapState(g, st, gl), session_id=sid)


def test_crash_between_map_and_manifest_never_pairs_new_map_with_old_state(tmp_path, monkeypatch):
    ws = Workspace(tmp_path)
    s = _session()
    ws.write_now(s, revision=1)
    old_occ = s.grid.occupancy.copy()
    old_start = s.start
    free = [(x, y) for y in range(20) for x in range(20) if not s.grid.occupancy[y, x] and (x, y) not in (s.start, s.goal)]
    s.toggle(free[0])
    s.set_start(free[1])
    import spraypath.studio.workspace as wsmod

    real = os.replace

    def crash_on_manifest(src, dst):
        if str(dst).endswith("state.json"):
            raise OSError("simulated power cut")
        return real(src, dst)

    monkeypatch.setattr(wsmod.os, "replace", crash_on_manifest)
    with pytest.raises(OSError, match="power cut"):
        ws.write_now(s, revision=2)
    monkeypatch.setattr(wsmod.os, "replace", real)
    back = Workspace(tmp_path).load(s.id)  # a restart: the old map with its own old state
    assert np.array_equal(back.state.grid.occupancy, old_occ) and back.state.start == old_start
    # the stray temporary files of the crash are gone once the workspace reopens
    assert not [f for f in (tmp_path / s.id).iterdir() if ".tmp" in f.name]
    ws.write_now(s, revision=3)
    again = Workspace(tmp_path).load(s.id)
    assert again.state.grid.occupancy[free[0][1], free[0][0]] and again.state.start == free[1]
    assert len([f for f in (tmp_path / s.id).iterdir() if f.suffix == ".npz"]) == 1


def test_a_hanging_session_save_does_not_stop_the_other_sessions(tmp_path, monkeypatch):
    ws = Workspace(tmp_path, save_timeout_s=0.5)
    bad, good = _session(), _session("random:16:0.1:4")
    release = threading.Event()
    real = ws.write_now

    def write_now(session, *, revision=0):
        if session is bad:
            release.wait(60)  # e.g. a map whose metadata takes for ever to serialise
        return real(session, revision=revision)

    monkeypatch.setattr(ws, "write_now", write_now)
    notes = notes_of(bad)
    ws.save(bad)
    ws.save(good)
    wait_for(lambda: (tmp_path / good.id / "state.json").is_file())
    assert bad.id in ws.stuck and notes and notes[-1][0] == "Autosave is stuck"
    good.toggle(next((x, y) for y in range(16) for x in range(16) if not good.grid.occupancy[y, x] and (x, y) not in (good.start, good.goal)))
    ws.save(good)  # still saving the others while the bad one hangs
    wait_for(lambda: json.loads((tmp_path / good.id / "state.json").read_text())["obstacle_cells"] == int(good.grid.occupancy.sum()))
    release.set()
    assert ws.flush(30) and not ws.stuck and (tmp_path / bad.id / "state.json").is_file()


def test_sigterm_right_after_an_edit_flushes_it_like_ctrl_c(tmp_path):
    env = dict(os.environ, SPRAYPATH_STUDIO_INITIAL_PLAN="0", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "spraypath.studio", "studio", "random:300:0.0:1", "--port", "0", "--workspace", str(tmp_path)],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("spraypath studio: http://127.0.0.1:"), line + proc.stderr.read()
        port = int(line.split(":")[-1].strip().split("/")[0].split()[0])
        grid = load_map("random:300:0.0:1")
        c = FakeClient(port, storage={})
        try:
            c.wait_quiet(1.0, timeout_s=60, since=0)
            cell = (123, 77)
            mark = c.mark()
            c.click_cell(grid, cell)
            wait_for(lambda: "BatchedMeshesMessage" in c.types_since(mark))  # the edit is acknowledged
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(60) == 0
        finally:
            c.close()
    finally:
        if proc.poll() is None:
            proc.kill()
    ws = Workspace(tmp_path)
    (sid,) = [d.name for d in tmp_path.iterdir() if d.is_dir()]
    assert load_map(ws.map_path(sid)).occupancy[77, 123]
    assert not [f for f in (tmp_path / sid).iterdir() if ".tmp" in f.name]


# ---------------------------------------------------------------------------------------------- 11
@pytest.mark.parametrize("what,state,map_bytes", [
    ("state.json is a list", b"[1, 2, 3]", None),
    ("start is a string", json.dumps({"start": "abc", "saved_at": 1e12}).encode(), None),
    ("obstacles is a number", json.dumps({"obstacles": 7, "saved_at": 1e12}).encode(), None),
    ("settings is a list", json.dumps({"settings": [], "saved_at": 1e12}).encode(), None),
    ("garbage map.npz", json.dumps({"saved_at": 1e12}).encode(), b"PK\x03\x04 definitely not a zip"),
])
def test_bad_workspace_files_are_set_aside_and_the_tab_says_so(app, what, state, map_bytes):
    secret = new_secret()
    sid = session_id_from_secret(secret)
    d = app.workspace.root / sid
    d.mkdir()
    (d / "state.json").write_bytes(state)
    name, good = map_npz_bytes(load_map("random:10:0.1:1"))
    (d / "map.npz").write_bytes(map_bytes if map_bytes is not None else good)
    other, so = connect(app, {})  # another tab, open all along
    notes = []

    def hook(session):
        session.on("notify", lambda title, body="", level="info": notes.append((session.id, title, body)))

    app.connect_hooks.append(hook)
    try:
        storage = {STORAGE_KEY: secret}
        c, s = connect(app, storage)
        try:
            wait_for(lambda: any(n[0] == sid for n in notes))
            (_, title, body), = [n for n in notes if n[0] == sid]
            assert title == "Workspace not restored" and "set aside" in body and "restored" not in title.replace("not restored", "")
            assert s.id == sid and s.grid.shape == app.initial_grid.shape  # a fresh map, not a wedge
            kept = [p for p in app.workspace.root.iterdir() if p.name.startswith(sid + ".broken-")]
            assert len(kept) == 1 and (kept[0] / "state.json").read_bytes() == state  # kept for the user
            assert "restored_from" not in s.extras
            app.workspace.flush(10)
            assert (d / "state.json").is_file()  # the tab autosaves afresh under its own id
        finally:
            c.close()
            wait_for(lambda: sid not in app._live_ids)
        # the reload is a normal restore now, and the other tab never noticed
        c, s = connect(app, storage)
        try:
            wait_for(lambda: "restored_from" in s.extras)  # the restore finishes after the connect returns
        finally:
            c.close()
        assert s.id == sid and "restored_from" in s.extras
        assert so.extras.get("closed") is None and so.grid is not None
        kept = [p for p in app.workspace.root.iterdir() if p.name.startswith(sid + ".broken-")]
        assert "spraypath set this workspace aside" in (kept[0] / "WHY.txt").read_text()
    finally:
        app.connect_hooks.remove(hook)
        other.close()


# ---------------------------------------------------------------------------------------------- 12
def _fds(pid):
    out = []
    for f in Path(f"/proc/{pid}/fd").iterdir():
        try:
            out.append(os.readlink(f))
        except OSError:
            pass
    return out


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_planner_child_holds_no_listening_socket_and_dies_with_the_studio(app, tmp_path):
    from spraypath.studio.plan_service import PlanRequest, start_child
    from spraypath.studio.testing import sleeping_plan

    g = load_map("random:10:0.0:1")
    proc, conn = start_child(PlanRequest("adaptive", g, (0, 0), (9, 9), 30.0), target=sleeping_plan)
    try:
        # running the target: its parent watch thread is up (so multiprocessing's set-up, which
        # briefly holds the forkserver's own unix socket, is over)
        wait_for(lambda: proc.is_alive() and len(os.listdir(f"/proc/{proc.pid}/task")) >= 2)
        assert not [f for f in _fds(proc.pid) if f.startswith("socket:")], _fds(proc.pid)
    finally:
        proc.terminate()
        proc.join(10)
        conn.close()
    # a studio stand-in that listens, starts a long planning child, and is then killed -9
    script = tmp_path / "standin.py"
    script.write_text(
        "import socket, sys, time\n"
        "from core.io import load_map\n"
        "from studio.plan_service import PlanRequest, start_child\n"
        "from studio.testing import sleeping_plan\n"
        "s = socket.socket(); s.bind(('127.0.0.1', 0)); s.listen()\n"
        "p, c = start_child(PlanRequest('adaptive', load_map('random:10:0.0:1'), (0, 0), (9, 9), 120.0), target=sleeping_plan)\n"
        "print(s.getsockname()[1], p.pid, flush=True)\n"
        "time.sleep(300)\n")
    standin = subprocess.Popen([sys.executable, str(script)], cwd=REPO, stdout=subprocess.PIPE, text=True,
                               env=dict(os.environ, PYTHONPATH=str(REPO)))
    try:
        port, child = map(int, standin.stdout.readline().split())
        wait_for(lambda: Path(f"/proc/{child}").exists())
        standin.send_signal(signal.SIGKILL)
        standin.wait(30)

        def gone():
            try:
                return Path(f"/proc/{child}/status").read_text().split("State:")[1].split()[0] in ("Z", "X")
            except (OSError, IndexError):
                return True

        wait_for(gone, timeout=30)
        with socket.socket() as s2:  # nobody holds the port any more
            s2.bind(("127.0.0.1", port))
    finally:
        if standin.poll() is None:
            standin.kill()


# ---------------------------------------------------------------------------------------------- 13
def test_unbindable_address_fails_fast_in_one_line_and_only_a_taken_port_moves_on(tmp_path, capsys):
    from spraypath.studio.cli import main

    # 192.0.2.1 (TEST-NET-1) is no address of this machine: bind fails at once, nothing is sent
    assert main(["studio", "random:10:0.1:1", "--host", "192.0.2.1", "--port", "0", "--workspace", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("spraypath studio: error: cannot listen on 192.0.2.1:0:") and "\n" not in err
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        a = StudioApp("random:10:0.1:1", port=port, workspace=tmp_path, verbose=False, plan_on_connect=False)
        try:
            assert a.port != port and f"port {port} in use" in a.port_note and str(a.port) in a.port_note
        finally:
            a.stop()


# ---------------------------------------------------------------------------------------------- 3 + 4, in Chromium
@pytest.mark.browser
def test_real_browser_needs_the_token_and_a_share_link_opens_a_copy(tmp_path):
    chromium = "/usr/bin/chromium"
    if not Path(chromium).exists():
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(f"{chromium} is missing and CI=true")
        pytest.skip(f"{chromium} not found")
    pw = pytest.importorskip("playwright.sync_api")
    a = StudioApp("random:24x20:0.1:2", port=0, workspace=tmp_path, verbose=False, plan_on_connect=False,
                  token="browser-test-token-0123456789")
    args = ["--enable-unsafe-swiftshader", "--use-angle=swiftshader", "--disable-gpu", "--no-sandbox",
            "--disable-background-networking", "--disable-component-update", "--no-first-run"]
    try:
        with pw.sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium, args=args, headless=True)
            try:
                ctx = browser.new_context(viewport={"width": 900, "height": 600})
                pg = ctx.new_page()
                resp = pg.goto(f"http://127.0.0.1:{a.port}/")
                assert resp.status == 403 and not a.sessions  # no token: no page, no session
                pg.goto(a.url)
                pg.wait_for_selector("canvas", timeout=60_000)
                s = wait_for(lambda: next(iter(a.sessions.values()), None), timeout=60)
                wait_for(lambda: "ready" in s.extras, timeout=60)
                free = next((x, y) for y in range(s.grid.height) for x in range(s.grid.width)
                            if not s.grid.occupancy[y, x] and (x, y) not in (s.start, s.goal))
                s.toggle(free)
                link = a.share_link(s)
                assert link.startswith(a.url) and "/s/" in link
                a.workspace.flush(10)
                other = browser.new_context(viewport={"width": 900, "height": 600})  # another browser profile
                pg2 = other.new_page()
                pg2.goto(link)
                pg2.wait_for_selector("canvas", timeout=60_000)
                s2 = wait_for(lambda: next((x for x in a.sessions.values() if x is not s), None), timeout=60)
                wait_for(lambda: "ready" in s2.extras, timeout=60)
                assert s2.id != s.id and s2.grid.occupancy[free[1], free[0]] and s2.owner != s.owner
                other.close()
                ctx.close()
            finally:
                browser.close()
    finally:
        a.stop()


def test_a_restore_racing_a_save_never_sets_the_workspace_aside(tmp_path, monkeypatch):
    """A load that read state.json just before a save committed a new map file (and deleted the
    old one) must read again, not call the workspace broken and set it aside."""
    import spraypath.studio.workspace as wsmod
    from spraypath.core.io import save_map

    ws = wsmod.Workspace(tmp_path)
    sid = session_id_from_secret(new_secret())
    d = tmp_path / sid
    d.mkdir()
    save_map(load_map("random:10:0.1:1"), d / "map-2abc.npz")  # the save's new map; map-1 is gone
    (d / "state.json").write_text(json.dumps({"map_file": "map-2abc.npz", "saved_at": 1e12}))
    real_loads = wsmod.json.loads
    seen = []

    def stale_first(text, *a, **k):  # the first read of state.json still saw the old manifest
        doc = real_loads(text, *a, **k)
        if not seen and isinstance(doc, dict) and "map_file" in doc:
            seen.append(1)
            return dict(doc, map_file="map-1abc.npz")
        return doc

    monkeypatch.setattr(wsmod.json, "loads", stale_first)
    saved = ws.load(sid)
    assert seen and saved is not None and saved.state.grid.shape == (10, 10)
    assert not [p for p in tmp_path.iterdir() if ".broken-" in p.name]
    # a map file that is really missing is still reported
    (d / "map-2abc.npz").unlink()
    with pytest.raises(wsmod.BadWorkspace, match="missing"):
        ws.load(sid)
