"""TD3 training runs: every observation setup, epoch-end evaluation, resume, the experiment."""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from typing import ClassVar

import numpy as np
import pytest
from budgets_for_tests import TINY_TD3

pytest.importorskip("stable_baselines3")

from lidar_nav_envs import rl
from lidar_nav_envs.experiment import run_experiment, summarize_setup
from lidar_nav_envs.rl import AgentConfig, TrainingRunError, train_agent

TINY = TINY_TD3
ENCODER = "encoders_for_tests:ChunkMeanEncoder"


def rows(run_dir):
    with (run_dir / "evaluations.csv").open() as handle:
        return list(csv.DictReader(handle))


# The end-to-end encoders (range-encoder, image-encoder) back-propagate through a conv net per
# update: their budgets are cut to a handful of updates; the test checks the mechanics, not
# learning.
END_TO_END = dict(TINY, total_steps=150, epoch_steps=50, learning_starts=120, batch_size=8)


@pytest.mark.parametrize(
    ("observation", "encoder", "budget", "engine"),
    [
        ("latent", ENCODER, TINY, "batched"),
        ("latent", ENCODER, TINY, "sb3"),
        ("range-encoder", None, END_TO_END, "sb3"),
        ("oracle", None, TINY, "batched"),
        ("ranges", None, TINY, "batched"),
    ],
)
def test_each_setup_trains_and_evaluates_at_epoch_ends(
    observation, encoder, budget, engine, tmp_path
):
    config = AgentConfig(observation=observation, encoder=encoder, engine=engine, **budget)
    result = train_agent(config, tmp_path / "run", progress=False)
    saved = {"batched": "checkpoint.safetensors", "sb3": "model.zip"}[engine]
    assert (tmp_path / "run" / saved).exists()
    assert json.loads((tmp_path / "run" / "config.json").read_text())["engine"] == engine
    logged = rows(tmp_path / "run")
    epoch, total = budget["epoch_steps"], budget["total_steps"]
    assert [int(r["steps"]) for r in logged] == list(range(epoch, total + 1, epoch))
    assert result.steps == total and 0.0 <= result.final_success_rate <= 1.0
    refs = json.loads((tmp_path / "run" / "references.json").read_text())
    assert set(refs) == {"random", "pole-blind", "scripted-oracle"}
    assert (tmp_path / "run" / "learning_curve.png").exists()


@pytest.mark.slow
def test_image_setup_trains(tmp_path):
    config = AgentConfig(
        observation="image-encoder", encoder=None, **{**TINY, "batch_size": 4, "total_steps": 200}
    )
    train_agent(config, tmp_path / "run", progress=False)
    assert len(rows(tmp_path / "run")) == 2


@pytest.mark.parametrize("engine", ["batched", "sb3"])
def test_resume_continues_the_curve(engine, tmp_path, monkeypatch):
    config = AgentConfig(
        observation="oracle", encoder=None, engine=engine, **{**TINY, "total_steps": 400}
    )
    calls = {"n": 0}
    original = rl.runs.plot_learning_curve

    def crash_after_two(*args, **kwargs):
        original(*args, **kwargs)
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt

    monkeypatch.setattr(rl.runs, "plot_learning_curve", crash_after_two)
    with pytest.raises(KeyboardInterrupt):
        train_agent(config, tmp_path / "run", progress=False)
    monkeypatch.setattr(rl.runs, "plot_learning_curve", original)
    assert [int(r["steps"]) for r in rows(tmp_path / "run")] == [100, 200]
    train_agent(config, tmp_path / "run", resume=True, progress=False, trust_pickle=True)
    logged = rows(tmp_path / "run")
    assert [int(r["steps"]) for r in logged] == [100, 200, 300, 400]
    assert [int(r["epoch"]) for r in logged] == [1, 2, 3, 4]


@pytest.mark.parametrize("engine", ["batched", "sb3"])
def test_a_resumed_run_trains_on_to_a_new_budget_and_nothing_else_may_change(engine, tmp_path):
    config = AgentConfig(
        observation="oracle", encoder=None, engine=engine, **{**TINY, "total_steps": 200}
    )
    train_agent(config, tmp_path / "run", progress=False)
    longer = replace(config, total_steps=300)
    assert rl.holds_this_run(longer, tmp_path / "run")
    train_agent(longer, tmp_path / "run", resume=True, progress=False, trust_pickle=True)
    assert [int(r["steps"]) for r in rows(tmp_path / "run")] == [100, 200, 300]
    with pytest.raises(TrainingRunError, match="another configuration"):
        train_agent(replace(longer, batch_size=16), tmp_path / "run", resume=True, progress=False)


