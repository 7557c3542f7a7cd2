"""The learner-side options (reward scale, critic layer norm), the critic audit and the
diagnostic curves, on a toy env with real terminations."""

import json
import pickle

import numpy as np
import pytest
from test_train_smoke import HISTORY, Reach, small_config

from bt_assembly.errors import ConfigError
from bt_assembly.learn.checkpoints import latest_checkpoint
from bt_assembly.learn.critic_audit import audit_run, discounted_returns, format_audit
from bt_assembly.learn.curves import read_training_scalars
from bt_assembly.learn.train import train
from bt_assembly.learn.train_config import TrainConfig

pytest.importorskip("sbx")

BONUS = 10.0


class ReachGoal(Reach):
    """test_train_smoke's Reach with real terminations: ``-|x|`` per step, ``+BONUS`` and
    termination on entering a disc of radius 0.3 around the origin, truncation after 15
    steps."""

    def __init__(self, history_len: int = HISTORY):
        super().__init__(history_len, horizon=15)

    def step(self, action):
        self.x = np.clip(self.x + 0.3 * np.asarray(action[:2], float), -2.0, 2.0)
        self.t += 1
        d = float(np.linalg.norm(self.x))
        hit = d < 0.3
        end = hit or self.t >= self.horizon
        info = {"is_success": hit} if end else {}
        return self._obs(), -d + (BONUS if hit else 0.0), hit, end and not hit, info


def config(**kw) -> TrainConfig:
    return small_config(**({"env_id": "toy/ReachGoal-v0", "total_steps": 700,
                            "buffer_size": 5000, "eval_every": 350, "checkpoint_every": 350}
                           | kw))


@pytest.fixture(scope="module")
def scaled_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("audit") / "scaled"
    train(config(reward_scale=0.01, critic_layer_norm=True), out, progress=False,
          make_env=ReachGoal)
    return out


def _buffer(out):
    ckpt = latest_checkpoint(out)
    with open(ckpt.replay_path, "rb") as fh:
        return pickle.load(fh)


def test_discounted_returns_per_column_with_truncation_and_tail():
    r = np.array([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0], [4.0, 1.0]])
    d = np.array([[0, 0], [1, 1], [0, 0], [0, 1]])
    to = np.array([[0, 0], [0, 1], [0, 0], [0, 0]])  # column 1's first episode is truncated
    g, seen = discounted_returns(r, d, to, 0.5)
    assert g[:, 0].tolist() == [1 + 0.5 * 2, 2, 3 + 0.5 * 4, 4]
    assert g[:, 1].tolist() == [1.5, 1, 1.5, 1]
    assert seen[:, 0].tolist() == [True, True, False, False]  # the tail never ended
    assert seen[:, 1].tolist() == [False, False, True, True]
    with pytest.raises(ValueError, match="one shape"):
        discounted_returns(r, d[:, :1], to, 0.5)


def test_reward_scale_scales_the_replay_buffer_not_the_logs(scaled_run):
    """The buffer holds env reward x 0.01; the rollout returns (Monitor) stay in env units."""
    buf = _buffer(scaled_run)
    rewards = buf.rewards[:buf.pos, 0]
    terminal = buf.dones[:buf.pos, 0] > buf.timeouts[:buf.pos, 0]
    assert terminal.sum() > 0
    # a terminating step earns BONUS - |x| with |x| < 0.3: scaled, in (0.097, 0.1]
    assert np.all((rewards[terminal] > 0.01 * (BONUS - 0.3)) & (rewards[terminal] <= 0.1))
    assert np.all(rewards[~terminal] <= 0) and rewards.min() > -0.01 * 2 * np.sqrt(2) - 1e-6
    rows = [json.loads(line) for line in (scaled_run / "eval.jsonl").read_text().splitlines()]
    assert all(-31 < r["mean_return"] < BONUS for r in rows)  # env units: up to 15 x -2.83


def test_critic_layer_norm_builds_normalised_critics(scaled_run):
    from sbx import SAC

    model = SAC.load(latest_checkpoint(scaled_run).model_path, device="cpu")
    names = json.dumps(str(model.policy.qf_state.params))
    assert "LayerNorm" in names
    plain = SAC("MlpPolicy", ReachGoal(), policy_kwargs={"net_arch": [8]})
    assert "LayerNorm" not in json.dumps(str(plain.policy.qf_state.params))


