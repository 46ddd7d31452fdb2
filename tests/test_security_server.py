"""The studio server under hostile tabs: each test reproduces one attack on the viser server the
studio runs (share tunnel, form-dirty relay, upload memory and disk, oversized and expanding
messages, floods) or one fault of its process (autosave errors, SIGTERM, bare TCP connects, two
servers on one workspace), and checks it now fails safe.

Every probe talks to 127.0.0.1 only; every loop is bounded in count and every wait has a deadline.
"""

from __future__ import annotations

import logging
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path
from types import SimpleNamespace

import msgspec
import pytest

from spraypath.core.io import load_map
from spraypath.studio.app import StudioApp
from spraypath.studio.guard import MAX_MESSAGE_BYTES, RateLimited, UploadBudget, UploadLimits
from spraypath.studio.mapfiles import UploadCollector
from spraypath.studio.session import MapState, Session, default_endpoints
from spraypath.studio.testing import FakeClient, wait_for
from spraypath.studio.workspace import Workspace, WorkspaceInUse

REPO = Path(__file__).resolve().parents[1]
MiB = 2**20


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    ws = tmp_path_factory.mktemp("ws")
    a = StudioApp("random:30x24:0.1:5", port=0, workspace=ws, verbose=False, session_lookup_timeout_s=2.0,
                  plan_on_connect=False, max_upload_bytes=4 * MiB)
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


def send_raw(client: FakeClient, payload) -> None:
    """Send one websocket frame as is (bytes: binary frame, str: text frame)."""
    client.ws.send(payload)


def refused_sentinel(client: FakeClient, session: Session, notes: list) -> None:
    """Send a GUI value the server refuses and wait for its notice: every message the tab sent
    before it has been handled by then (viser handles one connection's messages in order)."""
    n = len(notes)
    client.send_gui(session.extras["panels"]["map"].width._impl.uuid, {"value": 10**9})
    wait_for(lambda: len(notes) > n, timeout=30)


def movingai(width: int, height: int) -> bytes:
    rows = "\n".join("." * width for _ in range(height))
    return f"type octile\nheight {height}\nwidth {width}\nmap\n{rows}\n".encode()


def padded_zip(map_bytes: bytes, pad: int) -> bytes:
    """A zip of a small .map and ``pad`` incompressible bytes the studio skips (a .txt)."""
    import io
    import zipfile

    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as z:
        z.writestr("small.map", map_bytes)
        z.writestr("padding.txt", os.urandom(pad))
    return buf.getvalue()


