"""The bundled encoders: every one loads, encodes an env observation, is in the wheel;
damaged files and unknown names fail clearly."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import lidar_nav_envs.pretrained as pretrained
import numpy as np
import pytest

import lidar_nav_envs  # noqa: F401

EXPECTED = {
    "image-vae-simple-k16": ("image", 16, 1.0, "SimpleRoom-v0"),
    "range-vae-simple-k16": ("ranges", 16, 1.0, "SimpleRoom-v0"),
    "image-vae-simple-k16-beta3": ("image", 16, 3.0, "SimpleRoom-v0"),
    "image-vae-cluttered-k32": ("image", 32, 1.0, "ClutteredRoom-v0"),
    "range-vae-cluttered-k32": ("ranges", 32, 1.0, "ClutteredRoom-v0"),
    "image-vae-real-k16": ("image", 16, 1.0, "RealScanReplay-v0"),
    "range-vae-real-k16": ("ranges", 16, 1.0, "RealScanReplay-v0"),
    "range-vae-simple-k16-small-objects-x20": ("ranges", 16, 1.0, "SimpleRoom-v0"),
    "image-vae-simple-k16-small-objects-x1000": ("image", 16, 1.0, "SimpleRoom-v0"),
    "range-vae-simple-k16-small-objects-x1000": ("ranges", 16, 1.0, "SimpleRoom-v0"),
    "range-vae-cluttered-k32-small-objects-x20": ("ranges", 32, 1.0, "ClutteredRoom-v0"),
}
ROOT = Path(__file__).resolve().parents[1]


def test_every_expected_model_is_bundled():
    assert set(EXPECTED) <= set(pretrained.list_models())


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bundled_model_sidecar_and_latent(name):
    pytest.importorskip("torch")
    kind, k, beta, env_id = EXPECTED[name]
    meta = pretrained.metadata(name)
    assert meta["input_kind"] == kind and meta["latent_dim"] == k and meta["beta"] == beta
    assert meta["dataset"]["env_id"] == env_id
    assert meta["training"]["images_seen"] > 0 and np.isfinite(meta["losses"]["final_validation"])
    if env_id == "RealScanReplay-v0":
        pytest.importorskip("rtbdata")
        env = gym.make(env_id, observation="latent", encoder=name)
    else:
        env = gym.make(env_id, backend="analytic", observation="latent", encoder=name)
    obs, _ = env.reset(seed=0)
    latent = obs["latent"] if isinstance(obs, dict) else obs
    assert latent.shape == (k,) and np.all(np.isfinite(latent))
    env.close()


def _env_inputs(name: str, count: int = 6):
    """``count`` model inputs from a seeded env of the model's training env (scans or images)."""
    kind, _, _, env_id = EXPECTED[name]
    kwargs = {} if env_id == "RealScanReplay-v0" else {"backend": "analytic"}
    if env_id == "RealScanReplay-v0":
        pytest.importorskip("rtbdata")
    env = gym.make(env_id, observation="image" if kind == "image" else "scan", **kwargs)
    key = "image" if kind == "image" else "scan"
    inputs = []
    obs, _ = env.reset(seed=3)
    env.action_space.seed(3)
    while len(inputs) < count:
        inputs.append(obs[key] if isinstance(obs, dict) else obs)
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
    env.close()
    batch = np.stack(inputs)
    return batch > 0 if kind == "image" else batch


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bundled_model_is_trained(name):
    """On fresh env observations the bundled weights reconstruct far better than untrained ones:
    the decoder's expectation (occupancy probabilities, or normalised mean ranges) at the
    posterior mean is at most half as far from the input (squared error summed per input).

    Not the likelihood: a likelihood weighted 1000 times on small objects (the ``x1000``
    models) leaves the unweighted density of the range VAE badly calibrated (overconfident
    beams) while its reconstruction is trained."""
    torch = pytest.importorskip("torch")
    from lidar_nav_envs.models import build_model

    trained = pretrained.load(name)
    meta = trained.metadata
    torch.manual_seed(0)
    untrained = build_model(meta["architecture"], **meta["params"]).eval()
    x = torch.as_tensor(_env_inputs(name))

    def squared_error(model) -> float:
        with torch.inference_mode():
            mean, _ = model.encode(x)
            expectation = model.decoder_params(mean)[0]
            if kind == "image":
                expectation = torch.sigmoid(expectation)  # the decoder's Bernoulli logits
            error = (expectation - model.prepare(x)) ** 2
            return float(error.flatten(1).sum(1).mean())

    kind = EXPECTED[name][0]
    assert squared_error(trained) < 0.5 * squared_error(untrained)


