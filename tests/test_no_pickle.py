"""Nothing unpickles by default: a folder whose pickles would run code, handed to every entry
point that loads files, leaves no trace and gets one clear line each."""

from __future__ import annotations

import base64
import json
import pickle
import shutil
import zipfile
from pathlib import Path

import gymnasium as gym
import pytest

pytest.importorskip("stable_baselines3")
torch = pytest.importorskip("torch")

import lidar_nav_envs  # noqa: F401, E402
from lidar_nav_envs import pretrained, rl  # noqa: E402
from lidar_nav_envs.cli import build_parser, main  # noqa: E402
from lidar_nav_envs.cli.agents import _agent_config as agent_config  # noqa: E402
from lidar_nav_envs.encoders import resolve_encoder  # noqa: E402
from lidar_nav_envs.vae_training import RunError, load_checkpoint  # noqa: E402

TRAIN = ["train", "--engine", "sb3", "--obs", "range-encoder", "--steps", "100"]
TRAIN_VAE = ["train-vae", "--model", "range", "--dataset", "{data}", "--batch-size", "2"]


class Trap:
    """Unpickling it creates the file ``path``: the sign that code ran on load."""

    def __init__(self, path: Path) -> None:
        self.path = str(path)

    def __reduce__(self):
        return (open, (self.path, "w"))


@pytest.fixture
def marker(tmp_path) -> Path:
    return tmp_path / "code-ran"


def train_config() -> rl.AgentConfig:
    """The config that ``lidar-nav train`` with the flags ``TRAIN`` trains."""
    args = build_parser().parse_args(TRAIN)
    return agent_config(
        args, observation=args.obs, encoder=None, seed=args.seed, backend=args.backend
    )


def trapped_run(folder: Path, marker: Path) -> Path:
    """An end-to-end agent's run folder (as ``lidar-nav train`` records it) whose
    stable-baselines3 files and checkpoints are traps."""
    folder.mkdir(parents=True)
    config = train_config()
    (folder / "config.json").write_text(json.dumps(rl.recorded_config(config)))
    (folder / "evaluations.csv").write_text("epoch,steps\n1,50\n")
    trap = pickle.dumps(Trap(marker))
    serialized = {":type:": "<class 'object'>", ":serialized:": base64.b64encode(trap).decode()}
    with zipfile.ZipFile(folder / "model.zip", "w") as archive:  # stable-baselines3's layout
        archive.writestr("data", json.dumps({"policy_class": serialized}))
        archive.writestr("policy.pth", trap)
        archive.writestr("_stable_baselines3_version", "2.3.0")
    (folder / "replay_buffer.pkl").write_bytes(trap)
    torch.save({"trap": Trap(marker)}, folder / "checkpoint.pt")
    return folder


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_the_trap_is_real(tmp_path, marker):
    """Unpickled, the folder's files do run code (so the tests below can fail)."""
    run = trapped_run(tmp_path / "run", marker)
    pickle.loads((run / "replay_buffer.pkl").read_bytes())
    assert marker.exists()
    marker.unlink()
    from stable_baselines3 import TD3

    with pytest.raises(Exception):  # noqa: B017 - whatever it fails with after unpickling
        TD3.load(run / "model.zip")
    assert marker.exists()


def one_line(error: BaseException) -> str:
    text = str(error)
    assert "\n" not in text.strip(), text
    return text


def test_python_entry_points_refuse_without_unpickling(tmp_path, marker):
    run = trapped_run(tmp_path / "run", marker)
    with pytest.raises(rl.TrainingRunError) as error:
        rl.load_agent_encoder(run)
    assert "policy.safetensors" in one_line(error.value)
    with pytest.raises(ValueError) as error:
        resolve_encoder(str(run))
    assert "load_agent_encoder" in one_line(error.value)
    with pytest.raises(ValueError):
        gym.make("SimpleRoom-v0", observation="latent", encoder=str(run))
    config = train_config()
    with pytest.raises(rl.TrainingRunError) as error:
        rl.train_agent(config, run, resume=True, progress=False)
    assert "trust_pickle=True" in one_line(error.value)
    with pytest.raises(RunError) as error:
        load_checkpoint(run / "checkpoint.pt")
    assert "not a readable checkpoint" in one_line(error.value)
    (run / "model.safetensors").write_bytes((run / "replay_buffer.pkl").read_bytes())
    (run / "model.json").write_text(json.dumps(pretrained.metadata("range-vae-simple-k16")))
    with pytest.raises(ValueError) as error:
        pretrained.load("model", folder=run)
    one_line(error.value)
    assert not marker.exists()


