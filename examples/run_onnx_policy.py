"""Run an agent exported by `lidar-nav export-policy` as a robot would: numpy and onnxruntime only.

    lidar-nav export-policy --run-dir runs/agent --out policy/policy.onnx
    python examples/run_onnx_policy.py policy/policy.onnx [--scans scans.npy] [--goal 1.0 0.5]

Nothing here imports torch or lidar_nav_envs: the sidecar `policy.json` beside the model says
what the inputs are (names, shapes, units), and an image policy's `occupancy_image.py` (numpy
only) draws the occupancy image from the scan. `--scans`: a `.npy` of `(N, num_beams)` ranges in
metres (0.0 = no return); without it, one synthetic scan of a round room of radius 3 m.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path

import numpy as np
import onnxruntime


def load_preprocessing(folder: Path):
    """The numpy module `occupancy_image.py` that export-policy wrote beside an image policy."""
    spec = importlib.util.spec_from_file_location("occupancy_image", folder / "occupancy_image.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def policy_inputs(sidecar: dict, folder: Path, scans: np.ndarray, goal: np.ndarray) -> dict:
    """The model's inputs from scans `(N, num_beams)` in metres and one goal `(2,)` in metres
    in the robot frame (x forward, y left)."""
    names = [entry["name"] for entry in sidecar["inputs"]]
    inputs = {}
    if "image" in names:
        draw = load_preprocessing(folder).drawer(sidecar["image"])
        inputs["image"] = draw(scans)
    else:
        inputs["scan"] = scans.astype(np.float32)
    if "goal" in names:
        inputs["goal"] = np.repeat(goal[None].astype(np.float32), len(scans), axis=0)
    return inputs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, help="the .onnx file (its .json sidecar beside it)")
    parser.add_argument("--scans", type=Path, help="a .npy of (N, num_beams) ranges in metres")
    parser.add_argument(
        "--goal", type=float, nargs=2, default=(1.0, 0.5), help="target x y, metres, robot frame"
    )
    args = parser.parse_args()
    sidecar = json.loads(args.model.with_suffix(".json").read_text())
    beams = sidecar["lidar"]["num_beams"]
    scans = np.load(args.scans) if args.scans else np.full((1, beams), 3.0, dtype=np.float32)
    session = onnxruntime.InferenceSession(str(args.model), providers=["CPUExecutionProvider"])
    inputs = policy_inputs(sidecar, args.model.parent, scans, np.asarray(args.goal))
    (actions,) = session.run(["action"], inputs)
    for action in actions:
        print(f"next target: x = {action[0]:+.3f} m (forward), y = {action[1]:+.3f} m (left)")


if __name__ == "__main__":
    main()
