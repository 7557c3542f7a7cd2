"""Scale-out speed: episodes per second in this process, in a local pool of K workers
(forked from a warmed parent, and spawned), and as Ray tasks on a local Ray instance of the
same K CPUs; Ray's overhead per task; and what those figures give a cluster.

    python bench/scale_speed.py [--suite paper] [--scenario NAME|all] [--episodes 40]
                                [--workers 2] [--controller nominal] [--no-ray]
                                [--repeat R] [--paired R] [--interleave C]

Every backend runs the same episodes (the scenario's first N seeds; with ``--scenario all``
every scenario of the suite, at the suite's counts unless ``--episodes`` is given, as
``bt-assembly eval`` runs it) and must give the same records (checked). Each is timed twice:

* ``cold``: in a fresh process, from the moment the suite is loaded (the modules imported,
  nothing built): pool or Ray start-up, each worker's imports, compiled kernels and settled
  grasp included, as one ``bt-assembly eval`` run pays them;
* ``warm``: the same pool or Ray instance a second time (what a long run or a sweep's later
  cells see).

Wall efficiency = (K-worker episodes/s) / (K x one worker's), one worker timed the same way;
on a machine other jobs share, it measures the cores left over as much as the code. CPU
efficiency = one worker's CPU seconds per episode / the K-worker run's (every process of the
run counted: workers, pool or Ray daemons, this process): the work parallelism adds, which
bounds the speed-up on K idle cores to K x CPU efficiency.
Ray's overhead per task: the mean wall time per task of 400 no-op tasks on the K CPUs
(scheduling, argument and result transfer), and the pickled size of an episode's arguments
and record.

``--paired R`` compares Ray with the forked pool only, as R pairs of fresh processes run
one after the other in alternating order (pool first, then Ray first, ...): on a machine
whose speed drifts with other jobs, each pair sees nearly the same machine, which the best
of separate repeats does not. It prints each pair's Ray / pool ratio of episodes/s, cold
and warm, their geometric mean with a 95 % bootstrap interval (``scipy.stats.bootstrap``
over the pairs), Ray's extra start-up (the cold runs' extra wall time) and the run length
from which that start-up is under 10 % of a cold run.

``--ray-address ADDRESS`` runs the Ray backend on a running cluster (``ray start --head``)
instead of a local instance it starts itself: cold then times joining it, which is what a
user who keeps one running for a series of runs pays.

``--interleave C`` keeps one warm forked pool and one warm local Ray instance in this process
and runs the same chunk of ``--episodes`` on each in turn, C times (order alternating): the
warm comparison at a grain of seconds, where the machine's drift between the two runs of a
pair is smallest. It prints each chunk's ratio and their geometric mean with its interval.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import pickle
import statistics
import subprocess
import sys
import time
from typing import Any

MODES = ("1", "spawn", "fork", "ray")


def build(a: argparse.Namespace) -> list[Any]:
    from bt_assembly.suites.controllers import parse_controllers
    from bt_assembly.suites.evaluate import build_tasks, precheck
    from bt_assembly.suites.suite import find_suite, load_suite

    suite = load_suite(find_suite(a.suite))
    if a.scenario == "all":
        chosen = list(suite.scenarios)
    else:
        chosen = [suite.get(a.scenario) if a.scenario else suite.scenarios[0]]
    (ctrl,) = parse_controllers([a.controller])
    tasks, skipped = build_tasks(suite, chosen, [ctrl.name], precheck(suite, [ctrl]),
                                 a.episodes, ci=False)
    if skipped:
        raise SystemExit(f"cannot run: {'; '.join(skipped.values())}")
    return tasks


def digest(records: list[dict[str, Any]]) -> str:
    body = [{k: v for k, v in r.items() if k != "wall_s"} for r in records]
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()[:16]


def run_mode(mode: str, tasks: list[Any], k: int, state: dict[str, Any]) -> list[Any]:
    """Runs the tasks once with ``mode``; ``state`` keeps the pool or Ray between calls."""
    from bt_assembly.suites import backends
    from bt_assembly.suites.episode import run_episode

    if mode == "1":
        return [run_episode(t) for t in tasks]
    if mode in ("spawn", "fork"):
        if "pool" not in state:
            t0 = time.perf_counter()
            state["pool"] = backends.LocalPool(k, warm_tasks=tasks, start_method=mode)
            state["start_s"] = time.perf_counter() - t0
        res = state["pool"].run(tasks)
        state.setdefault("compiled", {}).update(state["pool"].compiled_by)
        return res
    if "ray" not in state:
        t0 = time.perf_counter()
        address = state.get("address") or "local"
        state["ray"] = backends.RaySession(address, num_cpus=k if address == "local" else None)
        state["start_s"] = time.perf_counter() - t0
    return backends.run_ray(tasks, compiled_by=state.setdefault("compiled", {}))


def close(state: dict[str, Any]) -> None:
    for key in ("pool", "ray"):
        if key in state:
            state.pop(key).close()


def tree_cpu_s() -> float:
    """CPU seconds (user + system) of this process and every descendant: live ones from
    /proc, ended ones through the rusage of reaped children (Linux)."""
    import resource

    total = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        ru = resource.getrusage(who)
        total += ru.ru_utime + ru.ru_stime
    tick = os.sysconf("SC_CLK_TCK")
    parents, cpu = {}, {}
    for name in os.listdir("/proc"):
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as fh:
                fields = fh.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents[int(name)] = int(fields[1])
        cpu[int(name)] = (int(fields[11]) + int(fields[12])) / tick
    me = os.getpid()
    for pid in cpu:
        p = pid
        while p in parents and p not in (me, 0, 1):
            p = parents[p]
        if p == me and pid != me:
            total += cpu[pid]
    return total


def startup_child(a: argparse.Namespace) -> int:
    """``--child startup``: what a fresh worker pays before its episodes run at the warm
    rate, in CPU seconds of this fresh process: the interpreter and the imports (all of this
    process's CPU until the suite is built), plus its first episode's CPU less a later
    one's (the kernels, the model, the settled grasp). Prints a JSON line."""
    from bt_assembly.suites.episode import run_episode

    tasks = build(argparse.Namespace(**{**vars(a), "episodes": 4}))[:4]  # 1 cold, 3 warm
    imports = time.process_time()
    cpu = []
    for t in tasks:
        c0 = time.process_time()
        run_episode(t)
        cpu.append(time.process_time() - c0)
    later = min(cpu[1:])
    print("RESULT " + json.dumps({"startup_cpu": imports + cpu[0] - later,
                                  "imports_cpu": imports, "first_extra_cpu": cpu[0] - later}),
          flush=True)
    return 0


def child(a: argparse.Namespace) -> int:
    """One mode in this (fresh) process: cold, then warm; prints a JSON line."""
    if a.child == "startup":
        return startup_child(a)
    tasks = build(a)
    if a.slice:
        i, n = (int(x) for x in a.slice.split("/"))
        tasks = tasks[i::n]
    state: dict[str, Any] = {"address": a.ray_address}
    out: dict[str, Any] = {"mode": a.child, "episodes": len(tasks)}
    for phase in ("cold", "warm"):
        c0 = tree_cpu_s()
        t0 = time.perf_counter()
        res = run_mode(a.child, tasks, a.workers, state)
        out[phase] = len(tasks) / (time.perf_counter() - t0)
        out[f"{phase}_cpu"] = (tree_cpu_s() - c0) / len(tasks)
        out[f"{phase}_digest"] = digest(res)
    out["start_s"] = state.get("start_s")
    out["compiled"] = sorted(state.get("compiled", {}).values())  # models per worker
    out["episode_wall_s"] = sum(r["wall_s"] for r in res) / len(res)
    if a.child == "ray":
        from bt_assembly.suites import backends

        out["task_overhead_s"] = backends.ray_task_overhead(400)
        out["arg_bytes"] = len(pickle.dumps(tasks[0]))
        out["result_bytes"] = sum(len(pickle.dumps(r)) for r in res) / len(res)
    close(state)
    print("RESULT " + json.dumps(out), flush=True)
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--suite", default="paper", help="suite file or shipped suite name")
    ap.add_argument("--scenario", default=None, help="scenario (default: the suite's first)")
    ap.add_argument("--episodes", type=int, default=None,
                    help="episodes per scenario (default 40; with --scenario all the suite's)")
    ap.add_argument("--workers", type=int, default=2, help="K, the parallel runs' workers/CPUs")
    ap.add_argument("--controller", default="nominal")
    ap.add_argument("--no-ray", action="store_true", help="local backends only")
    ap.add_argument("--repeat", type=int, default=1,
                    help="repeat the whole set; the best run of each is reported")
    ap.add_argument("--paired", type=int, default=0, metavar="R",
                    help="R alternating pairs of fresh pool and Ray processes (module doc)")
    ap.add_argument("--ray-address", default=None, metavar="ADDRESS",
                    help="run the Ray backend on a running cluster (ray start --head) instead "
                         "of a local instance of its own (cold then times joining it)")
    ap.add_argument("--interleave", type=int, default=0, metavar="C",
                    help="C chunks of --episodes run in turn by one warm pool and one warm "
                         "Ray instance in this process (interleaved())")
    ap.add_argument("--nodes", type=int, default=100, help="cluster of the extrapolation")
    ap.add_argument("--node-cpus", type=int, default=16, help="CPUs per node there")
    ap.add_argument("--child", choices=(*MODES, "startup"), help=argparse.SUPPRESS)
    ap.add_argument("--slice", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.episodes is None and a.scenario != "all":
        a.episodes = 40
    if (a.episodes is not None and a.episodes < 1) or a.workers < 2:
        ap.error("--episodes must be positive and --workers at least 2")
    if a.interleave and a.ray_address:
        ap.error("--interleave compares with a Ray instance of its own: no --ray-address")
    os.environ.setdefault("MENAGERIE_ROOT", os.path.join(os.path.dirname(__file__), "..", "..",
                                                         "shared", "menagerie"))
    if a.child:
        return child(a)
    k = a.workers
    count = (f"{a.episodes or 'the suite’s'} episodes"
             + (" per scenario" if a.scenario == "all" else ""))
    print(f"{a.suite}/{a.scenario or '(first)'}, {a.controller}: {count}, "
          f"K = {k}, {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}", flush=True)
    res: dict[str, dict[str, Any]] = {}
    indep: dict[str, float] = {}
    names = {"1": "1 worker", "spawn": f"{k} workers, spawn", "fork": f"{k} workers, fork",
             "ray": f"Ray, {k} CPUs"}
    base = [sys.executable, __file__, "--suite", a.suite, "--workers", str(k),
            "--controller", a.controller]
    if a.episodes is not None:
        base += ["--episodes", str(a.episodes)]
    if a.scenario:
        base += ["--scenario", a.scenario]
    if a.ray_address:
        base += ["--ray-address", a.ray_address]
    if a.paired:
        return paired(a, base)
    if a.interleave:
        return interleaved(a)
    digests: set[str] = set()
    for rep in range(a.repeat):
        for mode in MODES:
            if mode == "ray" and a.no_ray:
                continue
            proc = subprocess.run([*base, "--child", mode], capture_output=True, text=True,
                                  check=False)
            line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
            if proc.returncode or not line:
                print(f"{mode} failed:\n{proc.stderr[-2000:]}", file=sys.stderr)
                return 1
            r = json.loads(line[-1][7:])
            digests |= {r["cold_digest"], r["warm_digest"]}
            extra = f", start-up {r['start_s']:.2f} s" if r.get("start_s") is not None else ""
            if r.get("compiled"):
                extra += (f", {len(r['compiled'])} workers, models compiled per worker "
                          f"{r['compiled']}")
            print(f"  [{rep + 1}] {names[mode]:18s} cold {r['cold']:6.3f} episodes/s, warm "
                  f"{r['warm']:6.3f} episodes/s (episode {r['episode_wall_s']:.2f} s in a "
                  f"worker{extra}); CPU per episode, all processes: cold {r['cold_cpu']:.3f} "
                  f"s, warm {r['warm_cpu']:.3f} s", flush=True)
            best = res.setdefault(mode, r)
            for key in ("cold", "warm"):  # best of the repeats: the least disturbed run
                best[key] = max(best[key], r[key])
                best[f"{key}_cpu"] = min(best[f"{key}_cpu"], r[f"{key}_cpu"])
        # The ceiling: K independent one-worker processes at once, each on its share of the
        # episodes (what the machine gives K simultaneous processes, with no pool at all).
        procs = [subprocess.Popen([*base, "--child", "1", "--slice", f"{i}/{k}"],
                                  stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
                 for i in range(k)]
        parts = [json.loads([x for x in p.communicate()[0].splitlines()
                             if x.startswith("RESULT ")][-1][7:]) for p in procs]
        n_ep = res["1"]["episodes"]
        shares = [len(range(i, n_ep, k)) for i in range(k)]
        for ph in ("cold", "warm"):
            v = n_ep / max(n / r[ph] for n, r in zip(shares, parts, strict=True))
            indep[ph] = max(indep.get(ph, 0.0), v)
            print(f"  [{rep + 1}] {k} independent processes together: {ph} {v:6.3f} "
                  "episodes/s", flush=True)
    print(f"best of {a.repeat} (load now {os.getloadavg()[0]:.2f}):")
    for mode, r in res.items():
        print(f"  {names[mode]:18s} cold {r['cold']:6.3f}, warm {r['warm']:6.3f} episodes/s")
    print(f"  {k} independent procs  cold {indep['cold']:6.3f}, warm {indep['warm']:6.3f} "
          "episodes/s")
    for ph in ("cold", "warm"):
        print(f"{ph}: {k} independent processes {indep[ph] / res['1'][ph]:5.2f}x one worker; "
              + ", ".join(f"{names[m]} {res[m][ph] / indep[ph]:.0%} of them"
                          for m in res if m != "1"))
    print(f"records identical across backends and runs: {len(digests) == 1}")
    for phase in ("cold", "warm"):
        one, one_cpu = res["1"][phase], res["1"][f"{phase}_cpu"]
        for mode, r in res.items():
            if mode != "1":
                print(f"{phase}: {names[mode]:18s} {r[phase] / one:5.2f}x one worker "
                      f"(wall efficiency {r[phase] / (k * one):.0%}; CPU per episode "
                      f"{r[f'{phase}_cpu'] / one_cpu:.2f}x one worker's, i.e. CPU efficiency "
                      f"{one_cpu / r[f'{phase}_cpu']:.0%})")
    if "ray" in res:
        r = res["ray"]
        for pool in ("spawn", "fork"):
            p = res[pool]
            print(f"Ray / local pool ({pool}): wall cold {r['cold'] / p['cold']:.2f}, warm "
                  f"{r['warm'] / p['warm']:.2f}; CPU per episode cold "
                  f"{r['cold_cpu'] / p['cold_cpu']:.2f}, warm {r['warm_cpu'] / p['warm_cpu']:.2f}")
        t_ep = k / r["warm"]
        o = r["task_overhead_s"]
        print(f"Ray no-op task: {o * 1e3:.2f} ms wall per task on {k} CPUs "
              f"({o * k * 1e3:.1f} ms of a CPU, {o * k / t_ep:.1%} of an episode's "
              f"{t_ep:.2f} s); arguments {r['arg_bytes']:.0f} B, record "
              f"{r['result_bytes']:.0f} B pickled")
        cluster_note(a, res, r, run_child(base, "startup"))
    return 0 if len(digests) == 1 else 1


def run_child(base: list[str], mode: str) -> dict[str, Any]:
    """One ``--child`` process of ``mode``; its RESULT record (SystemExit if it failed)."""
    proc = subprocess.run([*base, "--child", mode], capture_output=True, text=True, check=False)
    line = [x for x in proc.stdout.splitlines() if x.startswith("RESULT ")]
    if proc.returncode or not line:
        raise SystemExit(f"{mode} failed:\n{proc.stderr[-2000:]}")
    return json.loads(line[-1][7:])


def geo_mean_ci(ratios: list[float]) -> tuple[float, float, float]:
    """Geometric mean of ``ratios`` and its 95 % bootstrap interval (percentile method)."""
    import numpy as np
    from scipy.stats import bootstrap

    logs = np.log(np.asarray(ratios, float))
    mean = float(np.exp(logs.mean()))
    if len(logs) < 2 or np.ptp(logs) == 0.0:
        return mean, mean, mean
    ci = bootstrap((logs,), np.mean, confidence_level=0.95, n_resamples=10000,
                   method="percentile", rng=np.random.default_rng(0)).confidence_interval
    return mean, float(np.exp(ci.low)), float(np.exp(ci.high))


def paired(a: argparse.Namespace, base: list[str]) -> int:
    """``--paired``: R alternating pairs of fresh forked-pool and Ray processes (module doc)."""
    pairs: list[dict[str, dict[str, Any]]] = []
    digests: set[str] = set()
    for rep in range(a.paired):
        order = ("fork", "ray") if rep % 2 == 0 else ("ray", "fork")
        pair = {mode: run_child(base, mode) for mode in order}
        pairs.append(pair)
        for r in pair.values():
            digests |= {r["cold_digest"], r["warm_digest"]}
        f, r = pair["fork"], pair["ray"]
        cpu = ("" if a.ray_address else
               f"; CPU per episode, all processes, Ray / pool cold "
               f"{r['cold_cpu'] / f['cold_cpu']:.3f}, warm {r['warm_cpu'] / f['warm_cpu']:.3f}")
        print(f"  pair {rep + 1} ({order[0]} first): pool cold {f['cold']:.3f} warm "
              f"{f['warm']:.3f} episodes/s, Ray cold {r['cold']:.3f} warm {r['warm']:.3f}; "
              f"Ray / pool cold {r['cold'] / f['cold']:.3f}, warm {r['warm'] / f['warm']:.3f}"
              + cpu, flush=True)
    for ph in ("cold", "warm"):
        ratios = [p["ray"][ph] / p["fork"][ph] for p in pairs]
        m, lo, hi = geo_mean_ci(ratios)
        print(f"{ph}: Ray / forked pool, episodes/s: geometric mean {m:.3f} (95 % CI "
              f"{lo:.3f} to {hi:.3f}) over {len(ratios)} pairs")
        if a.ray_address:
            continue  # a running cluster's processes are not this one's: their CPU goes uncounted
        # CPU seconds drift less than wall time with other jobs on the machine: the work
        # Ray adds per episode, whatever the cores left over.
        m, lo, hi = geo_mean_ci([p["ray"][f"{ph}_cpu"] / p["fork"][f"{ph}_cpu"] for p in pairs])
        print(f"{ph}: Ray / forked pool, CPU per episode (all processes): geometric mean "
              f"{m:.3f} (95 % CI {lo:.3f} to {hi:.3f})")
    n_ep = pairs[0]["fork"]["episodes"]
    extra = [n_ep / p["ray"]["cold"] - n_ep / p["fork"]["cold"] for p in pairs]
    extra_s = statistics.median(extra)
    pool_rate = statistics.median(p["fork"]["warm"] for p in pairs)
    print(f"Ray's extra start-up: median {extra_s:.2f} s per cold run; under 10 % of a cold "
          f"run from about {9 * extra_s * pool_rate:.0f} episodes at the pool's median warm "
          f"{pool_rate:.2f} episodes/s")
    print(f"records identical across backends and runs: {len(digests) == 1}")
    return 0 if len(digests) == 1 else 1


def interleaved(a: argparse.Namespace) -> int:
    """``--interleave C``: a warm forked pool and a warm local Ray instance of K CPUs, both
    kept in this process, run the same chunk of episodes in turn (order alternating), C
    chunks of ``--episodes``. Each chunk's pair sees nearly the same machine, so their
    ratio holds against a drift of minutes; the ratios' geometric mean and 95 % bootstrap
    interval are the warm comparison. While one backend runs, the other's processes sleep
    (Ray's idle daemons then take their small share from the pool's run, not Ray's)."""
    from bt_assembly.suites import backends

    tasks = build(a)
    k = a.workers
    t0 = time.perf_counter()
    pool = backends.LocalPool(k, warm_tasks=tasks, start_method="fork")  # before any thread
    pool_start = time.perf_counter() - t0
    t0 = time.perf_counter()
    session = backends.RaySession("local", num_cpus=k)
    ray_start = time.perf_counter() - t0
    runs = {"pool": lambda: pool.run(tasks), "ray": lambda: backends.run_ray(tasks)}
    digests = {name: digest(run()) for name, run in runs.items()}  # warm-up, both
    print(f"started: pool {pool_start:.2f} s (warmed parent, forked), Ray {ray_start:.2f} s; "
          "both warmed with one chunk", flush=True)
    ratios, cpu_ratios = [], []
    for c in range(a.interleave):
        order = ("pool", "ray") if c % 2 == 0 else ("ray", "pool")
        rate, cpu = {}, {}
        for name in order:
            c0, w0 = tree_cpu_s(), time.perf_counter()
            digests[f"{name}{c}"] = digest(runs[name]())
            rate[name] = len(tasks) / (time.perf_counter() - w0)
            cpu[name] = (tree_cpu_s() - c0) / len(tasks)
        ratios.append(rate["ray"] / rate["pool"])
        cpu_ratios.append(cpu["ray"] / cpu["pool"])
        print(f"  chunk {c + 1} ({order[0]} first): pool {rate['pool']:.3f}, Ray "
              f"{rate['ray']:.3f} episodes/s, Ray / pool {ratios[-1]:.3f}; CPU per episode "
              f"(all processes) pool {cpu['pool']:.3f} s, Ray {cpu['ray']:.3f} s", flush=True)
    session.close()
    pool.close()
    for what, vals in (("episodes/s", ratios), ("CPU per episode", cpu_ratios)):
        m, lo, hi = geo_mean_ci(vals)
        print(f"warm, interleaved: Ray / forked pool, {what}: geometric mean {m:.3f} (95 % CI "
              f"{lo:.3f} to {hi:.3f}) over {len(vals)} chunks of {len(tasks)} episodes")
    same = len(set(digests.values())) == 1
    print(f"records identical across backends and chunks: {same}")
    return 0 if same else 1


def cluster_note(a: argparse.Namespace, res: dict[str, dict[str, Any]],
                 ray_r: dict[str, Any], start: dict[str, Any]) -> None:
    """What the measured figures give ``--nodes`` x ``--node-cpus`` CPUs (an extrapolation:
    one driver, one episode per task, the cluster's CPUs as fast as these)."""
    one = res["1"]
    cpu_ep = one["warm_cpu"]  # one episode's CPU seconds, warm
    # a worker's start-up in CPU seconds, measured in a fresh process (startup_child): the
    # cold and warm runs' difference mixes it with the machine's drift
    startup = start["startup_cpu"]
    cpus = a.nodes * a.node_cpus
    ideal = cpus / cpu_ep
    per_task = ray_r["task_overhead_s"]  # the driver's turn-around per task, measured here
    driver = 1.0 / per_task
    limit_cpus = cpu_ep / per_task
    batch = max(1, -(-int(ideal * per_task * 1e6) // 10**6))  # ceil(ideal / driver)
    rate = min(ideal, driver)
    kb = (ray_r["arg_bytes"] + ray_r["result_bytes"]) / 1e3
    print(f"{a.nodes} nodes x {a.node_cpus} CPUs (extrapolated): an episode is {cpu_ep:.2f} "
          f"CPU s, so {cpus} CPUs could run {ideal:.0f} episodes/s; one driver turns "
          f"around {driver:.0f} tasks/s ({per_task * 1e3:.2f} ms each), the limit beyond "
          f"{limit_cpus:.0f} CPUs: at one episode per task {rate:.0f} episodes/s, "
          f"{batch} episodes per task for all {ideal:.0f}; results {kb:.1f} kB per episode "
          f"({ideal * kb / 1e3:.1f} MB/s at {ideal:.0f} episodes/s); a worker's start-up "
          f"{startup:.1f} CPU s = {startup / cpu_ep:.0f} episodes, under 10 % of a run only "
          f"from {9 * startup / cpu_ep * cpus:.0f} episodes on the cluster")


if __name__ == "__main__":
    sys.exit(main())
