"""The TD3 engine (lidar_nav_envs.td3) against stable-baselines3's TD3 as lidar-nav train builds
it: the same networks and settings, the same optimum on a bandit, seeding, resume, evaluation."""

from __future__ import annotations

import functools
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")
pytest.importorskip("safetensors")

from lidar_nav_envs.episodes import EVALUATION_COLUMNS, evaluate  # noqa: E402
from lidar_nav_envs.io import read_csv_rows  # noqa: E402
from lidar_nav_envs.rl import (  # noqa: E402
    AgentConfig,
    build_agent,
    make_vec_env,
)
from lidar_nav_envs.td3 import (  # noqa: E402
    EngineRunError,
    Schedule,
    TD3Config,
    seed_dir,
    train_seeds,
)
from lidar_nav_envs.td3.learner import StackedTD3  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from td3_bandit import BEST_ACTION, Bandit  # noqa: E402

ORACLE = functools.partial(gym.make, "SimpleRoom-v0", observation="oracle", backend="analytic")
TINY = TD3Config(num_envs=4, batch_size=16, learning_starts=20, gradient_steps=1, buffer_size=1_000)
SHORT = Schedule(total_steps=120, epoch_steps=40, eval_episodes=2)


def _sb3_agent(**fields):
    config = replace(AgentConfig(observation="oracle", encoder=None), **fields)
    venv = make_vec_env(config)
    return config, build_agent(config, venv)


def _layers(module):
    return [
        (type(m).__name__, getattr(m, "in_features", None), getattr(m, "out_features", None))
        for m in module
    ]


def test_same_networks_and_settings_as_stable_baselines3():
    config, sb3 = _sb3_agent()
    engine = TD3Config()
    learner = StackedTD3(10, 2, engine, [torch.Generator().manual_seed(0)])
    actor = _layers(sb3.actor.mu)
    assert actor == [
        ("Linear", 10, 128),
        ("ReLU", None, None),
        ("Linear", 128, 128),
        ("ReLU", None, None),
        ("Linear", 128, 2),
        ("Tanh", None, None),
    ]
    assert learner.actor.sizes == (10, 128, 128, 2)
    assert len(sb3.critic.q_networks) == 2
    for q in sb3.critic.q_networks:
        assert _layers(q) == [
            ("Linear", 12, 128),
            ("ReLU", None, None),
            ("Linear", 128, 128),
            ("ReLU", None, None),
            ("Linear", 128, 1),
        ]
    assert learner.critic.sizes == (12, 128, 128, 1) and learner.critic.stacks == 2
    assert (sb3.policy_delay, sb3.target_policy_noise, sb3.target_noise_clip) == (
        engine.policy_delay,
        engine.target_policy_noise,
        engine.target_noise_clip,
    )
    assert (sb3.tau, sb3.gamma, sb3.learning_rate, sb3.batch_size, sb3.learning_starts) == (
        engine.tau,
        engine.gamma,
        engine.learning_rate,
        engine.batch_size,
        engine.learning_starts,
    )
    assert sb3.buffer_size == engine.buffer_size
    assert sb3.gradient_steps / (sb3.train_freq.frequency * config.num_envs) == engine.utd_ratio
    np.testing.assert_allclose(sb3.action_noise._sigma, engine.action_noise)