def _children(pid: int) -> set[int]:
    out = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if int((d / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    out.add(int(d.name))
            except (OSError, IndexError, ValueError):
                continue
    return out


# ---------------------------------------------------------------------------------------------- 1
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_share_url_request_from_a_tab_starts_no_tunnel_process_or_thread(app, monkeypatch):
    from viser import _messages

    made = []

    class NoTunnel:  # stands in for viser's tunnel: records, never touches the network
        def __init__(self, *a, **k):
            made.append(a)

        def get_status(self):
            return "failed"

        def on_connect(self, cb):
            pass

        def on_disconnect(self, cb):
            pass

        def get_url(self):
            return None

        def close(self):
            pass

    monkeypatch.setattr("viser._viser.ViserTunnel", NoTunnel)
    ws = app.server._websock_server
    assert _messages.ShareUrlRequest not in ws._incoming_handlers
    c, s = connect(app)
    try:
        notes = notes_of(s)
        refused_sentinel(c, s, notes)
        wait_for(lambda: not any(t.name.startswith("autosave-") for t in threading.enumerate()), timeout=30)
        threads = {t.ident for t in threading.enumerate()}
        children = _children(os.getpid())
        key = "unexpected ShareUrlRequest"
        before = app.message_guard.dropped[key]
        for _ in range(5):
            c._send(_messages.ShareUrlRequest())
            c._send(_messages.ShareUrlDisconnect())
        wait_for(lambda: app.message_guard.dropped[key] >= before + 5)
        refused_sentinel(c, s, notes)
        time.sleep(0.3)  # grace for anything the requests might have started in a thread pool
        assert not made and app.server._share_tunnel is None
        assert _children(os.getpid()) <= children
        new = [t for t in threading.enumerate() if t.ident not in threads and not t.name.startswith("autosave-")]
        assert not new, [t.name for t in new]
        assert app.server.request_share_url() is None and not made  # off for the server's own callers too
    finally:
        c.close()


# ---------------------------------------------------------------------------------------------- 2
def test_form_dirty_messages_for_unknown_forms_are_dropped_not_relayed_or_kept(app):
    from viser import _messages

    buf = app.server._websock_server._broadcast_buffer

    def dirty_kept():
        with buf.buffer_lock:
            return [m for m in buf.message_from_id.values() if isinstance(m, _messages.GuiFormDirtyMessage)]

    a, sa = connect(app)
    b, sb = connect(app)
    try:
        notes = notes_of(sa)
        own_form = sa.gui.add_form("A's own form")  # a form of tab A only (client scope)
        mark = b.mark()
        for _ in range(2000):
            a._send(_messages.GuiFormDirtyMessage(uuid=uuid.uuid4().hex))
        b._send(_messages.GuiFormDirtyMessage(uuid=own_form._impl.uuid))  # B naming A's form
        refused_sentinel(a, sa, notes)
        b.wait_quiet(0.3)
        assert "GuiFormDirtyMessage" not in b.types_since(mark)
        assert "GuiFormDirtyMessage" not in a.types_since(0)
        assert not dirty_kept()
        late, _ = connect(app)  # a new tab gets none of them replayed
        try:
            assert "GuiFormDirtyMessage" not in late.types_since(0)
        finally:
            late.close()
        # a form of the server's GUI: relayed to the other tab as viser does, kept once, not per message
        form = app.server.gui.add_form("Shared form")
        try:
            b.wait_quiet(0.3)
            mark = b.mark()
            for _ in range(50):
                a._send(_messages.GuiFormDirtyMessage(uuid=form._impl.uuid))
            wait_for(lambda: "GuiFormDirtyMessage" in b.types_since(mark), timeout=30)
            assert len(dirty_kept()) == 1
        finally:
            form.remove()
    finally:
        a.close()
        b.close()


# ---------------------------------------------------------------------------------------------- 3
def test_unfinished_uploads_share_one_memory_budget_across_tabs(app):
    budget = app.upload_budget
    assert budget.limits.memory_per_tab_bytes == 4 * MiB and budget.limits.memory_total_bytes == 8 * MiB
    wait_for(lambda: budget.held("memory") == 0, timeout=30)
    tabs = [connect(app) for _ in range(3)]
    (a, sa), (b, sb), (c, sc) = tabs
    try:
        notes = {id(s): notes_of(s) for _, s in tabs}

        def uid(s):
            return s.extras["panels"]["map"].upload._impl.uuid

        def states(s):
            return s.client.gui._current_file_upload_states

        def refused(client, s, size):
            n = len(notes[id(s)])
            tid = client.start_upload(uid(s), "x.map", size_bytes=size, part_count=size // (512 * 1024) + 1)
            wait_for(lambda: len(notes[id(s)]) > n)
            assert tid not in states(s)
            return notes[id(s)][-1]

        ta = a.start_upload(uid(sa), "a.map", size_bytes=3 * MiB, part_count=6)
        tb = b.start_upload(uid(sb), "b.map", size_bytes=3 * MiB, part_count=6)
        wait_for(lambda: ta in states(sa) and tb in states(sb))
        assert budget.held("memory") == 6 * MiB
        title, body, level = refused(c, sc, 3 * MiB)  # 9 MiB would be over the 8 MiB of all tabs
        assert title.startswith("Upload refused") and "for all tabs" in body and level == "error"
        title, body, _ = refused(a, sa, 2 * MiB)  # 5 MiB would be over the tab's 4 MiB
        assert "this tab already has 3.0 MiB" in body
        assert budget.held("memory") == 6 * MiB
        # the stalled upload is reaped (driven with a later clock) and its bytes come back
        assert sa.extras["upload_gate"].reap(time.monotonic() + app.upload_timeout_s + 1) == 1
        assert budget.held("memory") == 3 * MiB
        b.close()  # a closed tab gives its bytes back
        wait_for(lambda: budget.held("memory") == 0)
        # a real upload (512 KiB parts, as the browser sends them) goes through and gives back its
        # bytes once the Map panel has read it; the finished file does not stay in memory
        n = len(notes[id(sc)])
        big = padded_zip(movingai(40, 30), 700_000)
        assert len(big) > 512 * 1024
        c.upload(uid(sc), "ok.zip", big)
        wait_for(lambda: any(t == "Map uploaded" for t, _, _ in notes[id(sc)][n:]), timeout=60)
        wait_for(lambda: budget.held("memory") == 0)
        assert sc.grid.shape == (30, 40) and sc.extras["panels"]["map"].upload.value.content == b""
    finally:
        for client, _ in tabs:
            client.close()
    wait_for(lambda: budget.held("memory") == 0 and budget.held("disk") == 0, timeout=30)


def _pgm(w: int = 4, h: int = 3) -> bytes:
    return f"P5 {w} {h} 255\n".encode() + b"\xff" * (w * h)


def _yaml(image: str, pad: int) -> bytes:
    return (f"image: {image}\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\noccupied_thresh: 0.65\n"
            f"free_thresh: 0.196\n# {'x' * pad}\n").encode()


def _files(d: Path) -> dict[str, int]:
    return {str(p.relative_to(d)): p.stat().st_size for p in d.rglob("*") if p.is_file()}


def test_rejected_uploads_leave_no_file_and_kept_files_fit_a_disk_budget(app):
    from spraypath.core.io import MapFormatError

    # in a studio: rejected uploads' files are gone at once, and nothing stays counted
    c, s = connect(app)
    try:
        notes = notes_of(s)
        (collector,) = [fn.__self__ for fn in s.extras["cleanup"] if isinstance(getattr(fn, "__self__", None), UploadCollector)]
        account = s.extras["upload_account"]
        up = s.extras["panels"]["map"].upload._impl.uuid
        for i in range(5):
            n = len(notes)
            c.upload(up, f"bad{i}.png", b"\x89PNG not really" + os.urandom(600_000))
            wait_for(lambda: len(notes) > n)
            assert notes[-1][0].startswith("Upload rejected")
            assert _files(collector._dir) == {} and account.held("disk") == 0
        wait_for(lambda: account.held("memory") == 0)
    finally:
        c.close()
    # the budget across tabs and per tab (two collectors standing for two tabs)
    budget = UploadBudget(UploadLimits(memory_total_bytes=MiB, memory_per_tab_bytes=MiB,
                                       disk_total_bytes=3000, disk_per_tab_bytes=2000))
    c1, c2 = UploadCollector(account=budget.account("1")), UploadCollector(account=budget.account("2"))
    try:
        assert c1.add("a.yaml", _yaml("a.pgm", 1400))[0] is None  # half a ROS pair: kept, waiting
        assert c2.add("b.yaml", _yaml("b.pgm", 1300))[0] is None
        assert budget.held("disk") == c1.kept_bytes + c2.kept_bytes > 2800
        with pytest.raises(MapFormatError, match="for all tabs"):  # over the 3000 bytes of all tabs
            c2.add("b.pgm", _pgm(20, 20))
        with pytest.raises(MapFormatError, match="per tab"):  # over the tab's 2000 bytes
            c1.add("other.yaml", _yaml("o.pgm", 700))
        assert set(_files(c1._dir)) == {"a.yaml"} and set(_files(c2._dir)) == {"b.yaml"}
        c1.close()  # the tab closes: its bytes come back
        assert budget.held("disk") == c2.kept_bytes
        grid, _ = c2.add("b.pgm", _pgm(20, 20))  # fits now; the pair loads
        assert grid is not None and grid.shape == (20, 20)
        # the image stays (a later YAML may name it), and so does the YAML while it is the last ROS
        # map loaded: the SLAM-grey switch re-reads it
        assert set(_files(c2._dir)) == {"b.pgm", "b.yaml"}
        with pytest.raises(MapFormatError):
            c2.add("c.png", b"not an image")
        assert set(_files(c2._dir)) == {"b.pgm", "b.yaml"}
        assert sum(_files(c2._dir).values()) == c2.kept_bytes == budget.held("disk")
    finally:
        c1.close()
        c2.close()
    assert budget.held("disk") == 0


# ---------------------------------------------------------------------------------------------- 4
def _gui_update_with_empty_arrays(component_uuid: str, n: int) -> bytes:
    """A GuiUpdateMessage whose value is ``n`` empty msgpack arrays (one byte each on the wire)."""
    head = msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": component_uuid})
    head = bytes([head[0] + 1]) + head[1:]  # one more field: "updates"
    return head + msgspec.msgpack.encode("updates") + b"\x81" + msgspec.msgpack.encode("value") + \
        b"\xdd" + n.to_bytes(4, "big") + b"\x90" * n


def test_huge_and_expanding_messages_are_refused_before_viser_decodes_them(app, monkeypatch):
    ws = app.server._websock_server
    cls = ws._message_class
    decoded = []
    real = cls.deserialize.__func__

    def counting(klass, raw):
        decoded.append((len(raw), bytes(raw[:80])))
        return real(klass, raw)

    monkeypatch.setattr(cls, "deserialize", classmethod(counting))
    assert MAX_MESSAGE_BYTES >= 2 * 512 * 1024 and MAX_MESSAGE_BYTES <= 8 * MiB  # room for viser's upload parts
    hostile, s_h = connect(app)
    other, s_o = connect(app)
    try:
        notes = notes_of(s_h)
        width = s_h.extras["panels"]["map"].width
        width_before = width.value
        dropped = sum(app.message_guard.dropped.values())
        # an expanding structure under the size cap: dropped, never decoded, the tab stays connected
        bomb = _gui_update_with_empty_arrays(width._impl.uuid, 3 * MiB)
        assert len(bomb) < MAX_MESSAGE_BYTES
        send_raw(hostile, bomb)
        # messages of types the server does not handle, not of a message's fields, not msgpack maps
        for payload in (
            msgspec.msgpack.encode({"type": "NotAMessage"}),
            msgspec.msgpack.encode({"type": "GuiMarkdownMessage", "uuid": "x", "container_uuid": "root", "props": {}}),
            msgspec.msgpack.encode({"type": "GuiUpdateMessage", "uuid": width._impl.uuid, "updates": {"value": 3},
                                    "evil": 1}),
            msgspec.msgpack.encode({"type": "GuiUpdateMessage"}),
            msgspec.msgpack.encode({f"k{i}": 0 for i in range(100_000)} | {"type": "GuiUpdateMessage"}),
            msgspec.msgpack.encode([[]] * 1000),
            b"\xc1 not msgpack",
            _gui_update_with_empty_arrays(width._impl.uuid, 0)[:-5] + b"\x91" * 60_000 + b"\x90",  # nested deeper than any decoder recurses
            "a text frame",
        ):
            send_raw(hostile, payload)
        refused_sentinel(hostile, s_h, notes)
        assert sum(app.message_guard.dropped.values()) - dropped == 10
        assert len(app.message_guard.dropped) < 20  # kinds of fault, not whatever the tab sent
        assert not [d for d in decoded if d[0] >= MiB or b"NotAMessage" in d[1] or b"evil" in d[1]
                    or b"GuiMarkdownMessage" in d[1]]
        assert width.value == width_before  # nothing reached the control
        # one message over the cap (20 MB of empty arrays): the connection is closed at the frame
        send_raw(hostile, _gui_update_with_empty_arrays(width._impl.uuid, 20_000_000))
        wait_for(lambda: hostile.ws.close_code is not None or not hostile._thread.is_alive(), timeout=30)
        hostile._thread.join(5)
        assert hostile.ws.close_code == 1009  # "message too big"
        assert not [d for d in decoded if d[0] >= MiB]
        # the other tab never noticed: its values still apply
        other_width = s_o.extras["panels"]["map"].width
        want = other_width.value + 1
        other.send_gui(other_width._impl.uuid, {"value": want})
        wait_for(lambda: other_width.value == want)
    finally:
        hostile.close()
        other.close()


# ---------------------------------------------------------------------------------------------- 5
def test_a_flood_of_plan_presses_runs_at_most_two_plans_and_the_last_plans_the_newest_state(app, monkeypatch):
    import spraypath.studio.plan_service as ps

    release = threading.Event()
    planned = []
    real = ps.run_plan

    def slow(req):  # a plan that runs until the flood is over
        planned.append(req.goal)
        release.wait(60)
        return real(req)

    monkeypatch.setattr(ps, "run_plan", slow)
    c, s = connect(app)
    try:
        s.auto_replan = False
        s.worker.process_threshold_cells = 10**9  # plan on the worker's thread: the patched run_plan is what runs
        gate = s.extras["plan_gate"]
        button = s.extras["toolbar"]["actions"]._impl.uuid
        for _ in range(1000):
            c.send_gui(button, {"value": "Plan"})
        wait_for(lambda: gate.presses == 1000, timeout=60)
        assert len(planned) == 1 and s.worker.busy  # the first press runs; the others wait in one slot
        old_goal = s.goal
        for goal in ((x, y) for y in range(s.grid.height) for x in range(s.grid.width)):
            if goal not in (s.start, old_goal) and s.grid.is_free(goal) and s.set_goal(goal):
                break
        assert s.goal == goal != old_goal
        release.set()
        wait_for(lambda: gate.runs == 2 and not s.worker.busy, timeout=60)
        time.sleep(0.3)  # nothing else follows
        assert len(planned) == 2 and gate.runs == 2 and gate.presses - gate.coalesced == 2
        assert planned[1] == goal and s.plan is not None and s.plan.goal == goal
    finally:
        release.set()
        c.close()


def test_cancel_also_drops_a_queued_plan_press(app, monkeypatch):
    import spraypath.studio.plan_service as ps

    release = threading.Event()
    planned = []
    real = ps.run_plan

    def slow(req):
        planned.append(req.goal)
        release.wait(60)
        return real(req)

    monkeypatch.setattr(ps, "run_plan", slow)
    c, s = connect(app)
    try:
        s.auto_replan = False
        s.worker.process_threshold_cells = 10**9  # plan on the worker's thread: the patched run_plan is what runs
        gate = s.extras["plan_gate"]
        button = s.extras["toolbar"]["actions"]._impl.uuid
        for _ in range(3):
            c.send_gui(button, {"value": "Plan"})
        wait_for(lambda: gate.presses == 3 and planned)
        c.send_gui(button, {"value": "Cancel"})
        wait_for(lambda: not s.worker.busy, timeout=30)
        release.set()
        time.sleep(0.5)  # a queued run would have started by now
        assert len(planned) == 1 and gate.runs == 1 and not s.worker.busy
    finally:
        release.set()
        c.close()


def _more(line: str) -> int:
    m = re.search(r"\(and (\d+) more", line)
    return int(m.group(1)) if m else 0


def test_ten_thousand_refused_values_write_a_handful_of_log_lines(app, capsys):
    c, s = connect(app)
    try:
        notes = notes_of(s)
        logs, tells = s.extras["rate_limits"]
        width = s.extras["panels"]["map"].width
        width_before = width.value
        capsys.readouterr()
        t0 = time.monotonic()
        for i in range(10_000):
            c.send_gui(width._impl.uuid, {"value": 5000 + i})
        wait_for(lambda: logs.seen == 10_000, timeout=60)
        wait_for(lambda: logs.pending == 0 and tells.pending == 0, timeout=30)  # the reaper reports the rest
        seconds = time.monotonic() - t0
        lines = [ln for ln in capsys.readouterr().err.splitlines() if "refused a GUI value" in ln]
        assert 1 <= len(lines) <= 2 + seconds  # one line a second at most
        assert sum(1 + _more(ln) for ln in lines) == 10_000  # every refusal is counted in some line
        refused = [n for n in notes if n[0] == "Value refused"]
        assert len(refused) <= 20 + 2 + seconds  # a burst of notices, then one a second
        assert sum(1 + _more(b) for _, b, _ in refused) == 10_000
        assert width.value == width_before
    finally:
        c.close()


def test_rate_limited_counts_every_event_and_holds_the_rest():
    t = [0.0]
    out = []
    r = RateLimited(lambda ev, more: out.append((ev, more)), per_s=1.0, burst=2, clock=lambda: t[0])
    for i in range(100):
        r(i)
    assert out == [(0, 0), (1, 0)] and r.pending == 98
    assert not r.flush()  # no token yet
    t[0] = 1.0
    assert r.flush() and out[-1] == (99, 97) and r.pending == 0
    t[0] = 1.5
    r("a")
    t[0] = 2.6
    r("b")
    assert out[-1] == ("b", 1)
    assert sum(1 + m for _, m in out) == r.seen == 102


# ---------------------------------------------------------------------------------------------- 6
def _session(grid_spec="random:20:0.1:3"):
    g = load_map(grid_spec)
    st, gl = default_endpoints(g)
    return Session(MapState(g, st, gl))


def test_a_failed_autosave_tells_the_tab_no_server_path(tmp_path):
    ws = Workspace(tmp_path)
    s = _session()
    (tmp_path / s.id).write_text("a file where the session folder should be")
    notes = notes_of(s)
    ws.save(s)
    wait_for(lambda: notes, timeout=30)
    title, body, level = notes[-1]
    assert title == "Autosave failed" and level == "error"
    assert str(tmp_path) not in body and not re.search(r"/[A-Za-z]", body), body
    assert s.id in body and "workspace folder" in body
    assert str(tmp_path) in ws.errors[-1]  # the server's own log keeps the full path


@pytest.mark.slow
def test_sigterm_exits_non_zero_with_one_line_when_the_final_save_fails(tmp_path):
    env = dict(os.environ, SPRAYPATH_STUDIO_INITIAL_PLAN="0", PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "spraypath.studio", "studio", "random:20:0.1:1", "--port", "0", "--workspace", str(tmp_path)],
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("spraypath studio: http://127.0.0.1:"), line + proc.stderr.read()
        port = int(line.split(":")[-1].strip().split("/")[0].split()[0])
        c = FakeClient(port, storage={})
        try:
            d = wait_for(lambda: next((p for p in tmp_path.iterdir() if p.is_dir() and (p / "state.json").is_file()), None))
            for f in d.iterdir():
                f.unlink()
            d.rmdir()
            d.write_text("the session folder is gone: every later save of it fails")
            proc.send_signal(signal.SIGTERM)
            assert proc.wait(60) == 1
        finally:
            c.close()
    finally:
        if proc.poll() is None:
            proc.kill()
    err = proc.stderr.read()
    assert "Traceback" not in err
    failed = [ln for ln in err.splitlines() if "final save failed" in ln]
    assert len(failed) == 1 and failed[0].startswith("spraypath studio: error: the final save failed: "), err


def test_a_bare_tcp_connect_logs_one_debug_line_not_a_traceback(app, caplog):
    caplog.set_level(logging.DEBUG, logger="spraypath.studio.websocket")
    quiet = [r for r in caplog.records if r.name == "spraypath.studio.websocket"]
    for _ in range(3):
        socket.create_connection(("127.0.0.1", app.port), timeout=5).close()
    with socket.create_connection(("127.0.0.1", app.port), timeout=5) as sk:
        sk.sendall(b"NOT HTTP AT ALL\r\n\r\n")
        sk.settimeout(5)
        try:
            sk.recv(100)
        except OSError:
            pass

    def debug_lines():
        return [r for r in caplog.records if r.name == "spraypath.studio.websocket"][len(quiet):]

    wait_for(lambda: len(debug_lines()) >= 4, timeout=30)
    assert all(r.levelno == logging.DEBUG and not r.exc_info for r in debug_lines())
    noisy = [r for r in caplog.records if r.name.startswith("websockets") and (r.levelno >= logging.WARNING or r.exc_info)]
    assert not noisy, [r.getMessage() for r in noisy]
    # the server still serves
    c, _ = connect(app)
    c.close()


def test_a_second_studio_on_the_same_workspace_fails_at_start_in_one_line(tmp_path, capsys, monkeypatch):
    from spraypath.studio.cli import main
    from spraypath.studio.commands import studio as cmd

    # were the second server to start, it would stop at once (as on Ctrl+C) instead of serving for ever
    monkeypatch.setattr(cmd, "_warm_in_background", lambda: None)
    monkeypatch.setattr(cmd, "time", SimpleNamespace(sleep=lambda s: (_ for _ in ()).throw(KeyboardInterrupt())))
    a = StudioApp("random:10:0.1:1", port=0, workspace=tmp_path, verbose=False, plan_on_connect=False)
    try:
        capsys.readouterr()
        assert main(["studio", "random:10:0.1:1", "--port", "0", "--workspace", str(tmp_path)]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("spraypath studio: error: the workspace folder ") and "\n" not in err, err
        assert str(tmp_path) in err and "in use by another spraypath studio" in err and f"pid {os.getpid()}" in err
        with pytest.raises(WorkspaceInUse):
            StudioApp("random:10:0.1:1", port=0, workspace=tmp_path, verbose=False, plan_on_connect=False)
        assert not [d for d in tmp_path.iterdir() if d.name.startswith(".") and d.name != ".studio.lock"]
    finally:
        assert a.stop()
    b = StudioApp("random:10:0.1:1", port=0, workspace=tmp_path, verbose=False, plan_on_connect=False)  # released
    assert b.stop()