def test_layer_norm_is_sac_only(tmp_path):
    with pytest.raises(ConfigError, match="critic_layer_norm: applies to algo 'sac' only"):
        config(algo="crossq", critic_layer_norm=True)
    f = tmp_path / "t.yaml"
    f.write_text("algo: crossq\nreward_scale: 0\n")
    with pytest.raises(ConfigError, match=r"t.yaml:2: reward_scale"):
        TrainConfig.from_yaml(f)


def test_audit_compares_critic_and_returns_in_env_units(scaled_run):
    rows = audit_run(scaled_run, samples=200, rng=np.random.default_rng(1))
    assert [r.step for r in rows] == [350, 700]
    buf = _buffer(scaled_run)
    g, seen = discounted_returns(buf.rewards[:buf.pos], buf.dones[:buf.pos],
                                 buf.timeouts[:buf.pos], 0.99)
    first = (g[:350] / 0.01)[seen[:350]]
    assert rows[0].samples == min(200, first.size)
    # the sampled median lies inside the range of the observed returns, in env units
    assert first.min() <= rows[0].return_median <= first.max()
    assert first.max() <= BONUS and first.min() > -15 * 2 * np.sqrt(2)
    for r in rows:
        assert np.isfinite([r.q_median, r.q_pi_median, r.overestimate_median]).all()
        assert 0.0 <= r.saturated <= 1.0 and r.ent_coef is not None and r.ent_coef > 0
        assert np.isfinite(r.entropy)
    recent = audit_run(scaled_run, samples=1000, window=100, rng=np.random.default_rng(1))
    assert recent[1].samples == int(seen[600:700].sum())  # only the last 100 steps' transitions
    assert recent[1].return_median == pytest.approx(np.median((g[600:700] / 0.01)[seen[600:700]]))
    again = audit_run(scaled_run, samples=200, rng=np.random.default_rng(1))
    assert again == rows  # same seed, same audit
    text = format_audit(rows)
    assert text.splitlines()[0].split()[:3] == ["step", "n", "Q(s,a)"] and "700" in text


def test_audit_and_diagnostics_cli(scaled_run, tmp_path, capsys):
    from bt_assembly.cli import main

    assert main(["audit", str(scaled_run), "--samples", "50", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert [r["step"] for r in rows] == [350, 700] and rows[0]["samples"] == 50
    assert main(["audit", str(tmp_path)]) == 2
    assert "no checkpoints to audit" in capsys.readouterr().err
    import shutil

    torn = tmp_path / "torn"
    shutil.copytree(scaled_run, torn)
    latest_checkpoint(torn).replay_path.write_bytes(b"\x80\x05not a pickle")
    assert main(["audit", str(torn)]) == 2
    err = capsys.readouterr().err
    assert "replay.pkl" in err and "cannot read the replay buffer" in err
    assert len(err.strip().splitlines()) == 1
    scalars = read_training_scalars(scaled_run / "tb")
    assert scalars["train/critic_loss"] and scalars["train/ent_coef"]
    steps = [s for s, _ in scalars["train/critic_loss"]]
    assert steps == sorted(steps) and steps[-1] <= 700
    from bt_assembly.learn.cli import _diagnostics

    unscaled = _diagnostics({"s": str(scaled_run / "eval.jsonl")})["s"]["train/critic_loss"]
    assert [v for _, v in unscaled] == pytest.approx([v * 1e4 for _, v in
                                                      scalars["train/critic_loss"]])
    png = tmp_path / "d.png"
    assert main(["curves", str(scaled_run), "-o", str(png), "--diagnostics"]) == 0
    plain = tmp_path / "p.png"
    assert main(["curves", str(scaled_run), "-o", str(plain)]) == 0
    from PIL import Image

    assert Image.open(png).size[1] > Image.open(plain).size[1]  # two more panels
    log = tmp_path / "eval.jsonl"
    log.write_text((scaled_run / "eval.jsonl").read_text())
    assert main(["curves", str(log), "-o", str(tmp_path / "x.png"), "--diagnostics"]) == 2
    assert "no config.yaml" in capsys.readouterr().err
