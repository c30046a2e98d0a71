"""fp32 wherever the package chooses a precision, bf16 only when asked for, never by the CPU.

Regression: ``encoder_precision="auto"`` (and VAE training's ``precision="auto"``) ran the
frozen encoder in bfloat16 wherever the CPU had AVX512-BF16 or AMX: one seed trained another
agent on such a CPU, its records said ``"auto"``, ``load_agent`` chose again on the machine
that loaded it, and the export check failed there (0.0094 against 1e-4).

The tests run as on a CPU with AVX512-BF16 and AMX (``bf16_cpu``: the capability probe patched)
and, where a bf16 run moves, as on one without (``plain_cpu``), whatever CPU runs them.
"""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from budgets_for_tests import TINY_TD3

pytest.importorskip("torch")
pytest.importorskip("stable_baselines3")

from lidar_nav_envs import _runtime
from lidar_nav_envs.cli import build_parser, main
from lidar_nav_envs.rl import AgentConfig, TrainingRunError, load_agent, train_agent
from lidar_nav_envs.rl.envs import make_env

ENCODER = "range-vae-simple-k16"
TINY = {**TINY_TD3, "observation": "latent", "encoder": ENCODER, "total_steps": 40,
        "epoch_steps": 20, "learning_starts": 20, "batch_size": 8, "eval_episodes": 1}  # fmt: skip
CLI_TINY = ["--obs", "latent", "--encoder", ENCODER, "--steps", "40", "--epoch-steps", "20",
            "--eval-episodes", "1", "--num-envs", "2", "--batch-size", "8",
            "--device", "cpu"]  # fmt: skip


def _pretend_cpu(monkeypatch, *, bf16: bool) -> None:
    flags = {flag: bf16 or flag in ("avx2", "avx512f") for flag in _runtime.RECORDED_CPU_FLAGS}
    model = "a CPU with AMX" if bf16 else "a CPU without bf16"
    monkeypatch.setattr(_runtime, "cpu_has_native_bf16", lambda: bf16)
    monkeypatch.setattr(_runtime, "cpu_description", lambda: {"model": model, "flags": flags})


@pytest.fixture
def bf16_cpu(monkeypatch):
    """As on a CPU that computes bf16 natively (where "auto" chose bf16)."""
    _pretend_cpu(monkeypatch, bf16=True)
    return monkeypatch


@pytest.fixture
def plain_cpu(monkeypatch):
    """As on a CPU without AVX512-BF16 or AMX."""
    _pretend_cpu(monkeypatch, bf16=False)
    return monkeypatch


def record(run_dir) -> dict:
    return json.loads((run_dir / "config.json").read_text())


def first_latents(env: gym.Env, seeds=range(6)) -> np.ndarray:
    """The first observations of the episodes of ``seeds``."""
    return np.stack([env.reset(seed=seed)[0] for seed in seeds])


# -- the defaults ---------------------------------------------------------------------------


def test_every_default_is_fp32_on_a_cpu_with_bf16(bf16_cpu):
    from lidar_nav_envs.encoders import resolve_encoder
    from lidar_nav_envs.vae_training import TrainingConfig

    assert AgentConfig().encoder_precision == "fp32"
    assert TrainingConfig().precision == "fp32"
    parser = build_parser()
    assert parser.parse_args(["train"]).encoder_precision == "fp32"
    assert parser.parse_args(["experiment"]).encoder_precision == "fp32"
    vae = parser.parse_args(["train-vae", "--dataset", ".", "--run-dir", "x"])
    assert vae.precision == "fp32"
    assert resolve_encoder(ENCODER).precision == "fp32"
    env = gym.make("SimpleRoom-v0", observation="latent", encoder=ENCODER)
    assert env.get_wrapper_attr("pipeline").encoder.precision == "fp32"
    env.close()


@pytest.mark.parametrize("engine", ["batched", "sb3"])
def test_a_run_trains_loads_and_plays_in_fp32_on_a_cpu_with_bf16(engine, bf16_cpu, tmp_path):
    run = tmp_path / "run"
    train_agent(AgentConfig(engine=engine, **TINY), run, progress=False)
    recorded = record(run)
    assert recorded["encoder_precision"] == "fp32"
    (machine,) = recorded["machines"]
    assert machine["precision"] == "fp32" and machine["cpu"]["flags"]["amx_bf16"] is True
    if engine == "batched":
        engine_record = json.loads((run / "engine.json").read_text())
        assert [m["precision"] for m in engine_record["machines"]] == ["fp32"]
    policy = load_agent(run)
    assert policy.encoder.precision == "fp32"
    # a hand-made env (the run's backend) feeds the agent the latents its own env does
    own = policy.make_env()
    hand_made = gym.make("SimpleRoom-v0", observation="latent", encoder=ENCODER, backend="analytic")
    try:
        assert np.array_equal(first_latents(own), first_latents(hand_made))
    finally:
        own.close()
        hand_made.close()


