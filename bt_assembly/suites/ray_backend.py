"""The Ray backend: a batch of episodes as Ray tasks on a local Ray instance or a cluster
(:class:`RaySession`, :func:`run_ray`).

Ray keeps its worker processes and runs task after task in each, so a worker's imports,
kernels and compiled cells serve all its later episodes, as in the local pool. A task whose
worker died is retried (``max_retries``) on another worker; one whose worker dies on every
try is recorded as a crash. Each task's record is stored once, at its index.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

from bt_assembly.suites.episode import EpisodeTask, crashed_record
from bt_assembly.suites.worker import BackendError, OnResult, Record, noop, run_indexed

RAY_INSTALL = "pip install -e '.[ray]' (or: pip install ray)"
"""How to install the optional Ray extra (named in the error when it is missing)."""

RAY_RETRIES = 3
"""Ray retries of a task whose worker process died (Ray's ``max_retries``)."""

def import_ray() -> Any:
    """The ``ray`` module, or a one-line :class:`BackendError` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise BackendError(f"--ray needs Ray, which is not installed: {RAY_INSTALL}") from None
    return ray


class RaySession:
    """Ray for the duration of a run: joins ``address`` (a cluster's ``host:port``,
    ``auto`` or ``ray://...``) or, for ``local``/None, starts a local instance with
    ``num_cpus`` CPUs (None: the machine's) whose workers run at this process's niceness
    (Ray's default adds 15; a cluster started with ``ray start`` keeps its own setting).
    One already initialised in this process (a test, a notebook) is used as it is and left
    running."""

    def __init__(self, address: str | None = None, num_cpus: int | None = None) -> None:
        self.ray = import_ray()
        self.owned = False
        if address not in (None, "", "local"):
            check_reachable(address)
        if not self.ray.is_initialized():
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False,
                                      "configure_logging": False}
            if address in (None, "", "local"):
                kwargs["address"] = "local"
                # Ray starts its workers 15 niceness steps below its daemons (which inherit
                # this process's), so every other process on the machine (the daemons, this
                # driver, other jobs) runs before them; the local pool's workers run at this
                # process's niceness, and with 0 so do these.
                kwargs["_system_config"] = {"worker_niceness": 0}
                if num_cpus is not None:
                    kwargs["num_cpus"] = num_cpus
            else:
                kwargs["address"] = address
            try:
                self.ray.init(**kwargs)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                raise BackendError(f"--ray {address or 'local'}: cannot start or join Ray: "
                                   f"{first}") from None
            self.owned = True

    def cpus(self) -> int:
        """CPUs of the Ray cluster this session is connected to."""
        return int(self.ray.cluster_resources().get("CPU", 0))

    def close(self) -> None:
        """Shuts down a Ray instance this session started; one it joined is left running."""
        if self.owned and self.ray.is_initialized():
            self.ray.shutdown()
            self.owned = False

    def __enter__(self) -> RaySession:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def check_reachable(address: str, timeout_s: float = 5.0) -> None:
    """A ``host:port`` (or ``ray://host:port``) address must accept a TCP connection within
    ``timeout_s``: Ray itself retries an unreachable head for minutes."""
    import socket

    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return  # 'auto' and other forms: Ray reports those itself
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s):
            pass
    except OSError as exc:
        why = exc.strerror or type(exc).__name__
        raise BackendError(f"--ray {address}: no Ray head reachable there ({why}); start one "
                           f"with 'ray start --head --port={port}' or check the address"
                           ) from None


def _ray_remote(ray: Any) -> Any:
    return ray.remote(num_cpus=1, max_retries=RAY_RETRIES, retry_exceptions=False)(run_indexed)


def run_ray(tasks: Sequence[EpisodeTask], on_result: OnResult | None = None,
            served_by: dict[int, int] | None = None,
            compiled_by: dict[int, int] | None = None) -> list[Record]:
    """Runs ``tasks`` as Ray tasks (one CPU each) on the Ray this process is connected to
    (see :class:`RaySession`) and returns their records in task order. A task whose worker
    died is retried by Ray up to :data:`RAY_RETRIES` times; one that fails every try is
    recorded as a crash. ``served_by`` (if given) gets task index -> worker pid,
    ``compiled_by`` worker pid -> the models it had compiled by its last episode.

    Tasks, not actors: Ray keeps its worker processes (here as many as CPUs) and runs task
    after task in each, so a worker's imports, kernels and compiled cells serve all its later
    episodes, as in the local pool (``tests/test_scale_out.py`` checks one compile per worker
    and geometry), and a killed worker's task is simply retried elsewhere."""
    import ray

    remote = _ray_remote(ray)
    # Paths are resolved here, where the suite was read: a worker's working directory may differ.
    refs = {remote.remote((i, _absolute(t))): i for i, t in enumerate(tasks)}
    results: list[Record | None] = [None] * len(tasks)
    pending = list(refs)
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        for ref in done:
            i = refs[ref]
            try:
                _, pid, built, rec = ray.get(ref)
            except ray.exceptions.RayError as exc:
                last = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                pid, rec = -1, crashed_record(tasks[i], f"Ray task failed after "
                                                         f"{RAY_RETRIES} retries: {last}")
            else:
                if compiled_by is not None:
                    compiled_by[pid] = built
            if results[i] is None:
                results[i] = rec
                if served_by is not None:
                    served_by[i] = pid
                if on_result is not None:
                    on_result(i, rec)
    return [r for r in results if r is not None]


def _absolute(t: EpisodeTask) -> EpisodeTask:
    from dataclasses import replace

    def ab(p: str) -> str:
        return p if p == "none" or not os.path.exists(p) else os.path.abspath(p)

    return replace(t, tree=ab(t.tree), gains=ab(t.gains), policy=ab(t.policy))


def ray_task_overhead(n: int = 200) -> float:
    """Mean round-trip seconds of a no-op Ray task over ``n`` tasks submitted at once (the
    scheduling and transfer cost a task pays on top of its episode)."""
    import ray

    remote = ray.remote(num_cpus=1)(noop)
    ray.get([remote.remote(0) for _ in range(4)])  # workers up
    t0 = time.perf_counter()
    ray.get([remote.remote(i) for i in range(n)])
    return (time.perf_counter() - t0) / n


__all__ = ["RAY_INSTALL", "RAY_RETRIES", "RaySession", "check_reachable", "import_ray",
           "ray_task_overhead", "run_ray"]
