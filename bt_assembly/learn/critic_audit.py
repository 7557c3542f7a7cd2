"""Critic audit of a training run: do the critics' Q values match the returns actually seen?

A diverging critic is the usual way an off-policy actor-critic fails: bootstrapping on its own
over-estimates, the actor climbs those errors, and the estimates grow without bound while the
evaluations collapse. The audit measures that directly, checkpoint by checkpoint:

* the replay buffer of the newest checkpoint holds every transition collected so far, in order,
  per env column; :func:`discounted_returns` turns its rewards and ``dones`` into the observed
  discounted return ``G_t = r_t + gamma * G_{t+1}`` of each transition whose episode ended
  (a time-limit truncation, or the buffer's unfinished tail, has no observed return and is left
  out);
* for each checkpoint at step ``N``, transitions collected in the ``window`` env steps before
  ``N`` are sampled (recent ones, so that their returns are those of policies close to the
  checkpoint's; the critic values the checkpoint's policy, which may be better than an old
  one), and the
  smaller of the two critics' ``Q(s, a)`` on the buffer's own action is compared with ``G_t``
  (both in the env's reward units: Q is divided by the run's ``reward_scale``). ``Q(s, pi(s))``
  is the value of the deterministic policy's action, which the actor maximises.

Soft Q values (SAC's) also include the discounted entropy bonus ``alpha * H`` of every later
step, which ``G_t`` leaves out. The audit estimates the policy's entropy ``H = -log pi(a|s)``
on the sampled states, so that the bonus per step is known: where ``alpha * H`` is negative,
the true soft Q lies *below* ``G``, and a positive ``Q - G`` is over-estimation.
:func:`audit_run` returns one :class:`AuditRow` per checkpoint; ``bt-assembly audit RUN``
prints them.
"""

from __future__ import annotations

import os
import pickle
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bt_assembly.errors import ConfigError
from bt_assembly.learn.checkpoints import list_checkpoints
from bt_assembly.learn.train_config import TrainConfig, algo_class