def test_engine_actor_computes_what_the_sb3_actor_computes():
    """The engine's weights put into SB3's actor give the same actions, box scaling included."""
    _, sb3 = _sb3_agent()
    learner = StackedTD3(10, 2, TD3Config(), [torch.Generator().manual_seed(3)])
    linears = [m for m in sb3.actor.mu if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for linear, (weight, bias) in zip(linears, learner.actor.member_layers(0), strict=True):
            linear.weight.copy_(weight)
            linear.bias.copy_(bias)
    observations = np.random.default_rng(0).uniform(-3, 3, size=(7, 10)).astype(np.float32)
    sb3_actions, _ = sb3.predict(observations, deterministic=True)
    engine_actions = learner.act(observations[None])[0] * 2.0  # the +-2 m box
    np.testing.assert_allclose(engine_actions, sb3_actions, atol=1e-5)


def test_bad_configurations_are_refused_by_name():
    with pytest.raises(ValueError, match="batch_size"):
        TD3Config(batch_size=0)
    with pytest.raises(ValueError, match="net_arch"):
        TD3Config(net_arch=())
    with pytest.raises(ValueError, match="epoch_steps"):
        Schedule(epoch_steps=0)
    with pytest.raises(EngineRunError, match="distinct"):
        train_seeds(ORACLE, "/nonexistent-run", seeds=[1, 1])


BANDIT_TD3 = {"batch_size": 64, "learning_starts": 200, "learning_rate": 1e-3}


def _bandit_error(action) -> float:
    return float(np.max(np.abs(np.asarray(action).reshape(-1) - BEST_ACTION)))


@pytest.mark.slow
def test_both_engines_learn_the_bandit_optimum(tmp_path):
    from stable_baselines3.common.vec_env import DummyVecEnv

    config = AgentConfig(observation="oracle", encoder=None, total_steps=2_000, **BANDIT_TD3)
    sb3 = build_agent(config, DummyVecEnv([Bandit] * config.num_envs))
    sb3.learn(config.total_steps)
    sb3_action, _ = sb3.predict(np.ones((1, 1), dtype=np.float32), deterministic=True)
    train_seeds(
        Bandit,
        tmp_path,
        seeds=[0, 1],
        td3=TD3Config(**BANDIT_TD3),
        schedule=Schedule(total_steps=2_000, epoch_steps=2_000, eval_episodes=1),
    )
    actions = _checkpoint_actions(tmp_path, np.ones((2, 1, 1), dtype=np.float32)) * 2.0
    assert _bandit_error(sb3_action) < 0.15
    for action in actions:
        assert _bandit_error(action) < 0.15


def test_engine_learns_the_bandit_optimum_quickly(tmp_path):
    td3 = TD3Config(batch_size=32, learning_starts=100, num_envs=4, gradient_steps=4)
    train_seeds(
        Bandit,
        tmp_path,
        seeds=[5],
        td3=td3,
        schedule=Schedule(total_steps=800, epoch_steps=800, eval_episodes=1),
    )
    action = _checkpoint_actions(tmp_path, np.ones((1, 1, 1), dtype=np.float32))[0] * 2.0
    assert _bandit_error(action) < 0.25


def _checkpoint_tensors(run_dir) -> dict:
    from safetensors.torch import load_file

    return load_file(str(Path(run_dir) / "checkpoint.safetensors"))


def _checkpoint_actions(run_dir, observations: np.ndarray, tensors=None) -> np.ndarray:
    """Scaled deterministic actions of the checkpoint's actors, ``(seeds, n, 2)``."""
    tensors = tensors or _checkpoint_tensors(run_dir)
    x = torch.as_tensor(observations)
    layers = sorted(int(k.split(".")[1]) for k in tensors if k.startswith("actor."))
    pairs = [(tensors[f"actor.{i}"], tensors[f"actor.{i + 1}"]) for i in layers[::2]]
    for j, (weight, bias) in enumerate(pairs):
        x = torch.baddbmm(bias, x, weight)
        if j < len(pairs) - 1:
            x = torch.relu(x)
    return torch.tanh(x).numpy()


RUN_SCRIPT = """
import functools, sys
import gymnasium as gym
import lidar_nav_envs
from lidar_nav_envs.td3 import Schedule, TD3Config, train_seeds
make = functools.partial(gym.make, "SimpleRoom-v0", observation="oracle", backend="analytic")
td3 = TD3Config(batch_size=16, learning_starts=40, gradient_steps=1, buffer_size=1_000)
seeds = [int(s) for s in sys.argv[2].split(",")]
train_seeds(make, sys.argv[1], seeds=seeds, td3=td3,
            schedule=Schedule(total_steps=120, epoch_steps=40, eval_episodes=2))
"""


def _run_in_process(run_dir: Path, seeds: str) -> None:
    subprocess.run([sys.executable, "-c", RUN_SCRIPT, str(run_dir), seeds], check=True, timeout=300)


def _curve(run_dir: Path, seed: int) -> list[tuple[str, ...]]:
    rows = read_csv_rows(seed_dir(run_dir, seed) / "evaluations.csv")
    return [
        (r["epoch"], r["steps"], r["mean_reward"], r["success_rate"], r["collision_rate"])
        for r in rows
    ]


def test_same_seed_same_curve_in_two_processes_and_seeds_differ(tmp_path):
    _run_in_process(tmp_path / "a", "0,1")
    _run_in_process(tmp_path / "b", "0,1")
    a, b = _checkpoint_tensors(tmp_path / "a"), _checkpoint_tensors(tmp_path / "b")
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    assert _curve(tmp_path / "a", 0) == _curve(tmp_path / "b", 0)
    assert _curve(tmp_path / "a", 1) == _curve(tmp_path / "b", 1)
    assert len(_curve(tmp_path / "a", 0)) == 3
    # Seeds differ: their weights, their replayed experience.
    assert not torch.equal(a["actor.0"][0], a["actor.0"][1])
    assert not torch.equal(a["replay.observations"][0], a["replay.observations"][1])
    assert set(read_csv_rows(seed_dir(tmp_path / "a", 0) / "evaluations.csv")[0]) == set(
        EVALUATION_COLUMNS
    )


def test_engine_evaluation_plays_the_episodes_of_agents_evaluate(tmp_path):
    train_seeds(ORACLE, tmp_path, seeds=[2, 7], td3=TINY, schedule=SHORT)
    env = ORACLE()
    tensors = _checkpoint_tensors(tmp_path)
    for k, seed in enumerate((2, 7)):

        def agent(observation, env=None, k=k):
            x = np.asarray(observation, dtype=np.float32)[None, None].repeat(2, axis=0)
            return _checkpoint_actions(tmp_path, x, tensors)[k, 0] * 2.0

        ev = evaluate(agent, env, episodes=SHORT.eval_episodes, seed=SHORT.eval_seed)
        last = read_csv_rows(seed_dir(tmp_path, seed) / "evaluations.csv")[-1]
        assert float(last["success_rate"]) == pytest.approx(ev.success_rate)
        assert float(last["mean_reward"]) == pytest.approx(ev.mean_reward, abs=1e-4)
        assert float(last["collision_rate"]) == pytest.approx(ev.collision_rate)


class _Killed(Exception):
    pass


def _dying_env(after_steps: int):
    """An env factory whose envs together raise after ``after_steps`` training steps."""
    count = [0]

    class Dying(gym.Wrapper):
        def step(self, action):
            count[0] += 1
            if count[0] > after_steps:
                raise _Killed
            return super().step(action)

    return lambda: Dying(ORACLE())


def test_resume_after_a_kill_continues_the_curve(tmp_path):
    # 2 seeds x 4 envs: 8 env.step calls per vector step; the kill falls inside epoch 2.
    with pytest.raises(_Killed):
        train_seeds(
            _dying_env(8 * 15 + SHORT.eval_episodes * 2 * 20),
            tmp_path,
            seeds=[0, 1],
            td3=TINY,
            schedule=SHORT,
        )
    before = _curve(tmp_path, 0)
    killed = _checkpoint_tensors(tmp_path)
    assert [row[1] for row in before] == ["40"]
    with pytest.raises(EngineRunError, match="holds a run already"):
        train_seeds(ORACLE, tmp_path, seeds=[0, 1], td3=TINY, schedule=SHORT)
    with pytest.raises(EngineRunError, match="another configuration"):
        train_seeds(
            ORACLE,
            tmp_path,
            seeds=[0, 1],
            td3=replace(TINY, batch_size=8),
            schedule=SHORT,
            resume=True,
        )
    result = train_seeds(ORACLE, tmp_path, seeds=[0, 1], td3=TINY, schedule=SHORT, resume=True)
    after = _curve(tmp_path, 0)
    assert after[:1] == before
    assert [row[:2] for row in after] == [("1", "40"), ("2", "80"), ("3", "120")]
    assert result.steps == 120
    final = _checkpoint_tensors(tmp_path)
    # The learner went on from the checkpoint: every update counted once, the replay kept.
    updates = (SHORT.total_steps - TINY.learning_starts) // TINY.num_envs * TINY.gradient_steps
    assert int(final["updates"][0]) == updates
    assert int(killed["updates"][0]) == (40 - TINY.learning_starts) // TINY.num_envs
    assert killed["replay.observations"].shape[:2] == (2, 40)
    assert torch.equal(final["replay.observations"][:, :40], killed["replay.observations"])
    assert final["replay.observations"].shape[:2] == (2, 120)


def test_dict_observations_train_through_the_vector_env(tmp_path):
    """Scan and goal as a Dict: the vector env batches it per key; resets and autoresets
    alike give the networks one row per env (regression: the reset batch reached the
    batcher as a dict of arrays)."""
    ranges_and_goal = functools.partial(
        gym.make, "SimpleRoom-v0", observation="ranges", goal_in_observation=True
    )
    result = train_seeds(ranges_and_goal, tmp_path, seeds=[0, 1], td3=TINY, schedule=SHORT)
    assert result.steps == SHORT.total_steps
    for seed in (0, 1):
        rows = read_csv_rows(seed_dir(tmp_path, seed) / "evaluations.csv")
        assert [int(r["steps"]) for r in rows] == [40, 80, 120]


def _native(**kwargs):
    """One seed's training envs as the native vector env, SAME_STEP autoreset."""

    def make(num_envs):
        return gym.make_vec(
            "SimpleRoom-v0",
            num_envs=num_envs,
            vectorization_mode="vector_entry_point",
            autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
            **kwargs,
        )

    return make


def _same_run(a: Path, b: Path) -> bool:
    ta, tb = _checkpoint_tensors(a), _checkpoint_tensors(b)
    same = ta.keys() == tb.keys() and all(torch.equal(ta[k], tb[k]) for k in ta)
    return same and all(_curve(a, s) == _curve(b, s) for s in (0, 1))


def test_the_native_vector_env_trains_as_sync_vector_envs_without_noise(tmp_path):
    """Noise off: the same run (checkpoint, curves) on the native vector env as on the default
    SyncVectorEnv, Dict observations through the batched ranges wrapper (final observations
    included). Noise on: another run, reproducible."""
    from conftest import NOISELESS

    kwargs = {"observation": "ranges", "goal_in_observation": True}
    for lidar, name in ((NOISELESS, "noiseless"), (None, "noisy")):
        env_kwargs = {**kwargs, "lidar": lidar}
        make_env = functools.partial(gym.make, "SimpleRoom-v0", backend="analytic", **env_kwargs)
        for run in ("sync", "native", "native-again"):
            train_seeds(
                make_env,
                tmp_path / name / run,
                seeds=[0, 1],
                td3=TINY,
                schedule=SHORT,
                make_vector_env=None if run == "sync" else _native(**env_kwargs),
            )
    runs = tmp_path / "noiseless"
    assert _same_run(runs / "sync", runs / "native")
    assert float(_checkpoint_tensors(runs / "sync")["replay.dones"].sum()) > 0  # episodes ended
    runs = tmp_path / "noisy"
    assert _same_run(runs / "native", runs / "native-again")
    assert not _same_run(runs / "sync", runs / "native")


def test_the_rl_layer_hands_the_engine_the_native_env_where_the_setup_has_one():
    from lidar_nav_envs.rl.envs import native_vector_env

    latent = AgentConfig(observation="latent", goal_in_observation=True)
    envs = native_vector_env(latent)(3)
    assert (
        envs.num_envs == 3 and envs.metadata["autoreset_mode"] is gym.vector.AutoresetMode.SAME_STEP
    )
    envs.close()
    assert native_vector_env(replace(latent, observation="ranges", encoder=None)) is not None
    oracle = native_vector_env(replace(latent, observation="oracle", encoder=None))(2)
    assert oracle.unwrapped.oracle and oracle.single_observation_space.shape == (10,)
    oracle.close()
    assert native_vector_env(replace(latent, backend="pybullet")) is None
