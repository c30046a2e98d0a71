"""Bad input, faults and interrupted jobs, tried systematically (hypothesis, SIGKILL).

Every bad input must give the documented error (naming the problem) or the documented
behaviour; every interrupted job must leave valid files and resume to the uninterrupted result.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import fields
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import lidar_nav_envs  # noqa: F401
from lidar_nav_envs.datasets import CollectionConfig, DatasetError, collect, load_split, preset
from lidar_nav_envs.io import atomic_write
from lidar_nav_envs.preprocessing import OccupancyImageConfig
from lidar_nav_envs.sensor import LidarConfig
from lidar_nav_envs.task import TaskConfig
from lidar_nav_envs.worlds import ClutteredRoomConfig, SimpleRoomConfig, WorldGenerationError

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@pytest.fixture(scope="module")
def env():
    env = gym.make("SimpleRoom-v0", backend="analytic").unwrapped
    env.reset(seed=0)
    return env


# -- actions ------------------------------------------------------------------------------------

finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)


def float_arrays(dtype) -> st.SearchStrategy:
    """Arrays of ``dtype`` whose elements are any value that dtype holds, NaN and +-inf too
    (subnormals left out: a process that flushes them to zero cannot hold them)."""
    elements = hnp.from_dtype(
        np.dtype(dtype), allow_nan=True, allow_infinity=True, allow_subnormal=False
    )
    shapes = st.sampled_from([(2,), (), (1,), (3,), (1, 2), (2, 1), (2, 2)])
    return shapes.flatmap(lambda shape: hnp.arrays(dtype, shape, elements=elements))


ACTIONS = st.one_of(
    st.sampled_from([np.float16, np.float32, np.float64]).flatmap(float_arrays),
    hnp.arrays(st.sampled_from([np.int8, np.int64, np.uint8]), (2,)),
    hnp.arrays(np.bool_, (2,)),
    hnp.arrays(np.complex128, (2,)),
    st.lists(finite_or_not, min_size=0, max_size=3),
    st.just(None),
    st.text(max_size=3),
)


@SETTINGS
@given(action=ACTIONS)
def test_any_action_steps_correctly_or_raises_value_error(env, action):
    if env._episode_over:
        env.reset()
    raw = np.asarray(action) if action is not None else None
    valid = (
        raw is not None
        and raw.dtype.kind in "iuf"
        and raw.shape == (2,)
        and bool(np.all(np.isfinite(raw.astype(np.float64))))
    )
    if not valid:
        with pytest.raises(ValueError):
            env.step(action)
        return
    obs, reward, _terminated, _truncated, info = env.step(action)
    assert env.observation_space.contains(obs)
    assert reward in (-1.0, 0.0, 1.0)
    assert info["action_clipped"] == bool(np.any(np.abs(raw.astype(np.float64)) > 2.0))


# -- configurations -----------------------------------------------------------------------------

WILD_NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(10**6), 10**6),
    st.sampled_from([0, -1, 0.0, -0.0, 1e-12, 1e12]),
)


def wild_value(current):
    if isinstance(current, bool):
        return st.one_of(st.booleans(), WILD_NUMBERS)
    if isinstance(current, tuple):
        return st.one_of(st.tuples(WILD_NUMBERS, WILD_NUMBERS), WILD_NUMBERS)
    if isinstance(current, (int, float)):
        return WILD_NUMBERS
    return st.one_of(st.text(max_size=5), WILD_NUMBERS)


CONFIGS = [
    LidarConfig,
    TaskConfig,
    SimpleRoomConfig,
    ClutteredRoomConfig,
    OccupancyImageConfig,
    CollectionConfig,
]


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: c.__name__)
@settings(max_examples=60, deadline=None)
@given(data=st.data())
def test_config_fields_are_validated_with_their_name(config, data):
    default = config()
    field = data.draw(
        st.sampled_from(
            [f for f in fields(config) if not isinstance(getattr(default, f.name), str)]
        )
    )
    value = data.draw(wild_value(getattr(default, field.name)))
    try:
        made = config(**{field.name: value})
    except (ValueError, TypeError) as error:
        assert field.name.split("[")[0] in str(error) or config.__name__ in str(error)
        return
    assert getattr(made, field.name) == value or (
        isinstance(value, tuple) and tuple(getattr(made, field.name)) == value
    )


@settings(max_examples=40, deadline=None)
@given(
    density=st.tuples(st.floats(0.0, 2.0), st.floats(0.0, 2.0)).map(sorted),
    size=st.tuples(st.floats(2.0, 12.0), st.floats(2.0, 12.0)).map(sorted),
    diameter=st.tuples(st.floats(0.01, 1.0), st.floats(0.01, 1.0)).map(sorted),
    seed=st.integers(0, 2**32),
)
def test_room_generation_returns_or_fails_clearly_in_bounded_time(density, size, diameter, seed):
    config = ClutteredRoomConfig(
        pole_density_range=tuple(density),
        size_range=tuple(size),
        pole_diameter_range=tuple(diameter),
        max_attempts=50,
    )
    started = time.perf_counter()
    try:
        world = config.generate(np.random.default_rng(seed))
        assert len(world.obstacles) >= 5
    except WorldGenerationError as error:
        assert "lower" in str(error)
    assert time.perf_counter() - started < 10.0


# -- files -------------------------------------------------------------------------------------


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.binary(max_size=300))
def test_random_bytes_as_a_log_fail_with_a_reader_error(tmp_path_factory, data):
    from lidar_nav_envs.readers import ReaderError, read_carmen, read_scans

    path = tmp_path_factory.mktemp("log") / "scan.log"
    path.write_bytes(data)
    for reader in (read_carmen, read_scans):
        try:
            recording = reader(path)
        except ReaderError as error:
            assert "scan.log" in str(error)
        else:  # random bytes may happen to hold nothing but ignored lines... never a scan
            pytest.fail(f"{reader.__name__} made {len(recording)} scans of random bytes")


def test_damaged_manifest_and_shard_name_the_file(tmp_path):
    collect(preset("simple", rooms=3, trajectories_per_room=1, max_steps=3), tmp_path)
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    shard = tmp_path / manifest["shards"][str(manifest["splits"]["train"][0])]["file"]
    shard.write_bytes(b"")
    with pytest.raises(DatasetError, match=shard.name):
        load_split(tmp_path, "train")
    (tmp_path / "manifest.json").write_text('{"format_version": 1}')
    with pytest.raises(DatasetError, match="lacks"):
        load_split(tmp_path, "train")


def test_loading_never_unpickles():
    """np.load with allow_pickle=False, torch.load with weights_only=True, safetensors."""
    sources = [p.read_text() for p in (ROOT / "lidar_nav_envs").rglob("*.py")]
    sources += [p.read_text() for p in (ROOT / "pretrained").rglob("*.py")]
    text = "\n".join(sources)
    assert "pickle.load" not in text and "allow_pickle=True" not in text
    assert "weights_only=False" not in text
    for line in text.splitlines():
        if "torch.load(" in line:
            assert "weights_only=True" in line, line
        if "np.load(" in line:
            assert "allow_pickle=False" in line, line


# -- failed writes --------------------------------------------------------------------------------


def test_a_failed_write_keeps_the_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "checkpoint.pt"
    path.write_bytes(b"good checkpoint")

    def no_space(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", no_space)
    with pytest.raises(OSError, match="No space"), atomic_write(path) as handle:
        handle.write(b"half a new checkpoint")
    assert path.read_bytes() == b"good checkpoint"
    assert [p.name for p in tmp_path.iterdir()] == ["checkpoint.pt"]  # no temporary left


# -- killed jobs ------------------------------------------------------------------------------


def run_killed(code: str, kill_after: float, cwd: Path) -> None:
    """Start ``python -c code``, SIGKILL it after ``kill_after`` seconds (or let it end)."""
    process = subprocess.Popen(
        [sys.executable, "-c", code], cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        process.wait(timeout=kill_after)
    except subprocess.TimeoutExpired:
        process.send_signal(signal.SIGKILL)
        process.wait()


COLLECT = (
    "from lidar_nav_envs.datasets import collect, preset; "
    "collect(preset('simple', rooms=12, trajectories_per_room=3, max_steps=8, seed=5), "
    "'{folder}')"
)


@pytest.mark.parametrize("kill_after", [1.5, 2.5])
def test_killed_collection_resumes_to_the_uninterrupted_result(tmp_path, kill_after):
    config = preset("simple", rooms=12, trajectories_per_room=3, max_steps=8, seed=5)
    collect(config, tmp_path / "whole")
    folder = tmp_path / "killed"
    run_killed(COLLECT.format(folder=folder), kill_after, tmp_path)
    if (folder / "manifest.json").exists():
        json.loads((folder / "manifest.json").read_text())  # still valid JSON
    collect(config, folder)
    for split in ("train", "validation", "test"):
        np.testing.assert_array_equal(
            load_split(folder, split).ranges, load_split(tmp_path / "whole", split).ranges
        )


TRAIN = (
    "import torch; torch.set_num_threads(1); "
    "from lidar_nav_envs.vae_training import TrainingConfig, train_vae; "
    "train_vae(TrainingConfig(model='range', latent_dim=4, epochs=3, batch_size=8, "
    "precision='fp32', validation_scans=8, checkpoint_every=1), '{data}', '{run}', "
    "resume={resume})"
)


def test_killed_vae_training_resumes_to_the_uninterrupted_weights(tmp_path):
    torch = pytest.importorskip("torch")
    from lidar_nav_envs.vae_training import trained_model

    data = tmp_path / "data"
    collect(preset("simple", rooms=4, trajectories_per_room=2, max_steps=6), data)
    run_killed(TRAIN.format(data=data, run=tmp_path / "whole", resume=False), 300, tmp_path)
    run_killed(TRAIN.format(data=data, run=tmp_path / "killed", resume=False), 5.0, tmp_path)
    for kill_after in (6.0, 7.0, 300):  # killed twice more, then left to finish
        if (tmp_path / "killed" / "config.json").exists():
            code = TRAIN.format(data=data, run=tmp_path / "killed", resume=True)
        else:  # killed before its first write: start again
            code = TRAIN.format(data=data, run=tmp_path / "killed", resume=False)
        run_killed(code, kill_after, tmp_path)
    whole, _, _ = trained_model(tmp_path / "whole")
    killed, _, position = trained_model(tmp_path / "killed")
    assert position["epoch"] == 3
    for a, b in zip(whole.state_dict().values(), killed.state_dict().values(), strict=True):
        assert torch.equal(a, b)


def test_killed_rl_training_resumes_its_curve(tmp_path):
    """TD3 runs are not bit-reproducible across a resume (the replay buffer and the noise
    process restart from the last epoch's checkpoint), but the curve continues."""
    pytest.importorskip("stable_baselines3")
    from lidar_nav_envs.io import read_csv_rows

    run = tmp_path / "run"
    command = [
        sys.executable,
        "-m",
        "lidar_nav_envs.cli",
        "train",
        "--obs",
        "oracle",
        "--steps",
        "1000",
        "--epoch-steps",
        "200",
        "--eval-episodes",
        "2",
        "--num-envs",
        "2",
        "--run-dir",
        str(run),
    ]
    process = subprocess.Popen(
        command, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    deadline = time.perf_counter() + 300
    while len(read_csv_rows(run / "evaluations.csv")) < 2 and time.perf_counter() < deadline:
        if process.poll() is not None:
            break
        time.sleep(0.2)
    process.send_signal(signal.SIGKILL)  # in the middle of the third epoch
    process.wait()
    done = [int(r["steps"]) for r in read_csv_rows(run / "evaluations.csv")]
    assert done and done == list(range(200, 200 * len(done) + 1, 200))
    subprocess.run([*command, "--resume"], check=True, capture_output=True, cwd=tmp_path)
    rows = read_csv_rows(run / "evaluations.csv")
    assert [int(r["steps"]) for r in rows] == [200, 400, 600, 800, 1000]


def test_dead_async_worker_is_named():
    from lidar_nav_envs.wrappers import ReportDeadWorkers, WorkerDiedError

    envs = ReportDeadWorkers(
        gym.make_vec(
            "lidar_nav_envs:SimpleRoom-v0",
            num_envs=2,
            vectorization_mode="async",
            backend="analytic",
        )
    )
    envs.reset(seed=0)
    os.kill(envs.unwrapped.processes[1].pid, signal.SIGKILL)
    time.sleep(0.3)
    with pytest.raises(WorkerDiedError, match=r"sub-env 1 .* SIGKILL"):
        envs.step(envs.action_space.sample())
    envs.close(terminate=True)


def test_same_seed_gives_the_same_episode_hashes_across_processes():
    code = (
        "import hashlib, numpy as np, gymnasium as gym, lidar_nav_envs; "
        "env = gym.make('ClutteredRoom-v0', backend='analytic'); h = hashlib.sha256(); "
        "env.action_space.seed(3); obs, _ = env.reset(seed=3)\n"
        "for _ in range(100):\n"
        "    obs, r, te, tr, info = env.step(env.action_space.sample())\n"
        "    h.update(obs['scan'].tobytes()); h.update(np.float64(r).tobytes())\n"
        "    if te or tr: env.reset()\n"
        "print(h.hexdigest())"
    )
    digests = {
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout.strip()
        for _ in range(2)
    }
    assert len(digests) == 1