def test_cli_lists_the_bundled_models(capsys):
    from lidar_nav_envs.cli import main

    assert main(["models"]) == 0
    table = capsys.readouterr().out
    for name in EXPECTED:
        assert f"`{name}`" in table


def test_unknown_name_lists_the_bundled_models():
    with pytest.raises(KeyError, match="image-vae-simple-k16"):
        pretrained.load("image-vae-simple-k61")


def test_sidecar_commands_record_no_absolute_path():
    for name in pretrained.list_models():
        command = pretrained.metadata(name)["command"]
        assert command.startswith("lidar-nav export-vae") and f"--name {name}" in command
        assert not any(Path(word).is_absolute() for word in command.split()), command


@pytest.mark.parametrize("damage", ["truncate", "flip", "empty", "text"])
def test_damaged_weights_fail_clearly(damage, tmp_path, monkeypatch):
    pytest.importorskip("torch")
    name = "range-vae-simple-k16"
    for suffix in (".json", ".safetensors"):
        shutil.copy(Path(pretrained.__file__).parent / f"{name}{suffix}", tmp_path)
    weights = tmp_path / f"{name}.safetensors"
    data = weights.read_bytes()
    weights.write_bytes(
        {
            "truncate": data[: len(data) // 2],
            "flip": data[:-10] + bytes(10),
            "empty": b"",
            "text": b"not a weights file",
        }[damage]
    )
    monkeypatch.setattr(pretrained, "_folder", lambda: tmp_path)
    with pytest.raises(pretrained.PretrainedError, match=name):
        pretrained.load(name)


def test_wheel_contains_the_weights_and_no_top_level_wrappers(tmp_path):
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(tmp_path),
            str(ROOT),
        ],
        check=True,
        capture_output=True,
    )
    wheel = next(tmp_path.glob("lidar_nav_envs-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    # every module of the source tree, at its installed place (no subpackage left out)
    sources = {"lidar_nav_envs": "lidar_nav_envs", "wrappers": "lidar_nav_envs/wrappers"}
    sources["pretrained"] = "lidar_nav_envs/pretrained"
    for folder, installed in sources.items():
        for path in (ROOT / folder).rglob("*.py"):
            relative = path.relative_to(ROOT / folder).as_posix()
            assert f"{installed}/{relative}" in names, f"{folder}/{relative} is not in the wheel"
    assert "lidar_nav_envs/py.typed" in names
    for model in EXPECTED:
        assert f"lidar_nav_envs/pretrained/{model}.safetensors" in names
        assert f"lidar_nav_envs/pretrained/{model}.json" in names
    top_level = {name.split("/")[0] for name in names}
    assert not {"wrappers", "pretrained", "tests", "benchmarks", "speed"} & top_level


def test_an_exported_model_is_an_encoder_spec(tmp_path):
    """``FOLDER/NAME``, ``FOLDER/NAME.json`` and a folder of one model all load it."""
    pytest.importorskip("torch")
    from lidar_nav_envs.encoders import resolve_encoder

    name = "range-vae-simple-k16"
    folder = tmp_path / "mine"
    folder.mkdir()
    for suffix in (".json", ".safetensors"):
        shutil.copy(ROOT / "pretrained" / f"{name}{suffix}", folder / f"{name}{suffix}")
    for spec in (folder, folder / name, folder / f"{name}.json"):
        assert resolve_encoder(str(spec)).latent_dim == 16
    shutil.copy(folder / f"{name}.json", folder / "other.json")
    with pytest.raises(ValueError, match="holds 2 exported models"):
        resolve_encoder(str(folder))
    (folder / "config.json").write_text("{}")
    with pytest.raises(ValueError, match=r"is a run folder.*load_agent_encoder"):
        resolve_encoder(str(folder))
    with pytest.raises(KeyError, match="bundled models"):
        resolve_encoder("no-such-model")


def test_an_exported_model_whose_name_has_a_dot_is_an_encoder_spec(tmp_path):
    """``FOLDER/range-x20-beta0.3`` names ``range-x20-beta0.3.json`` (not ``...beta0.json``)."""
    pytest.importorskip("torch")
    from lidar_nav_envs.encoders import resolve_encoder

    name, dotted = "range-vae-simple-k16", "range-x20-beta0.3"
    sidecar = json.loads((ROOT / "pretrained" / f"{name}.json").read_text())
    weights = {**sidecar["weights"], "file": f"{dotted}.safetensors"}
    (tmp_path / f"{dotted}.json").write_text(
        json.dumps({**sidecar, "name": dotted, "weights": weights})
    )
    shutil.copy(ROOT / "pretrained" / f"{name}.safetensors", tmp_path / f"{dotted}.safetensors")
    assert resolve_encoder(str(tmp_path / dotted)).latent_dim == 16