@pytest.mark.parametrize("engine", ["batched", "sb3"])
def test_resuming_from_a_budget_between_epoch_ends_keeps_every_epoch_end(engine, tmp_path):
    """Regression: 300 steps with epochs of 200, resumed to 900, evaluated at 200, 300, 600,
    800, 900 (400 skipped). Now at the epoch ends and the last step, as an uninterrupted run
    to 900 (here a tenth of those budgets): the earlier budget's final evaluation gives way."""
    budget = {**TINY, "epoch_steps": 20, "learning_starts": 20, "total_steps": 30}
    config = AgentConfig(observation="oracle", encoder=None, engine=engine, **budget)
    train_agent(config, tmp_path / "run", progress=False)
    assert [int(r["steps"]) for r in rows(tmp_path / "run")] == [20, 30]
    longer = replace(config, total_steps=90)
    train_agent(longer, tmp_path / "run", resume=True, progress=False, trust_pickle=True)
    logged = rows(tmp_path / "run")
    assert [int(r["steps"]) for r in logged] == [20, 40, 60, 80, 90]
    assert [int(r["epoch"]) for r in logged] == [1, 2, 3, 4, 5]


def test_bad_arguments_fail_before_training(tmp_path):
    with pytest.raises(ValueError, match="not registered"):
        AgentConfig(env_id="SimpleRom-v0")
    with pytest.raises(ValueError, match="needs an encoder"):
        AgentConfig(observation="latent", encoder=None)
    with pytest.raises(ValueError, match="observation"):
        AgentConfig(observation="pixels")

    class ClutteredEncoder:
        input_kind, latent_dim = "ranges", 4
        metadata: ClassVar[dict] = {"dataset": {"env_id": "ClutteredRoom-v0"}}

        def encode(self, x):
            return np.zeros((len(x), 4), np.float32), np.zeros((len(x), 4), np.float32)

    import sys

    sys.modules[__name__].ClutteredEncoder = ClutteredEncoder
    config = AgentConfig(observation="latent", encoder=f"{__name__}:ClutteredEncoder", **TINY)
    with pytest.raises(TrainingRunError, match="ClutteredRoom-v0"):
        train_agent(config, tmp_path / "run", progress=False)
    assert not (tmp_path / "run" / "evaluations.csv").exists()
    with pytest.raises(TrainingRunError, match="latent_dim=5"):
        train_agent(
            AgentConfig(observation="latent", encoder=ENCODER, latent_dim=5, **TINY),
            tmp_path / "mismatch",
            progress=False,
        )
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "file").write_text("x")
    with pytest.raises(TrainingRunError, match="not empty"):
        train_agent(
            AgentConfig(observation="oracle", encoder=None, **TINY),
            tmp_path / "busy",
            progress=False,
        )


def test_summary_counts_solving_and_forgetting():
    summary = summarize_setup(
        [[0.2, 0.95, 0.5, 1.0, 0.3, 0.9], [0.1, 0.2, 0.3]], [[0, 1, 0, 1, 0, 0.9], [0, 0, 0.1]]
    )
    assert summary["epochs_until_solved"] == [2, None]
    assert summary["forgetting_drops"] == [2, 0]
    assert summary["seeds_solved"] == 1
    assert summary["final_reward_mean"] == pytest.approx(0.5)
    assert summary["final_success"] == [0.9, 0.3]
    # the last five epochs of the first seed, all three of the second
    assert summary["late_success"] == pytest.approx([(0.95 + 0.5 + 1.0 + 0.3 + 0.9) / 5, 0.2])


