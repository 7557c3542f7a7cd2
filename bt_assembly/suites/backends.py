"""Where a batch of episodes runs: in this process, in a local pool of worker processes
(:class:`LocalPool`, :mod:`concurrent.futures`), or as Ray tasks on a local Ray instance or a
cluster (:func:`run_ray`).

Every backend returns one record per task, in task order, each from
:func:`bt_assembly.suites.episode.run_episode`, which depends on its task alone: the same
tasks give the same records wherever they run (the tests hold the local pool and Ray to the
in-process records).

Start-up is paid once per worker process, not once per episode: a worker keeps its imports,
the compiled control kernels (numba) and a model with a settled grasp per geometry
(:func:`bt_assembly.sim.cell.make_cell`) for every later episode. The local pool spawns its
workers where it can fork them (Linux, no other thread running: :func:`fork_safe`): this
process warms itself once (:func:`warm`) and the forked workers inherit its imports, kernels
and cells, so no worker pays a start-up of its own. Elsewhere (or with
``start_method="spawn"``) it spawns them and each warms itself (in parallel, about 2.5 s)
before its first episode. ``bench/scale_speed.py`` measures both.

A worker process that dies (killed, out of memory) loses no episode and counts none twice:
the local pool starts new workers and resubmits the episodes that had not returned; Ray
retries the task (``max_retries``) on another worker. Each task's record is stored once, at
its index. An episode whose worker dies on every try is recorded as a crash.
"""

from bt_assembly.suites.pool import POOL_RESTARTS, LocalPool, fork_safe
from bt_assembly.suites.ray_backend import (
    RAY_INSTALL,
    RAY_RETRIES,
    RaySession,
    check_reachable,
    import_ray,
    ray_task_overhead,
    run_ray,
)
from bt_assembly.suites.worker import (
    BackendError,
    OnResult,
    Record,
    die_with_parent,
    freeze_heap,
    models_compiled,
    warm,
)

__all__ = ["POOL_RESTARTS", "RAY_INSTALL", "RAY_RETRIES", "BackendError", "LocalPool",
           "OnResult", "RaySession", "Record", "check_reachable", "die_with_parent",
           "fork_safe", "freeze_heap", "import_ray", "models_compiled", "ray_task_overhead",
           "run_ray", "warm"]
