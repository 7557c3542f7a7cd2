import json
import shutil

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from bt_assembly.config import parse_yaml
from bt_assembly.errors import BtAssemblyError, ConfigError
from bt_assembly.learn.artefact import CompactPolicy
from bt_assembly.learn.checkpoints import latest_checkpoint, list_checkpoints
from bt_assembly.learn.curves import plot_training_curve, read_eval_log
from bt_assembly.learn.evaluation import evaluate
from bt_assembly.learn.presets import list_presets, load_preset, preset_path
from bt_assembly.learn.train import train
from bt_assembly.learn.train_config import TrainConfig

sbx = pytest.importorskip("sbx")

HISTORY = 2


class Reach(gym.Env):
    """Toy stand-in with the real spaces: drive a 2-D point to the origin with a[0:2].

    Observation (18 * l,) with the point in the first two entries; 20-step episodes;
    ``info["is_success"]`` at the end (within 0.2 of the origin).
    """

    def __init__(self, history_len: int = HISTORY, horizon: int = 20):
        self.horizon = horizon
        self.observation_space = spaces.Box(-10.0, 10.0, (18 * history_len,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (24,), np.float32)

    def _obs(self):
        o = np.zeros(self.observation_space.shape, np.float32)
        o[:2] = self.x
        return o

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.np_random.uniform(-1.0, 1.0, 2)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        self.x = np.clip(self.x + 0.2 * np.asarray(action[:2], float), -2.0, 2.0)
        self.t += 1
        d = float(np.linalg.norm(self.x))
        done = self.t >= self.horizon
        return self._obs(), -d, False, done, ({"is_success": d < 0.2} if done else {})


def small_config(**kw) -> TrainConfig:
    base = dict(env_id="toy/Reach-v0", total_steps=600, net_arch=(32, 32), batch_size=32,
                buffer_size=2000, learning_rate=1e-3, learning_starts=100, eval_every=200,
                eval_episodes=3, checkpoint_every=300, history_len=HISTORY)
    return TrainConfig(**(base | kw))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("train") / "run"
    result = train(small_config(), out, progress=False, make_env=Reach)
    return out, result


def test_outputs(run):
    out, res = run
    assert res.num_timesteps == 600 and res.resumed_from is None
    for name in ("config.yaml", "eval.jsonl", "best_model.zip", "best.json", "policy.npz"):
        assert (out / name).is_file(), name
    assert list((out / "tb").rglob("events.out.tfevents.*"))
    rows = read_eval_log(out / "eval.jsonl")
    assert [r["step"] for r in rows] == [200, 400, 600]
    assert all(0.0 <= r["success_rate"] <= 1.0 and r["episodes"] == 3 for r in rows)
    best = json.loads((out / "best.json").read_text())
    top = max(rows, key=lambda r: (r["success_rate"], r["mean_return"]))
    assert best["step"] == top["step"] == res.best_step
    assert TrainConfig.from_yaml(out / "config.yaml") == small_config()


def test_train_command_ends_with_a_summary_or_json(run, tmp_path, capsys, monkeypatch):
    """`bt-assembly train` ends with lines a person reads (not the TrainResult's repr), and
    with --json with one JSON object of the result on stdout, nothing else."""
    from bt_assembly.cli import main
    from bt_assembly.learn.cli import train_summary

    _, res = run
    text = train_summary(res)
    assert "TrainResult(" not in text and "PosixPath" not in text
    assert text.splitlines()[0].startswith("trained: 600 env steps in ")
    assert str(res.out_dir) in text
    assert f"best: step {res.best_step}, eval success" in text and str(res.policy_path) in text

    monkeypatch.setitem(gym.registry, "toy/Reach-v0",
                        gym.envs.registration.EnvSpec("toy/Reach-v0", entry_point=Reach))
    cfg = tmp_path / "toy.yaml"
    cfg.write_text("env_id: toy/Reach-v0\ntotal_steps: 200\nnet_arch: [16, 16]\n"
                   "batch_size: 32\nbuffer_size: 1000\nlearning_starts: 50\n"
                   f"eval_every: 100\neval_episodes: 2\ncheckpoint_every: 100\n"
                   f"history_len: {HISTORY}\n")
    out = tmp_path / "run"
    capsys.readouterr()
    assert main(["train", "--config", str(cfg), "--out", str(out), "--no-nominal",
                 "--json"]) == 0
    got = json.loads(capsys.readouterr().out)  # the whole of stdout is the one object
    assert got["num_timesteps"] == 200 and got["out_dir"] == str(out)
    assert got["policy_path"] == str(out / "policy.npz") and (out / "policy.npz").is_file()
    assert [r["step"] for r in got["evals"]] == [100, 200]
    assert got["interrupted"] is None and got["resume_command"] is None
    assert got["nominal"] is None and got["resumed_from"] is None
    assert set(got) >= {"best_step", "best_success_rate", "best_mean_return", "wall_s",
                        "best_model_path"}


def test_checkpoints(run):
    out, _ = run
    ckpts = list_checkpoints(out)
    assert [c.step for c in ckpts] == [300, 600]
    assert ckpts[0].replay_path is None and ckpts[1].replay_path is not None  # newest only
    assert all(c.config_path.is_file() for c in ckpts)
    assert not list(out.rglob("*.tmp"))


def test_reload_gives_identical_actions(run, tmp_path):
    out, _ = run
    model = sbx.SAC.load(out / "best_model.zip")
    model.save(tmp_path / "again.zip")
    again = sbx.SAC.load(tmp_path / "again.zip")
    pol = CompactPolicy.load(out / "policy.npz")
    assert pol.meta["best"]["step"] == json.loads((out / "best.json").read_text())["step"]
    assert pol.meta["train_config"]["net_arch"] == [32, 32]
    obs = np.random.default_rng(2).normal(0.0, 1.0, (20, 18 * HISTORY)).astype(np.float32)
    a1 = np.stack([model.predict(o, deterministic=True)[0] for o in obs])
    a2 = np.stack([again.predict(o, deterministic=True)[0] for o in obs])
    np.testing.assert_array_equal(a1, a2)
    assert np.max(np.abs(pol.act(obs) - a1)) < 1e-5


def test_resume_continues_the_step_count(run, tmp_path):
    src, _ = run
    out = tmp_path / "run"
    shutil.copytree(src, out)
    res = train(small_config(), out, steps=900, resume=True, progress=True, make_env=Reach)
    assert res.resumed_from == 600 and res.num_timesteps == 900
    assert [r["step"] for r in read_eval_log(out / "eval.jsonl")] == [200, 400, 600, 800, 900]
    assert latest_checkpoint(out).step == 900
    assert [c.step for c in list_checkpoints(out) if c.replay_path is not None] == [900]
    assert TrainConfig.from_yaml(out / "config.yaml").total_steps == 900
    png = plot_training_curve(out / "eval.jsonl", tmp_path / "curve.png", nominal_success=0.4)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000


def test_fresh_run_refuses_existing_dir_and_resume_checks(run, tmp_path):
    src, _ = run
    with pytest.raises(FileExistsError, match="resume=True"):
        train(small_config(), src, progress=False, make_env=Reach)
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        train(small_config(), tmp_path / "empty", resume=True, make_env=Reach)
    with pytest.raises(ConfigError, match=r"net_arch: \[32, 32\] -> \[64, 64\]"):
        train(small_config(net_arch=(64, 64)), src, steps=900, resume=True, make_env=Reach)


def test_unregistered_env_id_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="'nope/Nothing-v0' is not registered"):
        train(small_config(env_id="nope/Nothing-v0"), tmp_path / "x")