def test_a_setup_is_compared_with_the_learned_control_at_its_own_steps():
    from lidar_nav_envs.experiment import LATE_EPOCHS, against_control

    def curve(setup, seed, successes):
        return [
            {"setup": setup, "seed": seed, "steps": 100 * (i + 1), "success_rate": x}
            for i, x in enumerate(successes)
        ]

    rows = []
    for seed in range(3):  # the control: 0.2 for 10 epochs, then 0.6 (it learns to explore)
        rows += curve("learned-pole-blind", seed, [0.2 + 0.01 * seed] * 10 + [0.6] * 10)
        rows += curve("short", seed, [0.8 + 0.01 * seed] * 10)  # half the control's budget
        rows += curve("blind-too", seed, [0.2 + 0.01 * (2 - seed)] * 10)
    short = against_control(rows, "short")
    assert short["steps"] == [100 * n for n in range(10 - LATE_EPOCHS + 1, 11)]
    assert short["difference"] == pytest.approx(0.6)  # against 0.2, not the control's 0.6
    assert short["welch_p"] < 0.001
    same = against_control(rows, "blind-too")
    assert same["difference"] == pytest.approx(0.0, abs=1e-12) and same["welch_p"] > 0.5


def test_experiment_with_two_setups_and_two_seeds(tmp_path):
    setups = {
        "oracle": {"observation": "oracle", "encoder": None},
        "chunks": {"observation": "latent", "encoder": ENCODER},
    }
    base = AgentConfig(**{**TINY, "total_steps": 200})
    summary = run_experiment(
        tmp_path, setups=setups, seeds=(0, 1), base=base, workers=2, progress=False
    )
    assert set(summary) == {"oracle", "chunks"} and summary["oracle"]["seeds"] == 2
    for name in ("curves.csv", "curves.png", "summary.md", "summary.json", "experiment.json"):
        assert (tmp_path / name).exists(), name
    with (tmp_path / "curves.csv").open() as handle:
        curve = list(csv.DictReader(handle))
    assert len(curve) == 2 * 2 * 2  # setups x seeds x epochs


def test_the_experiments_default_is_fast_and_has_the_learned_control(monkeypatch, tmp_path):
    """``lidar-nav experiment`` with no --setups: the pole latent, its learned control and the
    paper's two VAEs, all on the batched engine (no-pretraining only when named)."""
    from lidar_nav_envs import experiment
    from lidar_nav_envs.cli import main

    assert experiment.LEARNED_CONTROL in experiment.DEFAULT_SETUPS
    assert "no-pretraining" not in experiment.DEFAULT_SETUPS
    for name in experiment.DEFAULT_SETUPS:
        config = experiment.setup_config(AgentConfig(), experiment.SETUPS[name])
        assert config.engine == "batched", name
    chosen = {}

    def planned(out, *, setups, **kwargs):
        chosen.update(setups)
        raise SystemExit(0)

    monkeypatch.setattr(experiment, "run_experiment", planned)
    with pytest.raises(SystemExit):
        main(["experiment", "--seeds", "3", "--out", str(tmp_path), "--no-fast-cpu"])
    assert tuple(chosen) == experiment.DEFAULT_SETUPS


def test_goal_beside_the_latent(tmp_path):
    config = AgentConfig(
        observation="latent", encoder=ENCODER, goal_in_observation=True, engine="sb3", **TINY
    )
    train_agent(config, tmp_path / "run", progress=False)
    from stable_baselines3 import TD3

    model = TD3.load(tmp_path / "run" / "model.zip")
    assert set(model.observation_space.spaces) == {"latent", "goal"}


def test_goal_beside_the_end_to_end_encoder(tmp_path):
    """With goal_in_observation the untrained encoder reads the scan and the goal is appended."""
    config = AgentConfig(
        observation="range-encoder", encoder=None, goal_in_observation=True, **END_TO_END
    )
    train_agent(config, tmp_path / "run", progress=False)
    from stable_baselines3 import TD3

    model = TD3.load(tmp_path / "run" / "model.zip")
    assert set(model.observation_space.spaces) == {"scan", "goal"}
    assert model.policy.actor.features_extractor.features_dim == 16 + 2

    # The encoder it learned, as an encoder of the protocol: the actor's features without the goal
    import torch

    from lidar_nav_envs.encoders import resolve_encoder
    from lidar_nav_envs.models import TorchEncoder

    encoder = resolve_encoder(rl.load_agent_encoder(tmp_path / "run"))
    assert (encoder.input_kind, encoder.latent_dim, encoder.num_beams) == ("ranges", 16, 1080)
    assert encoder.metadata["steps"] == END_TO_END["total_steps"]
    scans = np.random.default_rng(0).uniform(0.0, 10.0, (3, 1080)).astype(np.float32)
    mean, std = encoder.encode(scans)
    extractor = model.policy.actor.features_extractor.eval()
    goal = torch.zeros(3, 2)
    with torch.no_grad():
        features = extractor({"scan": torch.from_numpy(scans), "goal": goal}).numpy()
    np.testing.assert_allclose(mean, features[:, :16], rtol=1e-5, atol=1e-5)
    assert std.shape == (3, 16) and np.all(std > 0)
    # TD3's updates changed it: the encoder it started from (rebuilt from the config) differs
    initial = rl.load_agent_encoder(tmp_path / "run", initial=True)
    assert initial.input_kind == "ranges" and initial.latent_dim == 16
    assert not np.allclose(TorchEncoder(initial).encode(scans)[0], mean)


