"""Gymnasium environments over the very same trees, skills and controller the CLI runs.

``bt_assembly/Assembly-v0`` (Align then Insert, one shared residual model, the paper),
``bt_assembly/Align-v0`` and ``bt_assembly/Insert-v0`` (one model per skill). An environment
step is one residual decision: the tree is ticked (nominal-only periods such as the approach
run in between without asking the policy) until a leaf with ``residual:`` asks its policy;
that leaf runs one 40 Hz period with the action. The tree runs in a worker thread and the
policy call hands control to the environment, so the observation a decision is based on is
exactly the one the leaf sees.

Observation: the last ``history_len`` samples ``S_t = [X_e, Xdot, F_e]`` (18 each, task frame,
scaled as :mod:`bt_assembly.skills.obs` documents), shape ``(18 * history_len,)``. The default
``history_len = 4`` covers 100 ms: enough to see a contact transient and the settling of the
force loop, short enough to keep the network small.
Action: 24 numbers in [-1, 1], mapped by :mod:`bt_assembly.learn.residual`.
Reward (:mod:`bt_assembly.learn.rewards`): ``500 1(insert) + 50 1(align) - 80 1(collision)``
plus ``w . [|X_e|, |Xdot|, |F_e|]`` with ``w = (-5, -0.001, -0.005)`` on the last sample.
A *collision* is a step in which a robot or gripper geom (finger pads included: they hold the
peg and must not touch anything else) touches the fixture or the table
(:meth:`~bt_assembly.sim.cell.Cell.robot_env_contact`, the definition the suites count too),
or the measured contact force exceeds the scenario's ``force_limit_n``. Episodes end on the
tree's SUCCESS (C_post), FAILURE (an invariant violation, a failed pre-condition or an action
timeout) or on the time budget (truncated).
With ``peak_force_weight`` above 0 (not the paper's; off by default) each step also pays
:func:`~bt_assembly.learn.rewards.peak_force_penalty` on the episode's true peak contact force
(``SimPlant.peak_force``, what the suites' p95 peak force takes), ``peak_force_weight`` per N
above ``peak_force_free_n``, once per episode for its peak.
``info["is_success"]`` is the true insertion (or, for Align-v0, alignment) outcome.
"""

from __future__ import annotations

import os
import queue
import threading
from typing import Any

import gymnasium as gym
import numpy as np
import py_trees

from bt_assembly.control.hybrid import HybridGains
from bt_assembly.learn.action_map import ACTION_DIM
from bt_assembly.learn.residual import apply_action, check_action_mode
from bt_assembly.learn.rewards import (
    check_price,
    dense_reward,
    is_collision,
    peak_force_penalty,
    sparse_reward,
)
from bt_assembly.paths import resource
from bt_assembly.sim.scenario import Scenario, default_scenario, load_scenario
from bt_assembly.skills.obs import CLIP

Status = py_trees.common.Status

TASKS = {
    # id: (tree file, residual keys the env drives, the skill whose success counts)
    "assembly": ("trees/assembly.yaml", ("shared",), None),
    "align": ("trees/per_skill/align_only.yaml", ("align",), "Align"),
    "insert": ("trees/per_skill/assembly.yaml", ("insert",), None),
}


def _tree_path(tree: str) -> str:
    """``tree`` as given if it is absolute or a file under the working directory, else the
    same relative path under the project root if a file is there (else as given: the loader
    then reports it missing)."""
    if os.path.isabs(tree) or os.path.exists(tree):
        return tree
    under_root = resource(*os.path.normpath(tree).split(os.sep))
    return str(under_root) if os.path.isfile(under_root) else tree


class _Abort(Exception):
    pass