class _ZeroModel:
    def predict(self, obs, deterministic=True):
        return np.zeros(24, np.float32), None


class _Endless(Reach):
    def step(self, action):
        obs, r, _, _, _ = super().step(action)
        return obs, r, False, False, {}


def test_evaluate_fixed_seeds_and_errors():
    env = Reach()
    first = evaluate(_ZeroModel(), env, 4, seeds_base=10)
    assert first == evaluate(_ZeroModel(), env, 4, seeds_base=10)
    assert first != evaluate(_ZeroModel(), env, 4, seeds_base=20)
    with pytest.raises(BtAssemblyError, match="did not end within 50 steps"):
        evaluate(_ZeroModel(), _Endless(), 1, 0, max_steps=50)

    class NoSuccess(Reach):
        def step(self, action):
            obs, r, term, trunc, _ = super().step(action)
            return obs, r, term, trunc, {}

    assert evaluate(_ZeroModel(), NoSuccess(), 2, 0)["success_rate"] is None

    class SometimesSuccess(Reach):
        def step(self, action):
            obs, r, term, trunc, info = super().step(action)
            return obs, r, term, trunc, (info if self.x[0] > 0 else {})

    with pytest.raises(BtAssemblyError, match="only 1 of 2"):
        evaluate(_ZeroModel(), SometimesSuccess(), 2, seeds_base=1)

    class EndsAtReset(Reach):
        def reset(self, seed=None, options=None):
            obs, _ = super().reset(seed=seed)
            return obs, {"is_success": True}

        def step(self, action):
            raise AssertionError("an episode that ended at reset must not be stepped")

    res = evaluate(_ZeroModel(), EndsAtReset(), 3, 0)
    assert (res["success_rate"], res["mean_return"]) == (1.0, 0.0)