def test_the_initial_encoder_of_an_end_to_end_run_is_the_one_it_started_from(tmp_path):
    """Rebuilt from the config alone, it equals the saved encoder of a run that never updated."""
    import torch

    still = AgentConfig(
        observation="range-encoder", encoder=None, **dict(END_TO_END, learning_starts=10_000)
    )
    train_agent(still, tmp_path / "still", progress=False)
    trained = rl.load_agent_encoder(tmp_path / "still")
    initial = rl.load_agent_encoder(tmp_path / "still", initial=True)
    assert initial.name == f"{tmp_path.name}/still/initial" and initial.metadata["steps"] == 0
    for a, b in zip(trained.state_dict().values(), initial.state_dict().values(), strict=True):
        torch.testing.assert_close(a, b)


def test_only_an_agent_that_trained_its_own_encoder_has_one_to_load(tmp_path):
    with pytest.raises(TrainingRunError, match=r"no config\.json"):
        rl.load_agent_encoder(tmp_path)
    (tmp_path / "config.json").write_text(json.dumps({"model": "image", "latent_dim": 16}))
    with pytest.raises(TrainingRunError, match=r"records no observation.*export-vae"):
        rl.load_agent_encoder(tmp_path)
    latent = AgentConfig(encoder="range-vae-simple-k16")
    (tmp_path / "config.json").write_text(json.dumps(rl.recorded_config(latent)))
    with pytest.raises(TrainingRunError, match=r"'range-vae-simple-k16'.*range-encoder"):
        rl.load_agent_encoder(tmp_path)
    end_to_end = AgentConfig(observation="range-encoder", encoder=None)
    (tmp_path / "config.json").write_text(json.dumps(rl.recorded_config(end_to_end)))
    with pytest.raises(TrainingRunError, match=r"no policy\.safetensors yet"):
        rl.load_agent_encoder(tmp_path)
    from lidar_nav_envs.encoders import resolve_encoder

    with pytest.raises(ValueError, match=r"is a run folder.*load_agent_encoder"):
        resolve_encoder(str(tmp_path))