@pytest.mark.parametrize(
    "argv",
    [
        pytest.param([*TRAIN, "--run-dir", "{run}"], id="train"),
        pytest.param([*TRAIN, "--run-dir", "{run}", "--resume"], id="train --resume"),
        pytest.param(
            ["bench-encoders", "--dataset", "{data}", "--encoders", "{run}", "--out", "{new}"],
            id="bench-encoders",
        ),
        pytest.param([*TRAIN_VAE, "--run-dir", "{run}", "--resume"], id="train-vae agent"),
        pytest.param([*TRAIN_VAE, "--run-dir", "{vae}", "--resume"], id="train-vae --resume"),
        pytest.param([*TRAIN_VAE, "--run-dir", "{new}", "--init-from", "{vae}"], id="--init-from"),
        pytest.param(
            ["export-vae", "--run-dir", "{vae}", "--name", "x", "--out", "{new}"], id="export-vae"
        ),
    ],
)
def test_commands_refuse_in_one_line_without_unpickling(
    argv, tmp_path, marker, tiny_dataset, vae_run, capsys
):
    run = trapped_run(tmp_path / "run", marker)
    vae = tmp_path / "vae"
    shutil.copytree(vae_run, vae)
    torch.save({"trap": Trap(marker)}, vae / "checkpoint.pt")
    places = {"run": run, "vae": vae, "data": tiny_dataset, "new": tmp_path / "new"}
    code = main([part.format(**places) for part in argv])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and "error:" in err, err
    assert not marker.exists()


def test_the_pole_curve_reads_only_the_safetensors_snapshots(
    tmp_path, marker, tiny_dataset, vae_run
):
    vae = tmp_path / "vae"
    shutil.copytree(vae_run, vae)
    torch.save({"trap": Trap(marker)}, vae / "checkpoint.pt")
    argv = ["pole-curve", "--run-dir", vae, "--dataset", tiny_dataset, "--out", tmp_path / "curve"]
    assert main([str(part) for part in argv]) == 0
    assert not marker.exists()


@pytest.mark.filterwarnings("ignore:Detected pickle protocol")
def test_trusting_is_explicit_and_named(tmp_path, marker, capsys):
    """--trust-pickle is the one way in, and the refusal names it."""
    run = trapped_run(tmp_path / "run", marker)
    assert main([*TRAIN, "--run-dir", str(run)]) == 2
    assert "--trust-pickle" in capsys.readouterr().err
    assert not marker.exists()
    with pytest.raises(Exception):  # noqa: B017 - the trap's file is no stable-baselines3 model
        rl.train_agent(
            train_config(),
            run,
            resume=True,
            progress=False,
            trust_pickle=True,
        )
    assert marker.exists()


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory) -> Path:
    from lidar_nav_envs.datasets import CollectionConfig, collect

    folder = tmp_path_factory.mktemp("data")
    collect(CollectionConfig(rooms=3, trajectories_per_room=1, max_steps=3), folder)
    return folder


@pytest.fixture(scope="module")
def vae_run(tiny_dataset, tmp_path_factory) -> Path:
    """A real (tiny) VAE training run, with its snapshot; each test puts a trap in a copy."""
    folder = tmp_path_factory.mktemp("vae") / "run"
    argv = [*TRAIN_VAE, "--run-dir", str(folder), "--max-images", "4", "--snapshot-every", "2"]
    assert main([part.format(data=tiny_dataset) for part in argv]) == 0
    return folder