@pytest.mark.parametrize("text, error", [
    ("algo: sac\nlearning_rte: 0.001\n",
     r"c\.yaml:2: .*'learning_rte'.*did you mean 'learning_rate'"),
    ("algo: sac\nbatch_size: 0\n", r"c\.yaml:2: batch_size: 0 is out of range"),
    ("algo: ppo\n", r"c\.yaml:1: algo: 'ppo' is not one of"),
    ("gamma: 0.9\nnet_arch: [64, -1]\n", r"c\.yaml:2: net_arch: .*positive integers"),
    ("ent_coef: autoo\n", r"c\.yaml:1: ent_coef: .*did you mean 'auto'"),
    ("env_kwargs: {history_len: 3}\n", "top-level key 'history_len'"),
    ("algo: crossq\nenv_kwargs: {peak_force_weight: -2}\n",
     r"c\.yaml:2: env_kwargs: peak_force_weight -2 is not a finite number >= 0"),
    ("env_kwargs: {peak_force_free_n: lots}\n", r"env_kwargs: peak_force_free_n 'lots'"),
])
def test_config_yaml_errors_name_the_line_and_field(tmp_path, text, error):
    p = tmp_path / "c.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=error):
        TrainConfig.from_yaml(p)


def test_config_yaml_overrides_and_round_trip(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("ent_coef: 0.2\nenv_kwargs: {friction: 0.2}\n")
    cfg = TrainConfig.from_yaml(p, overrides={"seed": 3})
    assert (cfg.ent_coef, cfg.env_kwargs, cfg.seed) == (0.2, {"friction": 0.2}, 3)
    with pytest.raises(ConfigError, match="override: unknown key 'sed'"):
        TrainConfig.from_yaml(p, overrides={"sed": 3})
    with pytest.raises(ConfigError, match="gradient_steps"):
        TrainConfig(gradient_steps=0)
    assert TrainConfig.from_mapping(parse_yaml(cfg.to_yaml())) == cfg


def test_presets():
    assert {"paper", "fast"} <= set(list_presets())
    paper = load_preset("paper")
    assert paper == TrainConfig()  # the dataclass defaults are the paper's preset
    assert (paper.algo, paper.net_arch, paper.learning_rate, paper.batch_size,
            paper.buffer_size, paper.total_steps) == ("sac", (400, 400, 200), 1e-4, 400,
                                                      1_000_000, 250_000)
    fast = load_preset(preset_path("fast"), overrides={"total_steps": 1000})
    assert fast.algo == "crossq" and fast.total_steps == 1000
    with pytest.raises(ConfigError, match="unknown preset 'papr'.*did you mean 'paper'"):
        load_preset("papr")


def test_sigterm_stops_with_a_checkpoint_and_resume_continues(tmp_path, capsys):
    """A SIGTERM during learning (sent here from the first evaluation's hook) ends the run at
    that step with a checkpoint and the best policy written, and no further evaluation; a
    resume then continues from exactly that step to the target."""
    import os
    import signal

    out = tmp_path / "run"
    seen = []
    before = signal.getsignal(signal.SIGTERM)

    def hook(row):
        seen.append(row["step"])
        if len(seen) == 1:
            os.kill(os.getpid(), signal.SIGTERM)

    res = train(small_config(), out, progress=False, make_env=Reach, on_eval=hook)
    assert res.interrupted == "SIGTERM"
    assert 200 <= res.num_timesteps < 600
    assert seen == [200]  # no final evaluation after the stop
    ckpt = latest_checkpoint(out)
    assert ckpt.step == res.num_timesteps and ckpt.replay_path is not None
    assert (out / "policy.npz").is_file() and res.best_step == 200
    err = capsys.readouterr().err
    assert "[train] step 200/600: eval success" in err and "SIGTERM: stopping" in err
    assert "; best " in err and "at 200;" in err  # the best is updated before the line
    assert signal.getsignal(signal.SIGTERM) is before  # handler restored
    again = train(small_config(), out, resume=True, progress=False, make_env=Reach)
    assert again.resumed_from == res.num_timesteps and again.num_timesteps == 600
    assert again.interrupted is None
    assert [r["step"] for r in read_eval_log(out / "eval.jsonl")][-1] == 600


def test_curves_command_plots_several_runs(run, tmp_path, capsys):
    """`bt-assembly curves` draws runs given as directories or LABEL=eval.jsonl; a missing or
    malformed log is a one-line error with exit code 2, and nothing is written."""
    from bt_assembly.cli import main

    out, _ = run
    (out / "nominal.json").write_text(json.dumps({"success_rate": 0.5, "mean_return": -3.0}))
    png = tmp_path / "both.png"
    assert main(["curves", str(out), f"again={out / 'eval.jsonl'}", "-o", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"step": 1}\n')
    assert main(["curves", str(bad), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert "bad.jsonl:1: expected an object with 'step' and 'mean_return'" in err
    assert main(["curves", str(tmp_path / "none"), "-o", str(tmp_path / "x.png")]) == 2
    assert main(["curves", str(out), str(out), "-o", str(tmp_path / "x.png")]) == 2
    assert "given twice" in capsys.readouterr().err
    assert not (tmp_path / "x.png").exists()


def test_stop_on_an_eval_step_gets_that_eval_on_resume(tmp_path):
    """Stopped on the very step an evaluation falls due (before it ran), the resumed run
    evaluates that step first instead of skipping to the next multiple."""
    import os
    import signal

    out = tmp_path / "run"

    class StopAt(Reach):
        calls = 0

        def step(self, action):
            StopAt.calls += 1
            if StopAt.calls == 400:  # the training env's 400th step: eval 400 falls due
                os.kill(os.getpid(), signal.SIGTERM)
            return super().step(action)

    made = []

    def make():
        env = StopAt() if not made else Reach()
        made.append(env)
        return env

    res = train(small_config(), out, progress=False, make_env=make)
    assert res.interrupted == "SIGTERM" and res.num_timesteps == 400
    assert [r["step"] for r in read_eval_log(out / "eval.jsonl")] == [200]
    again = train(small_config(), out, resume=True, progress=False, make_env=Reach)
    assert [r["step"] for r in read_eval_log(out / "eval.jsonl")] == [200, 400, 600]
    assert again.num_timesteps == 600 and again.interrupted is None


def test_a_signal_ignored_at_start_stays_ignored():
    import signal

    from bt_assembly.learn.callbacks import StopOnSignal

    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with StopOnSignal({}):
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, old)


def test_eval_log_drops_a_torn_last_line_only(tmp_path):
    log = tmp_path / "eval.jsonl"
    log.write_text('{"step": 200, "mean_return": 1}\n{"step": 400, "mean_return": 2}\n{"st')
    with pytest.warns(UserWarning, match="torn last line"):
        assert [r["step"] for r in read_eval_log(log, drop_torn_tail=True)] == [200, 400]
    assert log.read_text() == '{"step": 200, "mean_return": 1}\n{"step": 400, "mean_return": 2}\n'
    log.write_text('{"step": 200, "mean_return": 1}\nnot json\n{"step": 600, "mean_return": 2}\n')
    with pytest.raises(ConfigError, match=r"eval\.jsonl:2: not a JSON line"):
        read_eval_log(log, drop_torn_tail=True)


# -- n_envs > 1: experience from several env processes (SubprocVecEnv, spawn) ------------------
def _evals(out):
    return [(r["step"], r["success_rate"], r["mean_return"])
            for r in read_eval_log(out / "eval.jsonl")]


@pytest.fixture(scope="module")
def run2(tmp_path_factory):
    out = tmp_path_factory.mktemp("train2") / "run"
    result = train(small_config(n_envs=2), out, progress=False, make_env=Reach)
    return out, result


def test_n_envs_2_writes_its_artefacts_in_env_steps(run2):
    out, res = run2
    assert res.num_timesteps == 600 and res.interrupted is None
    for name in ("config.yaml", "eval.jsonl", "best_model.zip", "best.json", "policy.npz"):
        assert (out / name).is_file(), name
    assert [s for s, _, _ in _evals(out)] == [200, 400, 600]  # env steps of both envs
    assert [c.step for c in list_checkpoints(out)] == [300, 600]
    assert TrainConfig.from_yaml(out / "config.yaml").n_envs == 2
    model = sbx.SAC.load(out / "checkpoints" / "step_000000600.zip")
    assert model.n_envs == 2 and model.num_timesteps == 600
    # the replay buffer holds 600 transitions, 300 rows of 2 envs
    model.load_replay_buffer(list_checkpoints(out)[-1].replay_path)
    assert model.replay_buffer.n_envs == 2 and model.replay_buffer.pos == 300
    pol = CompactPolicy.load(out / "policy.npz")
    assert pol.meta["train_config"]["n_envs"] == 2


def test_n_envs_2_same_seed_same_run(run2, tmp_path):
    """The envs' seeds follow the config seed (env i: seed + i): the same config gives the
    same evaluations; another seed another run."""
    out, _ = run2
    again = tmp_path / "again"
    train(small_config(n_envs=2), again, progress=False, make_env=Reach)
    assert _evals(again) == _evals(out)
    other = tmp_path / "other"
    train(small_config(n_envs=2, seed=1, total_steps=200), other, progress=False,
          make_env=Reach)
    assert _evals(other)[0] != _evals(out)[0]


def test_n_envs_2_resume_continues_and_repeats(run2, tmp_path):
    """A resume continues the step count with both envs; resuming the same checkpoint twice
    gives the same run (the RNGs are reseeded from the seed and the step)."""
    src, _ = run2
    runs = []
    for name in ("r1", "r2"):
        out = tmp_path / name
        shutil.copytree(src, out)
        res = train(small_config(n_envs=2), out, steps=900, resume=True, progress=False,
                    make_env=Reach)
        assert res.resumed_from == 600 and res.num_timesteps == 900
        assert [c.step for c in list_checkpoints(out)] == [300, 600, 900]
        runs.append(_evals(out))
    assert [s for s, _, _ in runs[0]] == [200, 400, 600, 800, 900]
    assert runs[0] == runs[1]
    with pytest.raises(ConfigError, match=r"n_envs: 2 -> 1"):
        train(small_config(), tmp_path / "r1", steps=1200, resume=True, make_env=Reach)


def test_n_envs_2_sigterm_and_a_group_sigint_leave_a_checkpoint(tmp_path):
    """SIGINT reaching the env worker processes too (a Ctrl-C goes to the whole process
    group) and SIGTERM to this one: the workers keep going, the run stops at that step with a
    checkpoint, and a resume finishes it."""
    import multiprocessing as mp
    import os
    import signal

    out = tmp_path / "run"
    seen = []

    def hook(row):
        seen.append(row["step"])
        if len(seen) == 1:
            workers = mp.active_children()
            assert len(workers) == 2
            for p in workers:
                os.kill(p.pid, signal.SIGINT)
                os.kill(p.pid, signal.SIGTERM)
            os.kill(os.getpid(), signal.SIGTERM)

    res = train(small_config(n_envs=2), out, progress=False, make_env=Reach, on_eval=hook)
    assert res.interrupted == "SIGTERM" and seen == [200]
    assert 200 <= res.num_timesteps < 600 and res.num_timesteps % 2 == 0
    ckpt = latest_checkpoint(out)
    assert ckpt.step == res.num_timesteps and ckpt.replay_path is not None
    assert not mp.active_children()  # the workers ended with the run
    again = train(small_config(n_envs=2), out, resume=True, progress=False, make_env=Reach)
    assert again.resumed_from == res.num_timesteps and again.num_timesteps == 600
    assert [s for s, _, _ in _evals(out)] == [200, 400, 600]


def test_n_envs_config_and_cli_errors(tmp_path, capsys):
    from bt_assembly.cli import main
    from bt_assembly.learn import cli as train_cli
    from bt_assembly.learn import train_config

    assert train_cli.MAX_ENVS == train_config.MAX_ENVS
    p = tmp_path / "c.yaml"
    p.write_text("algo: sac\nn_envs: 0\n")
    with pytest.raises(ConfigError, match=r"c\.yaml:2: n_envs: 0 is out of range"):
        TrainConfig.from_yaml(p)
    p.write_text("n_envs: two\n")
    with pytest.raises(ConfigError, match=r"c\.yaml:1: n_envs: "):
        TrainConfig.from_yaml(p)
    assert TrainConfig().n_envs == 1 and load_preset("fast").n_envs == 1
    for bad in ("0", "x", "257"):
        with pytest.raises(SystemExit) as exc:
            main(["train", "--config", "fast", "--n-envs", bad, "--out", str(tmp_path / "o")])
        assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--n-envs" in err and not (tmp_path / "o").exists()


# -- eval_async: evaluation in its own process on a snapshot of the model --------------------
def test_eval_async_gives_the_same_evaluations_and_best_model(run, tmp_path):
    """Evaluated in a separate process on snapshots, the run is the in-process run: the same
    rows, the same best step and the same best actor; no snapshot is left behind."""
    src, res_sync = run
    out = tmp_path / "async"
    res = train(small_config(eval_async=True), out, progress=False, make_env=Reach)
    assert _evals(out) == _evals(src)
    assert res.best_step == res_sync.best_step
    assert json.loads((out / "best.json").read_text()) == json.loads(
        (src / "best.json").read_text())
    obs = np.random.default_rng(3).normal(0.0, 1.0, (20, 18 * HISTORY)).astype(np.float32)
    np.testing.assert_array_equal(CompactPolicy.load(out / "policy.npz").act(obs),
                                  CompactPolicy.load(src / "policy.npz").act(obs))
    assert not (out / "eval_snapshots").exists()
    assert [c.step for c in list_checkpoints(out)] == [300, 600]


class SignalParentAt(Reach):
    """Reach whose first instance (of any process) to take its ``at``-th step sends SIGTERM
    to its parent process, once (an exclusive marker file)."""

    def __init__(self, marker, at, history_len=HISTORY):
        super().__init__(history_len)
        self.marker, self.at, self.n = marker, at, 0

    def step(self, action):
        import os
        import signal

        self.n += 1
        if self.n == self.at:
            try:
                fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                pass
            else:
                os.close(fd)
                os.kill(os.getppid(), signal.SIGTERM)
        return super().step(action)


def test_eval_async_with_n_envs_2_stops_and_resumes(run2, tmp_path):
    """A SIGTERM from a training env worker at its 300th step (env step 600 of both): the
    run stops there with a checkpoint, after recording the evaluations still under way in
    the evaluation process (200 and 400, the same as in-process); a resume finishes it."""
    import functools

    src, _ = run2
    out = tmp_path / "run"
    cfg = small_config(n_envs=2, eval_async=True, total_steps=1000)
    make = functools.partial(SignalParentAt, str(tmp_path / "signalled"), 300)
    res = train(cfg, out, progress=False, make_env=make)
    assert res.interrupted == "SIGTERM" and res.num_timesteps == 600
    assert latest_checkpoint(out).step == 600
    assert _evals(out) == _evals(src)[:2]  # the same evaluations, computed elsewhere
    again = train(cfg, out, resume=True, progress=False, make_env=make)
    assert again.num_timesteps == 1000 and again.interrupted is None
    assert [s for s, _, _ in _evals(out)] == [200, 400, 600, 800, 1000]
    assert not (out / "eval_snapshots").exists()