class SkillEnv(gym.Env):  # type: ignore[type-arg]
    """One residual-learning task over a YAML tree (see the module docstring).

    Args:
        task: ``assembly``, ``align`` or ``insert``.
        scenario: a :class:`Scenario`, a scenario YAML path, or None (the paper's conditions).
        overrides: scenario fields to override.
        history_len: samples in the observation, 1 to 50.
        action_mode: ``relative``, ``relative_wide`` or ``absolute``
            (:mod:`bt_assembly.learn.residual`; another is a one-line ``ValueError``).
        tree: a tree file instead of the task's default; a relative path that is not a file
            under the working directory is taken under the project root (so a preset may say
            ``trees/probe/assembly.yaml`` wherever it is run from).
        peak_force_weight: reward per N of the episode's peak contact force above
            ``peak_force_free_n`` (module docstring), finite and >= 0; 0 (the default): the
            paper's reward.
        peak_force_free_n: the peak force that costs nothing [N], finite and >= 0.
        overlay: an adapted skill's overlay file (:mod:`bt_assembly.skills.overlay`) applied
            to the tree and the gains (None: the files as they are).
    """

    metadata = {"render_modes": []}

    def __init__(self, task: str = "assembly", scenario: Scenario | str | None = None,
                 overrides: dict[str, Any] | None = None, history_len: int = 4,
                 action_mode: str = "relative", tree: str | None = None,
                 peak_force_weight: float = 0.0, peak_force_free_n: float = 0.0,
                 overlay: str | None = None) -> None:
        if task not in TASKS:
            raise ValueError(f"task must be one of {sorted(TASKS)}, got {task!r}")
        if not 1 <= int(history_len) <= 50:
            raise ValueError(f"history_len must be in [1, 50], got {history_len}")
        check_action_mode(action_mode, "SkillEnv action_mode")
        self.peak_force_weight = check_price("SkillEnv peak_force_weight", peak_force_weight)
        self.peak_force_free_n = check_price("SkillEnv peak_force_free_n", peak_force_free_n)
        self._peak_seen = 0.0
        if isinstance(scenario, str):
            scenario = load_scenario(scenario)
        self.scenario = (scenario or default_scenario()).with_overrides(overrides or {})
        tree_rel, self.keys, self.count_skill = TASKS[task]
        self.task = task
        self.tree = _tree_path(tree) if tree else str(resource(*tree_rel.split("/")))
        from bt_assembly.skills.actions import residual_leaves
        from bt_assembly.skills.loader import load_tree

        # The tree's other residual keys run the nominal on purpose (None; no simulator is
        # touched to read them).
        self._nominal_keys = sorted(set(residual_leaves(load_tree(self.tree).root))
                                    - set(self.keys))
        self.gains_file = str(resource("controllers", "nominal.yaml"))
        # an adapted skill's overlay file (bt_assembly.skills.overlay): the residual learns on
        # top of the tuned tree and gains (bt-assembly adapt --residual)
        self.overlay: Any = None
        if overlay:
            from bt_assembly.skills.overlay import load_overlay

            self.overlay = load_overlay(overlay)
            load_tree(self.tree, overlay=self.overlay)
        self.history_len = int(history_len)
        self.action_mode = action_mode
        self.observation_space = gym.spaces.Box(-CLIP, CLIP, (18 * self.history_len,),
                                                np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
        self._thread: threading.Thread | None = None
        self._to_env: queue.Queue = queue.Queue()  # type: ignore[type-arg]
        self._to_tree: queue.Queue = queue.Queue()  # type: ignore[type-arg]
        self.runner: Any = None
        self._aligned_paid = False
        self._episode_seed = 0

    # -- the tree side (worker thread) -------------------------------------------------------
    def _policy(self, obs: np.ndarray, nominal: HybridGains) -> Any:
        self._to_env.put(("obs", obs))
        a = self._to_tree.get()
        if a is None:
            raise _Abort()
        return apply_action(a, nominal, self.action_mode)

    def _work(self, runner: Any) -> None:
        try:
            runner.run()
            self._to_env.put(("done", None))
        except _Abort:
            self._to_env.put(("aborted", None))
        except BaseException as exc:  # surfaced in the env thread
            self._to_env.put(("error", exc))

    def _stop_worker(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            self._to_tree.put(None)
            while True:
                kind, _ = self._to_env.get()
                if kind in ("aborted", "done", "error"):
                    break
            self._thread.join()
        self._thread = None
        self._to_env = queue.Queue()
        self._to_tree = queue.Queue()

    def _wait(self) -> tuple[str, Any]:
        kind, payload = self._to_env.get()
        if kind == "error":
            raise payload
        return kind, payload

    # -- gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Starts an episode (gymnasium ``reset``): seeded ``seed`` (else drawn from the env's
        generator), its tree run in a worker thread up to the first residual decision; returns
        that decision's observation and ``info`` (``seed``). An episode that ends before any
        decision is replaced by the one of seed ``seed + 7919 k``, ``k = 1, 2, ...``, 20 tries
        in all (then ``RuntimeError``)."""
        super().reset(seed=seed)
        from bt_assembly.skills.runner import Runner

        self._stop_worker()
        base = int(self.np_random.integers(0, 2**31 - 1)) if seed is None else int(seed)
        # An episode that ends before its first residual decision (e.g. the nominal approach
        # already failed) offers nothing to learn and cannot be stepped: draw the next seed.
        for k in range(20):
            self._episode_seed = base + 7919 * k
            policies: dict[str, Any] = dict.fromkeys(self._nominal_keys)
            policies.update({key: self._policy for key in self.keys})
            self.runner = Runner(self.tree, self.scenario, self._episode_seed, self.gains_file,
                                 policies=policies, history_len=self.history_len,
                                 overlay=self.overlay)
            self._aligned_paid = False
            self._thread = threading.Thread(target=self._work, args=(self.runner,),
                                            daemon=True)
            self._thread.start()
            kind, obs = self._wait()
            if kind == "obs":
                self._peak_seen = float(self.runner.episode.plant.peak_force)
                return obs, self._info(False)
            self._thread.join()
            self._thread = None
        raise RuntimeError(f"20 episodes from seed {base} ended before any residual decision")

    def _info(self, done: bool) -> dict[str, Any]:
        info: dict[str, Any] = {"seed": self._episode_seed}
        if done and self.runner is not None:
            info["is_success"] = self._success()
            info["failure"] = None if info["is_success"] else self.runner.failure_reason()
        return info

    def _success(self) -> bool:
        r = self.runner
        if self.count_skill is not None:
            return bool(r.root.status == Status.SUCCESS)
        return bool(r.success())

    def _collision(self) -> bool:
        r = self.runner
        # in_collision: Cell.robot_env_contact() at the end of the last driven period, the
        # state the physics is still in when the tree hands control back
        return is_collision(r.context.log.in_collision, r.context.period.force_max,
                            r.context.force_limit)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One residual decision (gymnasium ``step``): ``action`` (24,) in [-1, 1] drives one policy
        period; the tree then runs to the next decision or the end. Returns the next observation,
        the paper's reward (module docstring), ``terminated`` (the tree ended in SUCCESS or
        FAILURE), ``truncated`` (the time budget ran out) and ``info`` (``seed``, ``collision``; at
        the end ``is_success`` and ``failure``)."""
        if self._thread is None:
            raise RuntimeError("call reset() before step()")
        self._to_tree.put(np.asarray(action, dtype=float))
        kind, obs = self._wait()
        ctx = self.runner.context
        sample = ctx.history.last()
        rew = dense_reward(sample[0:6], sample[6:12], sample[12:18])
        aligned_now = False
        align = next((s for s in self.runner.loaded.skills if s.name == "Align"), None)
        if align is not None and align.status == Status.SUCCESS and not self._aligned_paid:
            self._aligned_paid = aligned_now = True
        collision = self._collision()
        done = kind != "obs"
        inserted = done and self._success() and self.count_skill is None
        if self.count_skill is not None and done and self._success():
            aligned_now = aligned_now or not self._aligned_paid
        rew += sparse_reward(inserted, aligned_now, collision)
        if self.peak_force_weight:
            peak = float(self.runner.episode.plant.peak_force)
            rew += peak_force_penalty(self._peak_seen, peak, self.peak_force_free_n,
                                      self.peak_force_weight)
            self._peak_seen = peak
        terminated, truncated = False, False
        if done:
            self._thread = None
            if self.runner.root.status in (Status.SUCCESS, Status.FAILURE):
                terminated = True
            else:
                truncated = True
            obs = ctx.history.stacked()
        info = self._info(done)
        info["collision"] = collision
        return obs, float(rew), terminated, truncated, info

    def close(self) -> None:
        """Stops the episode's worker thread, if one runs."""
        self._stop_worker()


def register_envs() -> None:
    """Registers the ids with gymnasium (idempotent)."""
    for env_id, task in (("bt_assembly/Assembly-v0", "assembly"),
                         ("bt_assembly/Align-v0", "align"),
                         ("bt_assembly/Insert-v0", "insert")):
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point="bt_assembly.learn.envs:SkillEnv",
                         kwargs={"task": task}, max_episode_steps=2000)


register_envs()