def test_importing_rl_imports_neither_torch_nor_stable_baselines3():
    import subprocess
    import sys

    code = (
        "import sys, lidar_nav_envs.rl, lidar_nav_envs.experiment; "
        "print(sorted(m for m in ('torch', 'stable_baselines3') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_the_engine_is_resolved_and_recorded():
    assert AgentConfig(observation="oracle", encoder=None).engine == "batched"
    assert AgentConfig(observation="range-encoder", encoder=None).engine == "sb3"
    assert AgentConfig(observation="oracle", encoder=None, engine="sb3").engine == "sb3"
    with pytest.raises(ValueError, match="end to end: use engine='sb3'"):
        AgentConfig(observation="range-encoder", encoder=None, engine="batched")
    with pytest.raises(ValueError, match="engine must be one of"):
        AgentConfig(engine="jax")
    assert AgentConfig(num_envs=8, gradient_steps=4).utd_ratio == 0.5


def test_a_run_recorded_before_the_engines_is_a_stable_baselines3_run(tmp_path):
    config = AgentConfig(
        observation="oracle", encoder=None, engine="sb3", num_envs=4, gradient_steps=4
    )
    old = rl.recorded_config(config)
    del old["engine"], old["gradient_steps"]  # what config.json held before the engines
    (tmp_path / "config.json").write_text(json.dumps(old))
    assert rl.holds_this_run(config, tmp_path)
    assert not rl.holds_this_run(replace(config, engine="batched"), tmp_path)
    assert not rl.holds_this_run(replace(config, gradient_steps=2), tmp_path)


def test_experiment_stacks_a_setups_seeds_and_stacks_seeds_added_later(tmp_path):
    from lidar_nav_envs import experiment

    setups = {
        "oracle": {"observation": "oracle", "encoder": None},
        "e2e": {"observation": "range-encoder", "encoder": None},
    }
    tasks = experiment.plan(setups, [0, 1], AgentConfig(), tmp_path)
    assert [(t.setup, t.seeds) for t in tasks] == [("oracle", (0, 1)), ("e2e", (0,)), ("e2e", (1,))]
    assert tasks[0].run_dir == str(tmp_path / "oracle" / "engine-seeds-0-1")
    assert tasks[1].run_dir == tasks[1].seed_dirs[0] == str(tmp_path / "e2e" / "seed-0")
    stack = tmp_path / "oracle" / "engine-seeds-0-1"
    stack.mkdir(parents=True)
    (stack / "engine.json").write_text(json.dumps({"seeds": [0, 1]}))
    again = experiment.plan({"oracle": setups["oracle"]}, [0, 1, 2], AgentConfig(), tmp_path)
    assert [t.seeds for t in again] == [(0, 1), (2,)]
    assert again[1].run_dir == str(tmp_path / "oracle" / "engine-seeds-2")


def test_a_seed_starts_the_same_alone_and_in_a_stack(tmp_path):
    """Over a short run a seed trains identically alone and stacked with another (a batched
    matmul over another number of seeds may round differently, so long runs drift apart)."""
    config = AgentConfig(observation="oracle", encoder=None, **TINY)
    alone = train_agent(replace(config, seed=1), tmp_path / "alone", progress=False)
    stacked = rl.train_agents(config, [0, 1], tmp_path / "stack", progress=False)
    timing = ("wall_seconds", "steps_per_second")

    def curve(folder):
        return [{k: v for k, v in row.items() if k not in timing} for row in rows(folder)]

    assert curve(tmp_path / "alone") == curve(tmp_path / "stack" / "seed-1")
    assert alone.final_success_rate == stacked[1].final_success_rate
    from safetensors.torch import load_file

    single = load_file(tmp_path / "alone" / "checkpoint.safetensors")
    stack = load_file(tmp_path / "stack" / "checkpoint.safetensors")
    for name in ("actor.0", "actor.5", "replay.rewards"):
        np.testing.assert_allclose(single[name][0].numpy(), stack[name][1].numpy(), atol=1e-5)
    assert not np.allclose(stack["actor.0"][0].numpy(), stack["actor.0"][1].numpy())
    for k in (0, 1):
        recorded = json.loads((tmp_path / "stack" / f"seed-{k}" / "config.json").read_text())
        assert recorded["seed"] == k
        assert (tmp_path / "stack" / f"seed-{k}" / "learning_curve.png").exists()


def test_the_image_encoder_reads_the_occupancy_image_as_0_and_1(monkeypatch):
    import torch

    from lidar_nav_envs.rl.envs import make_vec_env
    from lidar_nav_envs.rl.sb3 import build_agent

    config = AgentConfig(observation="image-encoder", encoder=None, **{**TINY, "num_envs": 1})
    venv = make_vec_env(config)
    agent = build_agent(config, venv, device="cpu")
    seen = []
    extractor = agent.actor.features_extractor
    monkeypatch.setattr(
        extractor.vae, "encode", lambda x: (seen.append(x), (x.flatten(1)[:, :16],) * 2)[1]
    )
    observation = venv.reset()
    tensor, _ = agent.policy.obs_to_tensor(observation)
    agent.actor.extract_features(tensor, extractor)
    images = seen[0]
    assert images.max() == 1.0 and set(torch.unique(images).tolist()) <= {0.0, 1.0}
    venv.close()


def test_an_encoder_that_does_not_load_is_refused_before_any_folder_is_written(tmp_path):
    """The batched engine resolves the encoder first: a failed start leaves nothing that a
    second start would have to resume (it refused "is not empty" before)."""
    config = AgentConfig(observation="latent", encoder="no-such-model", **TINY)
    with pytest.raises(KeyError, match="bundled models"):
        rl.train_agents(config, [0, 1], tmp_path / "stack", progress=False)
    assert not list(tmp_path.rglob("config.json"))
