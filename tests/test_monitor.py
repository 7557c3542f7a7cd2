"""The monitor's data and server without a browser: a tick log in the page's compact form,
malformed logs, and the live event stream (resume, closed clients, the end record)."""

from __future__ import annotations

import http.client
import json
import threading
import time
from pathlib import Path
from typing import Any

import py_trees
import pytest
from py_trees.common import Status

from bt_assembly.cli import main
from bt_assembly.errors import ConfigError
from bt_assembly.monitor.model import STATUS_CODES, read_log
from bt_assembly.monitor.server import LiveMonitor
from bt_assembly.skills.ticklog import TickLogger

STRAIGHT = ["--set", "tilt_alpha_rad=0", "--set", "tilt_beta_rad=0", "--set",
            "start_offset_m=0", "--set", "detector_pos_err_m=0"]


def lines_of(path: Path) -> list[dict[str, Any]]:
    return [json.loads(x) for x in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def short_log(tmp_path_factory) -> tuple[Path, dict[str, Any]]:
    """A real 1 s episode's tick log (``run --log``) and its ``--json`` record."""
    path = tmp_path_factory.mktemp("log") / "run.jsonl"
    import contextlib
    import io

    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        main(["run", "--json", "--policy", "none", "--seed", "1", *STRAIGHT,
              "--set", "time_budget_s=1.0", "--log", str(path)])
    return path, json.loads(out.getvalue())


def decode(model: dict[str, Any]) -> tuple[list[dict[str, str]], list[dict[str, str]]]:
    """Per tick: {path: status name} (non-INVALID) and {path: feedback} from the compact
    ticks, rebuilt the way the page does (feedback from the changes)."""
    paths = [n["key"] for n in model["layout"]["nodes"]]
    names = {v: k for k, v in STATUS_CODES.items()}
    statuses, feedback, now = [], [], {}
    for c in model["ticks"]:
        statuses.append({p: names[ch] for p, ch in zip(paths, c["s"], strict=True) if ch != "-"})
        for i, msg in c["f"].items():
            if msg:
                now[paths[int(i)]] = msg
            else:
                now.pop(paths[int(i)], None)
        feedback.append(dict(now))
    return statuses, feedback


def test_log_becomes_compact_ticks_that_decode_to_the_log(short_log) -> None:
    path, record = short_log
    lines = lines_of(path)
    ticks = [x for x in lines if "tick" in x]
    model = read_log(path)
    assert len(model["ticks"]) == len(ticks) == record["policy_steps"]
    assert model["complete"] and not model["notes"]
    statuses, feedback = decode(model)
    assert statuses == [t["statuses"] for t in ticks]
    assert feedback == [t["feedback"] for t in ticks]
    assert [c["t"] for c in model["ticks"]] == [t["t"] for t in ticks]
    assert [c["v"] for c in model["ticks"]] == [t["values"] for t in ticks]
    v = model["ticks"][-1]["v"]
    assert len(v["wrench"]) == 6 and len(v["pose_err_mm"]) == 3 and len(v["rot_err_mrad"]) == 3
    # the footer carries the episode record (the --json keys)
    rec = model["record"]
    assert rec is not None
    for key in ("success", "sim_time_s", "policy_steps", "skills", "failure", "leaves"):
        assert rec[key] == record[key]
    # the skills (for the page's skill table): every node of type Skill, the record's among them
    nodes = model["layout"]["nodes"]
    header = lines[0]["header"]["tree"]

    def typed(n: dict[str, Any]) -> list[str]:
        own = [n["path"]] if n["type"] == "Skill" else []
        return own + [p for c in n["children"] for p in typed(c)]

    assert [nodes[i]["key"] for i in model["skills"]] == typed(header)
    assert {s["name"] for s in record["skills"]} <= {nodes[i]["label"] for i in model["skills"]}
    # sending only feedback changes keeps the page's ticks well below the log's (measured
    # 0.29 on this 39-tick log; the tree and its layout are sent once, whatever the length)
    assert len(json.dumps(model["ticks"])) < 0.4 * sum(len(json.dumps(t)) for t in ticks)


def _write(tmp_path: Path, lines: list[str], name: str = "bad.jsonl") -> Path:
    p = tmp_path / name
    p.write_text("".join(x + "\n" for x in lines))
    return p


def _header(tree: dict[str, Any]) -> str:
    return json.dumps({"header": {"format": 1, "tree": tree, "meta": {}}})


TREE = {"name": "Root", "type": "Sequence", "kind": "sequence_with_memory", "path": "Root",
        "children": [{"name": "A", "type": "Success", "kind": "behaviour", "path": "Root/A",
                      "children": []}]}


@pytest.mark.parametrize("body,line,reason", [
    (["{not json"], 2, "not a JSON line"),
    (['{"tick": 1, "status": "RUNNING", "statuses": {"Root/B": "RUNNING"}}'], 2,
     "statuses: unknown node path 'Root/B'"),
    (['{"tick": 1, "status": "RUNNING", "statuses": {"Root/A": "GREEN"}}'], 2,
     "unknown status 'GREEN'"),
    (['{"tick": 1, "status": "RUNNING", "statuses": [1]}'], 2, "statuses: expected a mapping"),
    (['{"tick": 1, "t": "x", "status": "RUNNING", "statuses": {}}'], 2, "t: expected a number"),
    (['{"foo": 1}'], 2, "expected a header, tick or footer line"),
])
def test_malformed_logs_name_file_line_and_field(tmp_path, body, line, reason) -> None:
    p = _write(tmp_path, [_header(TREE), *body])
    with pytest.raises(ConfigError) as info:
        read_log(p)
    assert info.value.line == line and reason in str(info.value)
    assert str(info.value).startswith(f"{p}:{line}: ")


def test_not_a_tick_log_and_view_cli(tmp_path, capsys) -> None:
    p = _write(tmp_path, ['{"tick": 1, "status": "RUNNING", "statuses": {}}'])
    with pytest.raises(ConfigError, match="tick before the header"):
        read_log(p)
    empty = _write(tmp_path, [], "empty.jsonl")
    with pytest.raises(ConfigError, match="no header line"):
        read_log(empty)
    page = tmp_path / "page.html"
    assert main(["view", str(p), "-o", str(page)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{p}:1: tick before the header" in err
    text = page.read_text()  # the page shows the same message instead of staying blank
    assert "tick before the header" in text and '"error"' in text
    assert main(["view", str(tmp_path / "missing.jsonl"), "-o", str(page)]) == 2
    assert "file not found" in capsys.readouterr().err


def test_cut_off_log_loads_with_a_note(tmp_path) -> None:
    tick = {"tick": 1, "t": 0.025, "status": "RUNNING", "statuses": {"Root": "RUNNING"},
            "feedback": {}, "values": {}}
    p = tmp_path / "cut.jsonl"
    p.write_text(_header(TREE) + "\n" + json.dumps(tick) + "\n" + '{"tick": 2, "t"')
    model = read_log(p)
    assert len(model["ticks"]) == 1 and not model["complete"]
    assert "mid-line at line 3" in model["notes"][0]


def test_inline_data_cannot_close_the_script_element(tmp_path) -> None:
    from bt_assembly.monitor.page import build_page

    tick = {"tick": 1, "t": 0.0, "status": "RUNNING", "statuses": {"Root": "RUNNING"},
            "feedback": {"Root/A": "</script><b>x</b>"}, "values": {}}
    p = _write(tmp_path, [_header(TREE), json.dumps(tick)])
    page = build_page(read_log(p))
    assert page.count("</script>") == 2  # the data's own "</" is escaped
    data = page.split('type="application/json">', 1)[1].split("</script>", 1)[0]
    assert json.loads(data)["ticks"][0]["f"] == {"1": "</script><b>x</b>"}


# -- live ---------------------------------------------------------------------------------
class Counter(py_trees.behaviour.Behaviour):
    """RUNNING with a feedback message that counts its ticks; SUCCESS after ``n``."""

    def __init__(self, name: str, n: int) -> None:
        super().__init__(name)
        self.n, self.k = n, 0

    def update(self) -> Status:
        self.k += 1
        self.feedback_message = f"tick {self.k} of {self.n}"
        return Status.SUCCESS if self.k >= self.n else Status.RUNNING


def scripted_tree(n: int = 50) -> py_trees.behaviour.Behaviour:
    root = py_trees.composites.Sequence("Root", memory=True, children=[
        py_trees.behaviours.Success("First"), Counter("Count", n)])
    root.setup_with_descendants()
    return root


class SSEClient:
    """Reads ``/events`` on a thread; ``events`` collects (event, id, data) and ``ticks``
    the ticks of the message events (each a JSON list), with the index each had."""

    def __init__(self, url: str, last_id: int | None = None) -> None:
        host, port = url.split("//")[1].strip("/").split(":")
        self.conn = http.client.HTTPConnection(host, int(port), timeout=10)
        headers = {} if last_id is None else {"Last-Event-ID": str(last_id)}
        self.conn.request("GET", "/events", headers=headers)
        self.resp = self.conn.getresponse()
        assert self.resp.status == 200
        assert self.resp.getheader("Content-Type").startswith("text/event-stream")
        self.events: list[tuple[str, int | None, str]] = []
        self.ticks: list[tuple[int, dict[str, Any]]] = []
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        ev, eid, data = "message", None, None
        try:
            for raw in self.resp:
                line = raw.decode().rstrip("\n")
                if not line:
                    if data is not None:
                        self.events.append((ev, eid, data))
                        if ev == "message":
                            got = json.loads(data)
                            assert isinstance(got, list) and got and eid is not None
                            first = eid - len(got) + 1
                            self.ticks.extend((first + j, t) for j, t in enumerate(got))
                    ev, eid, data = "message", None, None
                elif line.startswith("id: "):
                    eid = int(line[4:])
                elif line.startswith("event: "):
                    ev = line[7:]
                elif line.startswith("data: "):
                    data = line[6:]
        except (OSError, ValueError):
            return

    def wait(self, n: int, timeout: float = 10.0) -> None:
        """Until ``n`` ticks arrived."""
        t0 = time.monotonic()
        while len(self.ticks) < n and time.monotonic() - t0 < timeout:
            time.sleep(0.01)
        assert len(self.ticks) >= n, self.ticks[-3:]

    def wait_end(self, timeout: float = 10.0) -> str:
        t0 = time.monotonic()
        while not (self.events and self.events[-1][0] == "end") \
                and time.monotonic() - t0 < timeout:
            time.sleep(0.01)
        assert self.events and self.events[-1][0] == "end"
        return self.events[-1][2]

    def close(self) -> None:
        self.conn.sock.close() if self.conn.sock else None


def test_live_stream_resumes_survives_closed_clients_and_ends_with_the_record() -> None:
    root = scripted_tree()
    # raw values on the episode's thread, formatted by the stream (as run --monitor does)
    mon = LiveMonitor(root, port=0, values=lambda: (1, 2, 3),
                      format_values=lambda raw: {"wrench": [*raw, 0, 0, 0]}).start()
    try:
        conn = http.client.HTTPConnection("127.0.0.1", int(mon.url.rsplit(":", 1)[1].strip("/")))
        conn.request("GET", "/")
        page = conn.getresponse().read().decode()
        assert '"live":true' in page and "EventSource" in page
        a = SSEClient(mon.url)
        assert mon.wait_for_viewer(5)
        for _ in range(5):
            root.tick_once()
            mon.publish(0.1)
        a.wait(5)
        assert [(i, t["k"]) for i, t in a.ticks] == [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)]
        last = a.ticks[-1][1]
        assert last["s"] == "RSR" and last["f"] == {"2": "tick 5 of 50"}
        assert last["v"]["wrench"] == [1, 2, 3, 0, 0, 0] and last["t"] == 0.1
        a.close()  # the browser goes away mid-run: publishing goes on
        for _ in range(20):
            root.tick_once()
            mon.publish(0.2)
        assert not mon.failed
        b = SSEClient(mon.url, last_id=2)  # a reconnect gets what it missed, from index 3
        b.wait(22)
        assert [i for i, _ in b.ticks] == list(range(3, 25))
        late = SSEClient(mon.url)  # a page opened late gets every tick
        late.wait(25)
        mon.finish({"success": True, "policy_steps": 25})
        assert json.loads(late.wait_end()) == {"success": True, "policy_steps": 25}
        assert json.loads(b.wait_end())["policy_steps"] == 25
        assert [t["k"] for _, t in late.ticks] == list(range(1, 26))
    finally:
        mon.close()
    assert mon.server.viewers == 0


def test_live_snapshot_equals_the_encoded_tick_log_record() -> None:
    from bt_assembly.monitor.model import Encoder
    from bt_assembly.skills.ticklog import jsonable, node_paths, tick_record, tree_structure

    root = scripted_tree(4)
    mon = LiveMonitor(root, port=0, values=lambda: {"x": float("nan"), "n": 2})
    enc = Encoder(tree_structure(root))
    paths = node_paths(root)
    try:
        for k in range(1, 7):
            root.tick_once()
            if k == 5:
                root.children[1].feedback_message = ""  # a cleared message
            rec = tick_record(paths, root, k, 0.025 * k, {"x": float("nan"), "n": 2})
            assert jsonable(mon.snapshot(0.025 * k)) == enc.encode(rec), f"tick {k}"
    finally:
        mon.close()


def test_run_log_footer_has_the_record_and_replay_still_reads_it(short_log, capsys) -> None:
    path, record = short_log
    footer = lines_of(path)[-1]["footer"]
    assert footer["ticks"] == record["policy_steps"]
    assert footer["record"]["success"] == record["success"]
    assert footer["record"]["skills"] == record["skills"]
    assert main(["replay", str(path)]) == 0
    assert f"--- end: {record['policy_steps']} ticks" in capsys.readouterr().out


def test_ticklogger_close_without_record_keeps_the_old_footer(tmp_path) -> None:
    root = scripted_tree(2)
    with TickLogger(tmp_path / "x.jsonl", root) as log:
        root.tick_once()
        log.log(0.0)
    assert lines_of(tmp_path / "x.jsonl")[-1] == {"footer": {"ticks": 1, "status": "RUNNING"}}


def test_view_serves_the_page_and_a_dropped_connection_prints_no_traceback(short_log) -> None:
    import socket
    import struct
    import subprocess
    import sys

    path, _ = short_log
    proc = subprocess.Popen([sys.executable, "-m", "bt_assembly.cli", "view", str(path),
                             "--port", "0"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith(f"serving {path} at http://127.0.0.1:"), line
        url = line.split(" at ", 1)[1].split()[0]
        host, port = url.split("//")[1].strip("/").split(":")
        conn = http.client.HTTPConnection(host, int(port), timeout=10)
        conn.request("GET", "/")
        resp = conn.getresponse()
        body = resp.read().decode()
        assert resp.status == 200 and "bt-data" in body and '"live":false' in body
        conn.request("GET", "/events")  # no event stream for a finished log
        resp = conn.getresponse()
        resp.read()
        assert resp.status == 404
        s = socket.create_connection((host, int(port)))  # a client that resets mid-request
        s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        s.send(b"GET / HTTP/1.1\r\n")
        s.close()
        conn.request("GET", "/")
        assert conn.getresponse().status == 200  # still serving
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert "Traceback" not in err, err


def test_run_monitor_on_a_taken_port_is_a_one_line_error(capsys) -> None:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["run", "--policy", "none", "--monitor", "--port", str(port),
                     "--set", "time_budget_s=0.5"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"--port: cannot listen on 127.0.0.1:{port}" in err and "--port, or 0" in err