def test_the_cli_trains_in_fp32_on_a_cpu_with_bf16(bf16_cpu, tmp_path):
    assert main(["train", *CLI_TINY, "--run-dir", str(tmp_path / "run")]) == 0
    recorded = record(tmp_path / "run")
    assert recorded["encoder_precision"] == "fp32"
    assert [m["precision"] for m in recorded["machines"]] == ["fp32"]
    assert load_agent(tmp_path / "run").encoder.precision == "fp32"


# -- bf16 when asked for -------------------------------------------------------------------------


def test_bf16_asked_for_is_recorded_and_loads_as_bf16_on_a_cpu_without_it(bf16_cpu, tmp_path):
    run = tmp_path / "run"
    assert main(["train", *CLI_TINY, "--encoder-precision", "bf16", "--run-dir", str(run)]) == 0
    recorded = record(run)
    assert recorded["encoder_precision"] == "bf16"
    assert [m["precision"] for m in recorded["machines"]] == ["bf16"]
    _pretend_cpu(bf16_cpu, bf16=False)  # the run moves to a machine without bf16
    policy = load_agent(run)
    assert policy.encoder.precision == "bf16"
    env = policy.make_env()
    try:
        assert env.get_wrapper_attr("pipeline").encoder.precision == "bf16"
    finally:
        env.close()
    # the setup's own env, built from its config alone, encodes as the run did
    setup_env = make_env(policy.config)
    try:
        assert setup_env.get_wrapper_attr("pipeline").encoder.precision == "bf16"
    finally:
        setup_env.close()


# -- what "auto" was ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "--encoder-precision", "auto"],
        ["experiment", "--encoder-precision", "auto"],
        ["train-vae", "--dataset", ".", "--run-dir", "x", "--precision", "auto"],
    ],
)
def test_auto_is_refused_in_one_line_by_the_flags(argv, capsys):
    with pytest.raises(SystemExit) as exit:
        main(argv)
    assert exit.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert "'auto' is no longer a choice" in error and "'fp32'" in error


def _auto_keywords():
    from lidar_nav_envs.wrappers import LatentObservation

    from lidar_nav_envs.encoders import resolve_encoder
    from lidar_nav_envs.models import RangeVAE, TorchEncoder
    from lidar_nav_envs.vae_training import TrainingConfig

    return {
        "AgentConfig": lambda: AgentConfig(encoder_precision="auto"),
        "TrainingConfig": lambda: TrainingConfig(precision="auto"),
        "TorchEncoder": lambda: TorchEncoder(RangeVAE(latent_dim=4), precision="auto"),
        "resolve_encoder": lambda: resolve_encoder(ENCODER, precision="auto"),
        "LatentObservation": lambda: LatentObservation(
            gym.make("SimpleRoom-v0"), encoder=ENCODER, precision="auto"
        ),
    }


KEYWORDS = ("AgentConfig", "TrainingConfig", "TorchEncoder", "resolve_encoder", "LatentObservation")


@pytest.mark.parametrize("name", KEYWORDS)
def test_auto_is_refused_in_one_line_by_the_python_keywords(name):
    with pytest.raises(ValueError, match="'auto' is no longer a choice") as error:
        _auto_keywords()[name]()
    assert "\n" not in str(error.value) and "'fp32'" in str(error.value)


def test_a_run_recording_auto_is_refused_in_one_line(bf16_cpu, tmp_path):
    run = tmp_path / "run"
    train_agent(AgentConfig(**TINY), run, progress=False)
    old = {**record(run), "encoder_precision": "auto"}
    (run / "config.json").write_text(json.dumps(old))
    with pytest.raises(TrainingRunError, match="records precision 'auto'") as error:
        load_agent(run)
    assert "\n" not in str(error.value)


# -- the commands that encode or collect ----------------------------------------------------------


CORNER = dict(rooms=4, trajectories_per_room=2, max_steps=4)
"""A dataset of a few scans per split (train, validation, test)."""


def test_collect_gives_the_same_scans_on_either_cpu_and_records_which(monkeypatch, tmp_path):
    from lidar_nav_envs.datasets import collect, preset

    shards = {}
    for bf16 in (True, False):
        _pretend_cpu(monkeypatch, bf16=bf16)
        manifest = json.loads(collect(preset("simple", **CORNER), tmp_path / f"{bf16}").read_text())
        (machine,) = manifest["machines"]
        assert machine["cpu"]["flags"]["amx_bf16"] is bf16
        shards[bf16] = manifest["shards"]  # with each shard's checksum
    assert shards[True] == shards[False]


@pytest.mark.slow
def test_bench_encoders_scores_in_fp32_on_either_cpu(monkeypatch, tmp_path):
    from lidar_nav_envs.datasets import collect, preset
    from lidar_nav_envs.encoder_eval import bench_encoders

    collect(preset("simple", **CORNER), tmp_path / "data")
    scores = {}
    for bf16 in (True, False):
        _pretend_cpu(monkeypatch, bf16=bf16)
        out = tmp_path / f"bench-{bf16}"
        bench = bench_encoders(tmp_path / "data", [ENCODER], out, max_scans=5, progress=False)
        assert bench["machine"]["precision"] == "fp32"
        assert bench["machine"]["cpu"]["flags"]["amx_bf16"] is bf16
        scores[bf16] = bench["per_scan"]
    assert scores[True] == scores[False]
