"""Scale-out: the local worker pool and Ray tasks give the in-process records, bit for bit,
and a worker process killed mid-episode loses no episode and counts none twice.

Ray runs on a local instance of 2 CPUs started once for this module and shut down after.
Nothing here compares with fixed numbers: the records of one backend are checked against
another's on the same seeds.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from bt_assembly.suites import backends
from bt_assembly.suites.controllers import parse_controllers
from bt_assembly.suites.episode import run_episode
from bt_assembly.suites.evaluate import build_tasks, precheck
from bt_assembly.suites.suite import load_suite

SUITE = """\
suite: scale
episodes: 3
seeds: {base: 700}
conditions: {time_budget_s: 8.0}
scenarios:
  paper:
    description: the paper's conditions, a short budget
"""


@pytest.fixture(scope="module")
def ray_local():
    import signal

    import ray

    # ray.init installs its own SIGTERM handler in this process; later tests in the same
    # worker process (a training run's SIGTERM stop) expect the one from before
    sigterm = signal.getsignal(signal.SIGTERM)
    # address="local": a new instance even when another process on this machine runs one
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             object_store_memory=150 * 1024 * 1024)
    yield ray
    ray.shutdown()
    signal.signal(signal.SIGTERM, sigterm)


@pytest.fixture
def suite_file(tmp_path: Path) -> Path:
    path = tmp_path / "scale.yaml"
    path.write_text(SUITE)
    return path


def _tasks(suite_file: Path, controllers: list[str], episodes: int) -> list[Any]:
    suite = load_suite(suite_file)
    ctrls = parse_controllers(controllers)
    specs = precheck(suite, ctrls)
    tasks, skipped = build_tasks(suite, list(suite.scenarios), [c.name for c in ctrls], specs,
                                 episodes, ci=False)
    assert not skipped
    return tasks


def _strip(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in records]


def _descendants(root: int) -> dict[int, str]:
    """pid -> command line of every live process below ``root`` (Linux /proc)."""
    parents: dict[int, int] = {}
    cmd: dict[int, str] = {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as fh:
                stat = fh.read()
            with open(f"/proc/{name}/cmdline", "rb") as fh:
                line = fh.read().replace(b"\0", b" ").decode(errors="replace").strip()
        except OSError:
            continue
        parents[int(name)] = int(stat.rsplit(")", 1)[1].split()[1])
        cmd[int(name)] = line
    out = {}
    for pid in cmd:
        p = pid
        while p in parents and p != root and p > 1:
            p = parents[p]
        if p == root and pid != root:
            out[pid] = cmd[pid]
    return out


def test_eval_ray_report_is_the_workers_2_report(ray_local, suite_file: Path,
                                                  tmp_path: Path) -> None:
    """`eval --ray` writes the same report.json as `eval --workers 2` (and one worker)."""
    from bt_assembly.suites.cli import main

    outs = {}
    for name, flags in (("pool", ["--workers", "2"]), ("ray", ["--ray"]),
                        ("one", ["--workers", "1"])):
        out = tmp_path / name
        rc = main(["--suite", str(suite_file), "--controllers", "nominal,residual",
                   "--out", str(out), "--quiet", "--no-plots", *flags])
        assert rc in (0, 1)  # no expectations: exit 0 unless the run itself failed
        outs[name] = (out / "report.json").read_bytes()
    rep = json.loads(outs["ray"])
    eps = [e for sc in rep["scenarios"] for row in sc["results"].values()
           for e in row["per_episode"]]
    assert len(eps) == 6 and not any(e["failure"] and "crash" in e["failure"] for e in eps)
    assert outs["ray"] == outs["pool"] == outs["one"]


def test_ray_retries_an_episode_whose_worker_is_killed(ray_local, suite_file: Path) -> None:
    tasks = _tasks(suite_file, ["nominal"], 3)
    expected = _strip([run_episode(t) for t in tasks])
    served: dict[int, int] = {}
    got: list[dict[str, Any]] = []
    seen: list[int] = []

    def run() -> None:
        got.extend(backends.run_ray(tasks, on_result=lambda i, r: seen.append(i),
                                    served_by=served))

    th = threading.Thread(target=run)
    th.start()
    killed = None
    deadline = time.monotonic() + 60
    while killed is None and time.monotonic() < deadline and th.is_alive():
        for pid, cmd in _descendants(os.getpid()).items():
            if cmd.startswith("ray::run_indexed"):  # a worker running an episode right now
                os.kill(pid, signal.SIGKILL)
                killed = pid
                break
        time.sleep(0.02)
    th.join(timeout=120)
    assert killed is not None, "no Ray worker was seen running an episode"
    assert not th.is_alive()
    assert sorted(seen) == list(range(len(tasks)))  # each episode reported exactly once
    assert killed not in served.values()  # the killed worker's episode came from a retry
    assert _strip(got) == expected


def test_sweep_on_ray_matches_the_local_pool(ray_local, suite_file: Path) -> None:
    from bt_assembly.suites.sweep import parse_grid, sweep

    suite = load_suite(suite_file)
    axes = parse_grid(["tilt_alpha_rad=0.05:0.15:2"])
    ctrls = parse_controllers(["nominal"])
    local = sweep(suite, axes, controllers=ctrls, episodes=2, workers=2).report
    on_ray = sweep(suite, axes, controllers=ctrls, episodes=2, ray="local").report
    assert len(local["cells"]) == 2
    assert on_ray == local


def test_local_pool_resubmits_after_a_worker_dies(suite_file: Path) -> None:
    tasks = _tasks(suite_file, ["nominal"], 3)
    expected = _strip([run_episode(t) for t in tasks])
    seen: list[int] = []
    with backends.LocalPool(2, warm_tasks=tasks) as pool:
        got: list[dict[str, Any]] = []
        th = threading.Thread(target=lambda: got.extend(
            pool.run(tasks, on_result=lambda i, r: seen.append(i))))
        th.start()
        killed = None
        deadline = time.monotonic() + 60
        while killed is None and time.monotonic() < deadline:
            pids = pool.pids()
            if pids:
                time.sleep(0.2)
                os.kill(pids[0], signal.SIGKILL)
                killed = pids[0]
            time.sleep(0.02)
        th.join(timeout=120)
        assert killed is not None and not th.is_alive()
        assert sorted(seen) == list(range(len(tasks)))  # each episode reported exactly once
        assert pool.restarts == 1
        assert killed not in pool.served_by.values()
    assert _strip(got) == expected


def test_ray_missing_is_a_one_line_error(monkeypatch: pytest.MonkeyPatch, capsys,
                                         suite_file: Path, tmp_path: Path) -> None:
    from bt_assembly.suites.cli import main

    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    rc = main(["--suite", str(suite_file), "--ray", "--out", str(tmp_path / "x"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and "pip install -e '.[ray]'" in err[0] and "--ray" in err[0]
    assert not (tmp_path / "x" / "report.json").exists()


def test_ray_unreachable_address_is_a_one_line_error(capsys, suite_file: Path,
                                                     tmp_path: Path) -> None:
    import socket

    from bt_assembly.suites.cli import main

    with socket.socket() as s:  # a port nothing listens on once closed
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t0 = time.monotonic()
    rc = main(["--suite", str(suite_file), "--ray", f"127.0.0.1:{port}", "--out",
               str(tmp_path / "x"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and time.monotonic() - t0 < 30
    assert len(err) == 1 and f"--ray 127.0.0.1:{port}" in err[0] and "ray start --head" in err[0]


def test_each_worker_compiles_once_and_serves_several_episodes(ray_local,
                                                              suite_file: Path) -> None:
    """Start-up once per worker, on Ray as in the local pool: fewer worker processes than
    episodes, and each compiled the one geometry of the suite exactly once."""
    tasks = _tasks(suite_file, ["nominal"], 6)
    expected = _strip([run_episode(t) for t in tasks])
    served: dict[int, int] = {}
    compiled: dict[int, int] = {}
    assert _strip(backends.run_ray(tasks, served_by=served, compiled_by=compiled)) == expected
    assert set(compiled) == set(served.values()) and len(compiled) < len(tasks)
    assert set(compiled.values()) == {1}
    with backends.LocalPool(2, warm_tasks=tasks) as pool:
        assert _strip(pool.run(tasks)) == expected
        assert len(pool.compiled_by) == 2 and set(pool.compiled_by.values()) == {1}
        assert set(pool.served_by.values()) == set(pool.compiled_by)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="fork is used on Linux only")
def test_local_pool_forks_where_it_is_safe_and_spawns_otherwise() -> None:
    """The default start method: fork from a single-threaded process without JAX, spawn when
    another thread runs or JAX is imported (checked in fresh interpreters, whose state the
    test controls)."""
    import subprocess

    prog = ("import sys, threading\n"
            "from bt_assembly.suites.backends import LocalPool\n"
            "mode = sys.argv[1]\n"
            "if mode == 'thread':\n"
            "    ev = threading.Event(); threading.Thread(target=ev.wait, daemon=True).start()\n"
            "if mode == 'jax':\n"
            "    import jax  # noqa: F401\n"
            "with LocalPool(1) as pool:\n"
            "    print(pool.start_method)\n")
    got = {}
    for mode in ("plain", "thread", "jax"):
        out = subprocess.run([sys.executable, "-c", prog, mode], capture_output=True,
                             text=True, timeout=120, check=True)
        got[mode] = out.stdout.split()[-1]
    assert got == {"plain": "fork", "thread": "spawn", "jax": "spawn"}


def test_pool_workers_start_with_their_warmed_heap_frozen_and_the_parent_does_not() -> None:
    """Forked workers inherit the heap frozen just before the fork and spawned ones freeze
    theirs after the warm-up (backends.freeze_heap), so their collections skip it; the
    parent unfreezes its own once the workers are forked. Checked in fresh interpreters."""
    import subprocess

    prog = ("import gc, sys\n"
            "from bt_assembly.suites.backends import LocalPool\n"
            "if sys.argv[2] == 'frozen':\n"
            "    gc.freeze()  # the caller's own freeze stays\n"
            "before = gc.get_freeze_count()\n"
            "with LocalPool(2, start_method=sys.argv[1]) as pool:\n"
            "    assert pool._executor is not None\n"
            "    workers = [pool._executor.submit(gc.get_freeze_count).result()\n"
            "               for _ in range(4)]\n"
            "    print(min(workers), before, gc.get_freeze_count())\n")
    for method, caller in (("fork", "plain"), ("spawn", "plain"), ("fork", "frozen")):
        out = subprocess.run([sys.executable, "-c", prog, method, caller],
                             capture_output=True, text=True, timeout=120, check=True)
        worker, before, parent = (int(x) for x in out.stdout.split()[-3:])
        assert worker > 10_000, (method, worker)  # the imported libraries at least
        if caller == "plain":
            assert before == 0 and parent == 0, (method, parent)
        else:
            assert before > 10_000 and parent >= before, (method, before, parent)


def test_freeze_heap_freezes_once_per_process(monkeypatch: pytest.MonkeyPatch) -> None:
    import gc

    from bt_assembly.suites import worker

    monkeypatch.setattr(worker, "_heap_frozen", False)
    try:
        backends.freeze_heap()
        frozen = gc.get_freeze_count()
        assert frozen > 10_000
        keep = [[i] for i in range(1000)]  # tracked objects made after the freeze
        backends.freeze_heap()
        assert gc.get_freeze_count() == frozen and len(keep) == 1000
    finally:
        gc.unfreeze()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_pool_workers_end_with_a_killed_parent(method: str) -> None:
    """A run killed outright (SIGKILL, no clean-up) leaves no worker process behind."""
    import subprocess

    prog = ("import sys, time\n"
            "from bt_assembly.suites.backends import LocalPool\n"
            f"pool = LocalPool(2, start_method={method!r})\n"
            "for f in [pool._executor.submit(time.sleep, 0.5) for _ in range(4)]:\n"
            "    f.result()\n"
            "print(' '.join(str(p) for p in pool.pids()), flush=True)\n"
            "time.sleep(120)\n")
    proc = subprocess.Popen([sys.executable, "-c", prog], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        pids = [int(p) for p in proc.stdout.readline().split()]
        assert len(pids) == 2 and all(_alive(p) for p in pids)
        proc.kill()
        proc.wait(timeout=10)
        deadline = time.monotonic() + 10
        while any(_alive(p) for p in pids) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(p) for p in pids), pids
    finally:
        if proc.poll() is None:
            proc.kill()


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, counts as gone)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_a_local_ray_instance_runs_its_workers_at_the_callers_niceness() -> None:
    """Ray's default worker niceness is 15; the instance RaySession starts uses the
    caller's, as the local pool's workers do (checked in a fresh interpreter at niceness 3)."""
    import subprocess

    pytest.importorskip("ray")
    prog = ("import os\n"
            "os.nice(3)\n"
            "import ray\n"
            "from bt_assembly.suites.backends import RaySession\n"
            "with RaySession('local', num_cpus=1):\n"
            "    task = ray.remote(num_cpus=1)(lambda: os.nice(0))\n"
            "    print('niceness', ray.get(task.remote()))\n")
    out = subprocess.run([sys.executable, "-c", prog], capture_output=True, text=True,
                         timeout=180, check=True)
    assert "niceness 3" in out.stdout, out.stdout[-500:] + out.stderr[-2000:]
