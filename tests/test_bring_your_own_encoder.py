"""A setup of one's own encoder in the paper's experiment (``--setup NAME=ENCODER``): its
learned pole-blind control, the checks of its name and encoder, the record that a resumed run
is held to, its row in the encoder benchmark, and the worked example."""

from __future__ import annotations

import importlib.util
import json
import sys
from dataclasses import replace
from pathlib import Path

import pytest
from budgets_for_tests import TINY_TD3

from lidar_nav_envs.cli import main
from lidar_nav_envs.encoder_eval.rl_results import read_rl_experiment, rl_lookup
from lidar_nav_envs.experiment import (
    EXTRA_SETUPS,
    LEARNED_CONTROL,
    PAPER_SETUPS,
    EncoderSetup,
    control_of,
    pole_blind_control,
    run_experiment,
    with_encoder_setups,
)
from lidar_nav_envs.rl import AgentConfig

ENCODER = "encoders_for_tests:ChunkMeanEncoder"
OTHER_ENCODER = "encoders_for_tests:make_chunk_encoder"
ORACLE = {"oracle-observation": PAPER_SETUPS["oracle-observation"]}
TINY = AgentConfig(**{**TINY_TD3, "total_steps": 200})
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def test_an_encoder_setup_comes_with_its_control_made_as_the_bundled_one_is():
    setup = EncoderSetup("mine", ENCODER, total_steps=500)
    assert setup.control == "mine-pole-blind"
    mine = {"observation": "latent", "encoder": ENCODER, "total_steps": 500}
    assert setup.setups() == {"mine": mine, "mine-pole-blind": pole_blind_control(mine)}
    assert pole_blind_control(mine) == {**mine, "target_in_scan": False}
    # the bundled control: the pole encoder's setup with the pole hidden, the same way
    assert EXTRA_SETUPS[LEARNED_CONTROL] == pole_blind_control(
        EXTRA_SETUPS["range-vae-small-objects"]
    )
    names = ["range-vae", "mine", "mine-pole-blind", LEARNED_CONTROL]
    assert control_of("mine", names) == "mine-pole-blind"
    assert control_of("range-vae", names) == LEARNED_CONTROL
    assert control_of("mine-pole-blind", names) is None
    assert control_of(LEARNED_CONTROL, names) is None
    assert control_of("range-vae", ["range-vae"]) is None
    # the bundled image encoder that carries the pole has its own bundled control
    image = "image-vae-small-objects"
    assert EXTRA_SETUPS[image + "-pole-blind"] == pole_blind_control(EXTRA_SETUPS[image])
    assert control_of(image, [image, image + "-pole-blind", LEARNED_CONTROL]) == (
        image + "-pole-blind"
    )
    assert control_of(image, [image, LEARNED_CONTROL]) == LEARNED_CONTROL


@pytest.mark.parametrize(
    ("name", "encoder", "message"),
    [
        ("range-vae", ENCODER, r"'range-vae' is a bundled setup's name"),
        ("learned", ENCODER, r"its control 'learned-pole-blind' is a bundled setup's name"),
        ("raw-vae", ENCODER, r"'raw-vae' is a bundled setup's name"),
        ("oracle", ENCODER, r"'oracle' is already a setup of this experiment"),
        ("a/b", ENCODER, r"must be letters, digits"),
        ("mine-pole-blind", ENCODER, r"ends in '-pole-blind', which names the controls"),
        ("mine", "", r"needs an encoder spec"),
        ("mine", "no_such_module:Encoder", r"tried as package\.module:attribute.*no_such_module"),
        ("mine", "no-such-model", r"tried as a bundled model's name and as a model exported"),
    ],
)
def test_a_bad_encoder_setup_is_refused_in_one_line(name, encoder, message):
    with pytest.raises(ValueError, match=message) as error:
        with_encoder_setups({"oracle": {}}, [EncoderSetup(name, encoder)])
    assert "\n" not in str(error.value)


def test_an_encoder_setup_given_twice_is_refused():
    with pytest.raises(ValueError, match="'mine' is given twice"):
        with_encoder_setups({}, [EncoderSetup("mine", ENCODER), EncoderSetup("mine", ENCODER)])


def test_a_resumed_experiment_refuses_another_encoder_for_a_setup(tmp_path):
    (tmp_path / "experiment.json").write_text(
        json.dumps({"setups": {"mine": {"observation": "latent", "encoder": ENCODER}}})
    )
    with pytest.raises(ValueError, match=r"'mine' .* trained on the encoder .*ChunkMeanEncoder"):
        run_experiment(
            tmp_path, setups={}, encoder_setups=[EncoderSetup("mine", OTHER_ENCODER)], base=TINY
        )
    # a seed's config.json says so too, where the record no longer names the setup
    (tmp_path / "experiment.json").write_text(json.dumps({"setups": {}}))
    seed = tmp_path / "mine-pole-blind" / "seed-0"
    seed.mkdir(parents=True)
    (seed / "config.json").write_text(json.dumps({"encoder": ENCODER}))
    with pytest.raises(ValueError, match=r"mine-pole-blind.*seed-0.config\.json"):
        run_experiment(
            tmp_path, setups={}, encoder_setups=[EncoderSetup("mine", OTHER_ENCODER)], base=TINY
        )
    assert not (tmp_path / "mine").exists()  # refused before anything ran


