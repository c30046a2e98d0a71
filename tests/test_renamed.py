"""Names used before 0.1.0 are not aliased: each old name gets one line naming the new one."""

from __future__ import annotations

import importlib

import pytest

from lidar_nav_envs import pretrained, rl, wrappers
from lidar_nav_envs.cli import RENAMED_FLAGS, main
from lidar_nav_envs.experiment import RENAMED_SETUPS, plan
from lidar_nav_envs.rl import AgentConfig
from lidar_nav_envs.vae_training import TrainingConfig


@pytest.mark.parametrize(("old", "new"), sorted(pretrained.RENAMED_MODELS.items()))
def test_an_old_bundled_name_is_refused_with_the_new_one(old, new):
    assert old not in pretrained.list_models() and new in pretrained.list_models()
    with pytest.raises(KeyError, match=f"now called '{new}'"):
        pretrained.metadata(old)
    with pytest.raises(KeyError, match=f"now called '{new}'"):
        pretrained.load(old)


@pytest.mark.parametrize(("old", "new"), sorted(rl.RENAMED_OBSERVATIONS.items()))
def test_an_old_observation_is_refused_with_the_new_one(old, new):
    with pytest.raises(ValueError, match=f"now called '{new}'"):
        AgentConfig(observation=old, encoder=None)


def test_old_model_kinds_setups_and_wrappers_are_refused_by_name(tmp_path):
    with pytest.raises(ValueError, match="now called 'range'"):
        TrainingConfig(model="raw")
    (old, new), *_ = RENAMED_SETUPS.items()
    with pytest.raises(ValueError, match=f"now called '{new}'"):
        plan({old: {}}, [0], AgentConfig(), tmp_path)
    with pytest.raises(AttributeError, match="now called RangesObservation"):
        wrappers.RawRangesObservation  # noqa: B018
    with pytest.raises(ModuleNotFoundError):
        importlib.import_module("lidar_nav_envs.benchmarks")


@pytest.mark.parametrize(
    ("argv", "new"),
    [
        (["train", "--obs", "raw"], "range-encoder"),
        (["train", "--obs", "image"], "image-encoder"),
        (["train", "--encoder", "raw-vae-simple-k16"], "range-vae-simple-k16"),
        (["train-vae", "--model", "raw", "--dataset", ".", "--run-dir", "r"], "range"),
        (["experiment", "--setups", "raw-vae,image-vae"], "range-vae"),
        (["experiment", "--setup-steps", "raw-vae=100"], "range-vae"),
    ],
)
def test_an_old_name_on_the_command_line_is_one_line_naming_the_new_one(argv, new, capsys):
    with pytest.raises(SystemExit) as stopped:
        main(argv)
    assert stopped.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"now called {new}" in err, err


@pytest.mark.parametrize(
    ("argv", "new"),
    [
        (["train-vae", "--data", ".", "--run-dir", "r"], "--dataset"),
        (["sweep-vae", "--data=.", "--out", "s"], "--dataset"),
        (["train-vae", "--dataset", ".", "--run-dir", "r", "--latent", "8"], "--latent-dim"),
        (["rollout", "--output", "x.gif"], "--out"),
        (["train", "--envs", "4"], "--num-envs"),
        (["experiment", "--gpus-per-task", "1"], "--gpus-per-job"),
    ],
)
def test_an_old_flag_is_one_line_naming_the_new_one(argv, new, capsys):
    assert set(RENAMED_FLAGS.values()) >= {new}
    with pytest.raises(SystemExit) as stopped:
        main(argv)
    assert stopped.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"is now called {new}" in err, err


def test_a_prefix_of_a_flag_is_not_taken_for_the_flag(capsys):
    with pytest.raises(SystemExit) as stopped:
        main(["train-vae", "--dataset", ".", "--run-dir", "r", "--latent-d", "8"])
    assert stopped.value.code == 2
    assert "unrecognized arguments: --latent-d 8" in capsys.readouterr().err
