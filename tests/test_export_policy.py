"""lidar-nav export-policy: a trained agent as one ONNX model, checked against torch."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from budgets_for_tests import TINY_TD3

pytest.importorskip("stable_baselines3")
pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")

from lidar_nav_envs.cli import main
from lidar_nav_envs.rl import AgentConfig, train_agent
from lidar_nav_envs.rl.onnx_export import export_policy

TINY = dict(TINY_TD3, total_steps=200)
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "run_onnx_policy.py"


def run_example_as_on_a_robot(onnx_path: Path) -> str:
    """The example's output, run with numpy and onnxruntime alone (neither torch nor
    lidar_nav_envs imported)."""
    code = (
        f"import runpy, sys; sys.argv = ['x', {str(onnx_path)!r}]; "
        f"runpy.run_path({str(EXAMPLE)!r}, run_name='__main__'); "
        "assert 'torch' not in sys.modules and 'lidar_nav_envs' not in sys.modules"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return done.stdout


@pytest.fixture(scope="module")
def range_vae_agent(tmp_path_factory):
    """A batched-engine agent on a bundled range VAE's latent beside the goal."""
    run_dir = tmp_path_factory.mktemp("agent") / "run"
    config = AgentConfig(
        observation="latent", encoder="range-vae-simple-k16", goal_in_observation=True, **TINY
    )
    train_agent(config, run_dir, progress=False)
    return run_dir


def test_the_command_exports_the_pipeline_from_the_scan_and_checks_it(
    range_vae_agent, tmp_path, capsys
):
    out = tmp_path / "policy" / "policy.onnx"
    assert main(["export-policy", "--run-dir", str(range_vae_agent), "--out", str(out),
                 "--check-scans", "64"]) == 0  # fmt: skip
    printed = capsys.readouterr().out
    assert "max |onnxruntime - torch| =" in printed
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert [(i["name"], i["shape"]) for i in sidecar["inputs"]] == [
        ("scan", ["N", 1080]),
        ("goal", ["N", 2]),
    ]
    assert "metres" in sidecar["inputs"][0]["units"] and sidecar["output"]["shape"] == ["N", 2]
    assert sidecar["run"]["engine"] == "batched" and sidecar["opset"] == 18
    check = sidecar["check"]
    assert check["scans"] == 64
    # float32 rounding of two runtimes (the range VAE's convolutions, the actor)
    assert check["max_abs_diff_onnx_vs_torch"] < 1e-4
    assert check["max_abs_diff_onnx_vs_policy"] < 1e-4
    assert not (out.parent / "occupancy_image.py").exists()

    assert "next target: x =" in run_example_as_on_a_robot(out)


def test_on_a_cpu_with_bf16_the_export_check_passes_and_says_fp32(
    range_vae_agent, tmp_path, monkeypatch
):
    """Regression: on a CPU with AVX512-BF16 the agent loaded with bf16 latents ("auto") while
    the graph computes in fp32: max |onnxruntime - policy| 0.0094 against 1e-4."""
    from lidar_nav_envs import _runtime

    monkeypatch.setattr(_runtime, "cpu_has_native_bf16", lambda: True)
    done = export_policy(range_vae_agent, tmp_path / "policy.onnx", check_scans=16)
    sidecar = json.loads(done.sidecar_path.read_text())
    assert sidecar["check"]["max_abs_diff_onnx_vs_policy"] < 1e-4
    assert sidecar["precision"] == {
        "onnx_graph": "fp32",
        "agent_trained_with": "fp32",
        "policy_in_check": "fp32",
    }
    assert sidecar["machine"]["precision"] == "fp32"


def test_the_ranges_setup_fills_invalid_beams_inside_the_graph(tmp_path):
    run_dir = tmp_path / "run"
    train_agent(AgentConfig(observation="ranges", encoder=None, **TINY), run_dir, progress=False)
    done = export_policy(run_dir, tmp_path / "ranges.onnx", check_scans=64)
    assert done.max_abs_diff_torch < 1e-4 and done.max_abs_diff_policy < 1e-4
    import onnxruntime

    session = onnxruntime.InferenceSession(str(done.onnx_path))
    scans = np.full((2, 1080), 3.0, dtype=np.float32)
    scans[1, ::3] = 0.0  # every third beam without a return: interpolated, as the wrapper does
    actions = session.run(["action"], {"scan": scans})[0]
    assert np.allclose(actions[0], actions[1], atol=1e-5)


def test_the_robots_image_preprocessing_draws_what_the_package_draws():
    from lidar_nav_envs.preprocessing import occupancy_images
    from lidar_nav_envs.rl.robot_image import occupancy_images as robot_images
    from lidar_nav_envs.sensor import LidarConfig

    rng = np.random.default_rng(7)
    for lidar in (LidarConfig(), LidarConfig(num_beams=180, fov_deg=180.0, mount_x=0.2)):
        scans = rng.uniform(-1.0, 12.0, (200, lidar.num_beams)).astype(np.float32)
        scans[0, :5], scans[1, :5] = np.nan, np.inf
        drawn = robot_images(
            scans, beam_angles=lidar.beam_angles, mount=(lidar.mount_x, lidar.mount_y)
        )
        np.testing.assert_array_equal(drawn[:, 0].astype(bool), occupancy_images(scans, lidar))


def test_an_oracle_agent_has_no_sensor_pipeline_to_export(tmp_path):
    run_dir = tmp_path / "run"
    train_agent(AgentConfig(observation="oracle", encoder=None, **TINY), run_dir, progress=False)
    with pytest.raises(ValueError, match="privileged state"):
        export_policy(run_dir, tmp_path / "oracle.onnx", check_scans=4)


def test_without_onnxruntime_the_command_names_the_extra(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)
    assert main(["export-policy", "--run-dir", str(tmp_path), "--out", "x.onnx"]) == 2
    err = capsys.readouterr().err
    assert "pip install 'lidar-nav-envs[onnx]'" in err and err.count("\n") == 1


@pytest.mark.slow
def test_an_image_vae_agent_exports_from_the_occupancy_image(tmp_path):
    run_dir = tmp_path / "run"
    config = AgentConfig(observation="latent", encoder="image-vae-simple-k16", **TINY)
    train_agent(config, run_dir, progress=False)
    out = tmp_path / "image.onnx"
    done = export_policy(run_dir, out, check_scans=16)
    assert done.max_abs_diff_torch < 1e-4 and done.max_abs_diff_policy < 1e-4
    assert done.preprocessing_path is not None and done.preprocessing_path.is_file()
    sidecar = json.loads(out.with_suffix(".json").read_text())
    assert sidecar["inputs"][0]["shape"][1:] == [1, 320, 320]
    assert "next target: x =" in run_example_as_on_a_robot(out)