def test_an_encoder_setup_trains_beside_the_bundled_ones_and_has_a_benchmark_row(tmp_path):
    def experiment() -> dict:
        return run_experiment(
            tmp_path,
            setups=ORACLE,
            encoder_setups=[EncoderSetup("mine", ENCODER, total_steps=100)],
            seeds=(0, 1),
            base=TINY,
            progress=False,
        )

    summary = experiment()
    assert list(summary) == ["oracle-observation", "mine", "mine-pole-blind"]
    assert summary["mine"]["against_learned_control"]["control"] == "mine-pole-blind"
    assert "against_learned_control" not in summary["oracle-observation"]
    record = json.loads((tmp_path / "experiment.json").read_text())
    assert record["encoder_setups"] == {"mine": {"encoder": ENCODER, "control": "mine-pole-blind"}}
    assert record["setups"]["mine-pole-blind"]["target_in_scan"] is False
    for setup in ("mine", "mine-pole-blind"):  # the control trains as long as its setup
        config = json.loads((tmp_path / setup / "seed-1" / "config.json").read_text())
        assert (config["encoder"], config["total_steps"]) == (ENCODER, 100)

    rows = read_rl_experiment(tmp_path)["encoders"]
    assert rows[ENCODER]["setup"] == "mine" and rows[ENCODER]["seeds"] == 2  # not its control
    lookup = rl_lookup(tmp_path)
    assert lookup.entry(ENCODER)["setup"] == lookup.entry("mine")["setup"] == "mine"
    assert experiment() == summary  # resumed with the same spec: nothing left to train


def test_a_control_listed_first_does_not_take_its_encoders_row(tmp_path):
    (tmp_path / "experiment.json").write_text(
        json.dumps(
            {
                "setups": {
                    "mine-pole-blind": {"encoder": ENCODER, "target_in_scan": False},
                    "mine": {"encoder": ENCODER},
                }
            }
        )
    )
    for setup, success in (("mine-pole-blind", 0.2), ("mine", 0.8)):
        (tmp_path / setup / "seed-0").mkdir(parents=True)
        (tmp_path / setup / "seed-0" / "evaluations.csv").write_text(
            f"epoch,steps,success_rate\n1,100,{success}\n"
        )
    assert read_rl_experiment(tmp_path)["encoders"][ENCODER]["setup"] == "mine"


def _cli_experiment(out: Path, *extra: str) -> int:
    flags = ["--steps", "200", "--epoch-steps", "100", "--eval-episodes", "2", "--num-envs", "2"]
    flags += ["--batch-size", "32", "--seeds", "1", "--workers", "1", "--device", "cpu"]
    return main(["experiment", "--out", str(out), *flags, "--no-fast-cpu", *extra])


def test_the_cli_trains_a_setup_of_ones_own_encoder_with_its_budget(tmp_path, capsys):
    code = _cli_experiment(
        tmp_path,
        "--setups",
        "oracle-observation",
        "--setup",
        f"mine={ENCODER}",
        "--setup-steps",
        "mine=100",
    )
    assert code == 0
    out = capsys.readouterr().out
    assert "3 setups x 1 seed, steps oracle-observation 200, mine 100, mine-pole-blind 100" in out
    assert "| mine | batched | 100 |" in out  # summary.md
    config = json.loads((tmp_path / "mine-pole-blind" / "seed-0" / "config.json").read_text())
    assert (config["encoder"], config["total_steps"], config["target_in_scan"]) == (
        ENCODER,
        100,
        False,
    )
    # resumed with another spec for the same NAME: one line, exit 2
    code = _cli_experiment(
        tmp_path, "--setups", "oracle-observation", "--setup", "mine=" + OTHER_ENCODER
    )
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "trained on the encoder" in err[0], err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--setup", "mine"], "expected NAME=ENCODER"),
        (
            ["--setup", f"mine={ENCODER}", "--setup-steps", "mine-pole-blind=5"],
            "give --setup-steps mine=5",
        ),
        (["--setup", f"mine={ENCODER}", "--setup-steps", "other=5"], "not among the chosen setups"),
        (["--setup", "image-vae=" + ENCODER], "is a bundled setup's name"),
        (["--setup", "mine=no_such_module:Encoder"], "does not resolve"),
    ],
)
def test_the_cli_refuses_a_bad_setup_in_one_line(tmp_path, capsys, extra, message):
    try:
        code = _cli_experiment(tmp_path, "--setups", "oracle-observation", *extra)
    except SystemExit as exit:
        code = exit.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not (tmp_path / "experiment.json").exists()


def _example():
    spec = importlib.util.spec_from_file_location(
        "bring_your_own_encoder", EXAMPLES / "bring_your_own_encoder.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its spec names it as this module
    spec.loader.exec_module(module)
    return module


def test_the_example_takes_its_encoder_through_the_benchmark_and_the_experiment(tmp_path, capsys):
    example = _example()
    agent = replace(TINY, total_steps=100, eval_episodes=1)
    budget = example.Budget(agent=agent, seeds=(0,), rooms=3, max_scans=12)
    results = example.bring_your_own_encoder(tmp_path, budget)
    rows = {entry["name"]: entry for entry in results["encoders"]}
    mine = rows[example.SPEC]
    assert mine["rl"]["setup"] == "fourier" and mine["rl"]["seeds"] == 1
    assert rows["range-vae-simple-k16"]["rl"]["setup"] == "range-vae"
    assert mine["pole_reconstruction"] and mine["fp"]["mean"] is not None
    summary = json.loads((tmp_path / "experiment" / "summary.json").read_text())["summary"]
    assert summary["fourier"]["against_learned_control"]["control"] == "fourier-pole-blind"
    assert f"results: {tmp_path / 'experiment'}" in capsys.readouterr().out


@pytest.mark.slow
def test_the_example_runs_at_its_stated_budget(tmp_path):
    """2 seeds x 4,000 steps of three setups, the dataset and the benchmark: minutes."""
    assert _example().main(["--out", str(tmp_path)]) == 0
    assert (tmp_path / "encoders" / "results.md").exists()
