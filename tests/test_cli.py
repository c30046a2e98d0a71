"""``lidar-nav``: help for every flag, one-line user errors (exit 2) for every command, and a
restart that keeps the arguments it was given."""

from __future__ import annotations

import argparse
import os
import socket
import sys
from importlib.metadata import version

import pytest

from lidar_nav_envs import cli
from lidar_nav_envs.cli import build_parser, main
from lidar_nav_envs.cli.agents import _agent_config


def run(capsys, *argv: str) -> tuple[int, str]:
    """Exit code and stderr of ``lidar-nav argv...`` (argparse's exits included)."""
    try:
        code = main(list(argv))
    except SystemExit as exit:
        code = exit.code
    return code, capsys.readouterr().err


def subcommands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    from lidar_nav_envs.datasets import collect, preset

    folder = tmp_path_factory.mktemp("data")
    collect(preset("simple", rooms=3, trajectories_per_room=1, max_steps=4, seed=0), folder)
    return folder


def closed_port() -> int:
    """A local port nothing listens on."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@pytest.fixture
def a_file(tmp_path):
    path = tmp_path / "a-file"
    path.write_text("not a folder")
    return path


# For every command: (what is wrong, the arguments). "missing" is a path that does not exist (or
# cannot be made); commands without an input path, or without a name, leave that case out.
CASES = {
    "rollout": {
        "unknown name": ["--env", "NoSuchRoom-v0"],
        "missing path": ["--backend", "analytic", "--episodes", "1", "--out", "{file}/x.gif"],
        "bad value": ["--episodes", "0"],
        "unknown suffix": ["--episodes", "1", "--out", "{tmp}/x.avi"],
    },
    "export-policy": {
        "missing path": ["--run-dir", "{tmp}/missing-run", "--out", "{tmp}/p.onnx"],
        "bad value": ["--run-dir", "{tmp}", "--out", "{tmp}/p.onnx", "--check-scans", "0"],
        "run folder without a run": ["--run-dir", "{tmp}", "--out", "{tmp}/p.onnx"],
    },
    "evaluate": {
        "unknown name": ["--agent", "no-such-agent"],
        "missing path": ["--agent", "{tmp}/missing-run"],
        "bad value": ["--agent", "random", "--episodes", "0"],
        "run folder without a run": ["--agent", "{tmp}", "--episodes", "1"],
    },
    "collect": {
        "unknown name": ["--preset", "no-such-preset", "--out", "{tmp}/d"],
        "missing path": ["--rooms", "1", "--out", "{file}/data"],
        "bad value": ["--rooms", "-3", "--out", "{tmp}/d"],
        "unreachable cluster": [
            "--rooms", "1", "--out", "{tmp}/d", "--ray-address", "127.0.0.1:{closed_port}"
        ],
    },
    "models": {"unknown name": ["no-such-model"]},
    "import-scans": {
        "missing path": ["--source", "{tmp}/missing.g2o", "--out", "{tmp}/real"],
        "bad value": ["--block-scans", "many", "--out", "{tmp}/real"],
    },
    "train-vae": {
        "unknown name": [
            "--dataset", "{data}", "--run-dir", "{tmp}/run", "--init-from", "no-such-model",
            "--no-fast-cpu",
        ],
        "missing path": ["--dataset", "{tmp}/missing", "--run-dir", "{tmp}/run"],
        "bad value": ["--dataset", "{data}", "--run-dir", "{tmp}/run", "--lr", "0"],
    },
    "export-vae": {
        "missing path": ["--run-dir", "{tmp}/missing", "--name", "my-vae"],
        "bad value": ["--run-dir", "{tmp}", "--name", "../escape"],
    },
    "train": {
        "unknown name": ["--encoder", "nonexistent-model"],
        "missing path": ["--obs", "oracle", "--resume", "--run-dir", "{tmp}/missing"],
        "bad value": ["--steps", "0"],
        "engine without end-to-end encoders": ["--obs", "range-encoder", "--engine", "batched"],
        "not a device": ["--obs", "oracle", "--device", "gpu", "--run-dir", "{tmp}/run"],
    },
    "experiment": {
        "unknown name": ["--setups", "no-such-setup"],
        "missing path": ["--out", "{file}/experiment", "--setups", "oracle-observation"],
        "bad value": ["--setup-steps", "image-vae=lots"],
        "negative gpus": ["--gpus-per-job", "-1", "--setups", "oracle-observation"],
        "gpus without a cluster": [
            "--gpus-per-job", "1", "--setups", "oracle-observation", "--out", "{tmp}/e"
        ],
        "unreachable cluster": [
            "--setups", "oracle-observation", "--out", "{tmp}/e", "--ray-address",
            "127.0.0.1:{closed_port}",
        ],
        "setup name taken": [
            "--setup", "range-vae=range-vae-simple-k16", "--setups", "oracle-observation",
            "--out", "{tmp}/e",
        ],
        "setup encoder that does not resolve": [
            "--setup", "mine=no_such_module:Encoder", "--setups", "oracle-observation",
            "--out", "{tmp}/e",
        ],
    },
    "bench-encoders": {
        "unknown name": ["--dataset", "{data}", "--encoders", "no-such-model", "--out", "{tmp}/o"],
        "missing path": [
            "--dataset", "{tmp}/missing", "--encoders", "image-vae-simple-k16", "--out", "{tmp}/o"
        ],
        "bad value": [
            "--dataset", "{data}", "--encoders", "image-vae-simple-k16", "--out", "{tmp}/o",
            "--max-scans", "0",
        ],
    },
    "sweep-vae": {
        "unknown name": ["--dataset", "{data}", "--out", "{tmp}/o", "--model", "no-such-model"],
        "missing path": ["--dataset", "{tmp}/missing", "--out", "{tmp}/o"],
        "bad value": ["--dataset", "{data}", "--out", "{tmp}/o", "--latent-dim", "16,many"],
        "unreachable cluster": [
            "--dataset", "{data}", "--out", "{tmp}/o", "--ray-address", "127.0.0.1:{closed_port}"
        ],
    },
    "pole-curve": {
        "missing path": ["--run-dir", "{tmp}/missing", "--dataset", "{data}", "--out", "{tmp}/o"],
        "bad value": ["--run-dir", "{tmp}", "--dataset", "{data}", "--out", "{tmp}/o",
                      "--max-scans", "0"],
        "run without snapshots": ["--run-dir", "{tmp}", "--dataset", "{data}", "--out", "{tmp}/o"],
    },
}  # fmt: skip


def test_every_command_has_its_error_cases():
    assert set(CASES) == set(subcommands())


@pytest.mark.parametrize(("command", "case"), [(c, k) for c, cases in CASES.items() for k in cases])
def test_user_errors_are_one_line_on_stderr_and_exit_2(
    command, case, capsys, tmp_path, a_file, request
):
    values = {"tmp": tmp_path, "file": a_file, "closed_port": closed_port()}
    if any("{data}" in word for word in CASES[command][case]):
        values["data"] = request.getfixturevalue("dataset")
    argv = [word.format(**values) for word in CASES[command][case]]
    code, err = run(capsys, command, *argv)
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"lidar-nav {command}: error: "), err


def test_an_unknown_encoder_names_the_bundled_ones(capsys):
    code, err = run(capsys, "train", "--encoder", "nonexistent-model")
    assert code == 2 and "nonexistent-model" in err and "image-vae-simple-k16" in err


def test_a_bug_ends_in_a_traceback_and_a_request_to_report_it(capsys, monkeypatch):
    def broken():
        raise RuntimeError("an internal mistake")

    monkeypatch.setattr("lidar_nav_envs.pretrained.list_models", broken)
    monkeypatch.setattr(cli.encoders, "bundled_name", str)  # let the parser through
    code, err = run(capsys, "models")
    assert code == 1
    assert "Traceback" in err and "an internal mistake" in err and "report it" in err


def test_a_missing_optional_dependency_is_a_user_error_not_a_bug(capsys, monkeypatch):
    from gymnasium.error import DependencyNotInstalled

    message = "reading it needs rosbags: pip install 'lidar-nav-envs[real]'"

    def needs_an_extra():
        raise DependencyNotInstalled(message)

    monkeypatch.setattr("lidar_nav_envs.pretrained.list_models", needs_an_extra)
    monkeypatch.setattr(cli.encoders, "bundled_name", str)  # let the parser through
    code, err = run(capsys, "models")
    assert code == 2 and "Traceback" not in err
    assert err == f"lidar-nav models: error: {message}\n"


@pytest.mark.parametrize("command", list(CASES))
def test_every_flag_has_help_and_shows_its_default(command):
    parser = subcommands()[command]
    text = parser.format_help()
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._VersionAction)):
            continue
        assert action.help, f"{command} {action.option_strings or action.dest} has no help"
        if action.option_strings and action.default not in (None, False, []):
            shown = f"(default:{action.default})".replace(" ", "")
            assert shown in "".join(text.split()), f"{command} {action.option_strings[0]}"


@pytest.mark.parametrize("command", list(CASES))
def test_every_command_describes_itself_with_an_example(command, capsys):
    with pytest.raises(SystemExit) as exit:
        main([command, "--help"])
    out = capsys.readouterr().out
    assert exit.value.code == 0
    description, example = cli.COMMANDS[command]
    assert " ".join(description.split()[:6]) in " ".join(out.split())
    assert f"example:\n  {example}\n" in out and example.startswith(f"lidar-nav {command} ")


def test_top_level_help_says_what_the_tool_is_for_and_version_comes_from_metadata(capsys):
    try:
        main(["--help"])
    except SystemExit as exit:
        assert exit.code == 0
    out = capsys.readouterr().out
    assert "2D-lidar robot navigation" in out and "nothing imports this module" not in out
    with pytest.raises(SystemExit) as exit:
        main(["--version"])
    assert exit.value.code == 0
    assert capsys.readouterr().out.strip() == f"lidar-nav {version('lidar-nav-envs')}"


def test_the_engine_flags_make_the_agent_config():
    from lidar_nav_envs.rl import AgentConfig

    argv = ["train", "--engine", "sb3", "--num-envs", "4", "--batch-size", "256"]
    args = build_parser().parse_args([*argv, "--gradient-steps", "4", "--obs", "oracle"])
    config = _agent_config(args, observation="oracle", encoder=None)
    assert (config.engine, config.num_envs, config.batch_size, config.utd_ratio) == (
        "sb3",
        4,
        256,
        1.0,
    )
    default = _agent_config(build_parser().parse_args(["train"]))
    assert default == AgentConfig()  # the flags' defaults are the config's
    assert default.engine == "batched"


class Restarted(BaseException):
    pass


@pytest.fixture
def execve_calls(monkeypatch):
    """``os.execve`` recorded instead of run, as if jemalloc were installed and not loaded."""
    from lidar_nav_envs import _runtime

    calls = []

    def execve(path, argv, env):
        calls.append((path, argv, env))
        raise Restarted

    monkeypatch.setattr(_runtime, "find_jemalloc", lambda: "/usr/lib/libjemalloc.so.2")
    monkeypatch.delenv("LD_PRELOAD", raising=False)
    monkeypatch.delenv(_runtime.OPT_OUT_VARIABLE, raising=False)
    monkeypatch.setattr(os, "execve", execve)
    return calls


TORCH_COMMANDS = ("train-vae", "train", "experiment", "bench-encoders", "sweep-vae", "pole-curve")


def test_torch_commands_restart_the_process_with_its_own_arguments(
    tmp_path, monkeypatch, execve_calls
):
    argv = ["train-vae", "--dataset", str(tmp_path), "--run-dir", str(tmp_path / "run")]
    monkeypatch.setattr(sys, "argv", ["lidar-nav", *argv])
    with pytest.raises(Restarted):
        main()
    ((path, restarted, env),) = execve_calls
    assert path == sys.executable
    assert restarted == [sys.executable, "-m", "lidar_nav_envs.cli", *argv]
    assert "jemalloc" in env["LD_PRELOAD"]


@pytest.mark.parametrize("command", TORCH_COMMANDS)
def test_main_with_its_own_argv_never_replaces_the_calling_process(
    command, tmp_path, a_file, monkeypatch, execve_calls, capsys, request
):
    """A test or a script calling ``main(argv)`` keeps its process; ``--no-fast-cpu`` is for
    the process's own command line."""
    assert "--no-fast-cpu" in subcommands()[command].format_help()
    monkeypatch.setattr(sys, "argv", ["host-program", "--host-flag"])
    monkeypatch.delenv("THP_MEM_ALLOC_ENABLE", raising=False)
    values = {"tmp": tmp_path, "file": a_file}
    words = CASES[command]["missing path"]
    if any("{data}" in word for word in words):
        values["data"] = request.getfixturevalue("dataset")
    code, err = run(capsys, command, *[word.format(**values) for word in words])
    assert code == 2, err
    assert execve_calls == [] and "THP_MEM_ALLOC_ENABLE" not in os.environ


def test_recorded_command_lines_hold_no_absolute_paths(tmp_path):
    words = cli._portable(["export-vae", "--run-dir", str(tmp_path / "run"), f"--out={tmp_path}"])
    assert words[0:2] == ["export-vae", "--run-dir"]
    assert not any(os.path.isabs(w.partition("=")[2] or w) for w in words)
    assert os.path.abspath(words[2]) == str(tmp_path / "run")