@dataclass(frozen=True)
class AuditRow:
    """The audit of one checkpoint (values in the env's reward units).

    Attributes:
        step: env steps of the checkpoint.
        samples: transitions compared (collected in the window before ``step``, with an
            observed return).
        q_median: median of ``min(Q1, Q2)(s, a)`` on the buffer's actions.
        return_median: median observed discounted return ``G_t`` of the same transitions.
        overestimate_median: median of ``Q(s, a) - G_t``.
        q_pi_median: median of ``min(Q1, Q2)(s, pi(s))``, pi deterministic.
        saturated: share of the deterministic action's components with ``|a| > 0.99``.
        ent_coef: the entropy coefficient (``None`` where the run fixed it).
        entropy: mean ``-log pi(a|s)`` [nats] of actions sampled from the policy (squashed,
            all components together).
    """

    step: int
    samples: int
    q_median: float
    return_median: float
    overestimate_median: float
    q_pi_median: float
    saturated: float
    ent_coef: float | None
    entropy: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready values."""
        return asdict(self)


def discounted_returns(rewards: np.ndarray, dones: np.ndarray, timeouts: np.ndarray,
                       gamma: float) -> tuple[np.ndarray, np.ndarray]:
    """Observed discounted returns of a replay buffer's transitions, per env column.

    Args:
        rewards, dones, timeouts: ``(rows, n_envs)`` in collection order (``dones`` is 1 where
            an episode ended, ``timeouts`` 1 where that end was a time-limit truncation).
        gamma: discount factor.

    Returns:
        ``(G, observed)``, both ``(rows, n_envs)``: ``G[t] = r[t] + gamma * G[t + 1]`` within
        an episode, and ``observed`` True where the episode ended by termination, so that
        ``G`` is the full return (False for truncated episodes and the unfinished tail).
    """
    rewards = np.asarray(rewards, dtype=np.float64)
    if rewards.ndim != 2 or np.shape(dones) != rewards.shape or np.shape(timeouts) != rewards.shape:
        raise ValueError("rewards, dones and timeouts must be (rows, n_envs) arrays of one shape")
    ret = np.zeros_like(rewards)
    observed = np.zeros(rewards.shape, dtype=bool)
    acc = np.zeros(rewards.shape[1])
    known = np.zeros(rewards.shape[1], dtype=bool)
    for t in range(rewards.shape[0] - 1, -1, -1):
        end = np.asarray(dones[t]) > 0
        acc = np.where(end, 0.0, acc)
        known = np.where(end, np.asarray(timeouts[t]) <= 0, known)
        acc = rewards[t] + gamma * acc
        ret[t] = acc
        observed[t] = known
    return ret, observed


def _apply(state: Any, *inputs: Any) -> Any:
    """A flax train state's network on ``inputs`` in inference mode: with its batch
    statistics where it keeps them (CrossQ's batch renormalisation), else on its parameters."""
    import jax.numpy as jnp

    args = [jnp.asarray(x) for x in inputs]
    if hasattr(state, "batch_stats"):
        return state.apply_fn({"params": state.params, "batch_stats": state.batch_stats},
                              *args, train=False)
    return state.apply_fn(state.params, *args)


def _q_values(model: Any, obs: np.ndarray, act: np.ndarray) -> np.ndarray:
    """``min(Q1, Q2)(obs, act)`` of an sbx SAC or CrossQ model, shape ``(N,)``."""
    return np.asarray(_apply(model.policy.qf_state, obs, act)).min(axis=0)[:, 0]


def _entropy(model: Any, obs: np.ndarray, seed: int) -> float:
    """Mean ``-log pi(a|s)`` over ``obs`` of one action sampled per state."""
    import jax

    dist = _apply(model.policy.actor_state, obs)
    action = dist.sample(seed=jax.random.PRNGKey(seed))
    return float(-np.mean(np.asarray(dist.log_prob(action))))


def _ent_coef(model: Any) -> float | None:
    state = getattr(model, "ent_coef_state", None)
    if state is None or not hasattr(model, "ent_coef"):
        return None
    try:
        return float(model.ent_coef.apply({"params": state.params}))
    except (TypeError, ValueError, KeyError):
        return None


def audit_run(out_dir: str | os.PathLike[str], samples: int = 4000, window: int = 5000,
              rng: np.random.Generator | None = None) -> list[AuditRow]:
    """Audits every checkpoint of a training directory against its newest replay buffer.

    Args:
        out_dir: the training directory (``bt-assembly train --out``).
        samples: transitions sampled per checkpoint (fewer where fewer were collected).
        window: env steps (all envs counted) before each checkpoint to sample from; 0: every
            transition collected before it.
        rng: sampling generator; ``numpy.random.default_rng(0)`` if None.

    Raises:
        ConfigError: no checkpoint, the newest one keeps no replay buffer, or that buffer
            cannot be read or has wrapped around.
    """
    out = Path(out_dir)
    ckpts = list_checkpoints(out)
    if not ckpts:
        raise ConfigError(f"{out}: no checkpoints to audit (train with checkpoint_every below "
                          "the run's length)")
    newest = ckpts[-1]
    if newest.replay_path is None:
        raise ConfigError(f"{newest.model_path}: no replay buffer beside the newest checkpoint "
                          "(train with save_replay_buffer: true)")
    cfg = TrainConfig.from_yaml(newest.config_path)
    try:
        with open(newest.replay_path, "rb") as fh:
            buffer = pickle.load(fh)
        full, rows = bool(buffer.full), int(buffer.pos)
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ValueError) as exc:
        raise ConfigError(f"cannot read the replay buffer ({type(exc).__name__}: {exc})",
                          file=os.fspath(newest.replay_path)) from None
    if full:
        raise ConfigError(f"{newest.replay_path}: the buffer has wrapped around; the audit "
                          "needs every transition in collection order")
    obs = buffer.observations[:rows]
    act = buffer.actions[:rows]
    ret, observed = discounted_returns(buffer.rewards[:rows], buffer.dones[:rows],
                                       buffer.timeouts[:rows], cfg.gamma)
    ret = ret / cfg.reward_scale
    n_envs = obs.shape[1]
    gen = rng if rng is not None else np.random.default_rng(0)
    cls = algo_class(cfg.algo)
    result = []
    for ck in ckpts:
        limit = min(rows, ck.step // n_envs)
        first = max(0, limit - window // n_envs) if window > 0 else 0
        cand = first * n_envs + np.flatnonzero(observed[first:limit].reshape(-1))
        if cand.size == 0:
            continue
        pick = gen.choice(cand, size=min(samples, cand.size), replace=False)
        o = obs[:limit].reshape(-1, obs.shape[-1])[pick]
        a = act[:limit].reshape(-1, act.shape[-1])[pick]
        g = ret[:limit].reshape(-1)[pick]
        model = cls.load(ck.model_path, device="cpu")
        q = _q_values(model, o, a) / cfg.reward_scale
        a_pi = np.asarray(model.predict(o, deterministic=True)[0])
        q_pi = _q_values(model, o, a_pi) / cfg.reward_scale
        result.append(AuditRow(
            step=ck.step, samples=int(pick.size), q_median=float(np.median(q)),
            return_median=float(np.median(g)), overestimate_median=float(np.median(q - g)),
            q_pi_median=float(np.median(q_pi)),
            saturated=float(np.mean(np.abs(a_pi) > 0.99)), ent_coef=_ent_coef(model),
            entropy=_entropy(model, o, int(gen.integers(2**31)))))
    return result


def format_audit(rows: list[AuditRow]) -> str:
    """The audit as a plain-text table."""
    head = (f"{'step':>8} {'n':>5} {'Q(s,a)':>10} {'return':>8} {'Q-return':>10} "
            f"{'Q(s,pi)':>10} {'sat':>5} {'ent_coef':>9} {'entropy':>8}")
    lines = [head]
    for r in rows:
        ent = "-" if r.ent_coef is None else f"{r.ent_coef:.3g}"
        lines.append(f"{r.step:>8} {r.samples:>5} {r.q_median:>10.1f} {r.return_median:>8.1f} "
                     f"{r.overestimate_median:>10.1f} {r.q_pi_median:>10.1f} "
                     f"{r.saturated:>5.2f} {ent:>9} {r.entropy:>8.1f}")
    return "\n".join(lines)


__all__ = ["AuditRow", "audit_run", "discounted_returns", "format_audit"]
