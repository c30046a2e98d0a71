"""``lidar-nav export-policy``: a trained agent as one ONNX model, from the scan to the action."""

from __future__ import annotations

import argparse
import json

from lidar_nav_envs.cli._common import POSITIVE, existing_folder

COMMANDS: dict[str, tuple[str, str]] = {
    "export-policy": (
        "Write a trained agent (either engine) as one ONNX model from what the robot measures "
        "(the scan in metres, or the occupancy image drawn by the numpy file written beside "
        "it; plus the goal where the agent observes one) to the action in metres; checked "
        "against torch with onnxruntime on seeded env scans, the largest difference printed "
        "and recorded in the JSON sidecar. Needs pip install 'lidar-nav-envs[onnx]'.",
        "lidar-nav export-policy --run-dir runs/agent --out policy.onnx",
    ),
}
"""Each command's description and example, as its ``--help`` shows them."""


def add_export_policy(commands) -> None:
    export = commands.add_parser("export-policy", help="write a trained agent as an ONNX model")
    export.add_argument(
        "--run-dir",
        required=True,
        type=existing_folder,
        help="a run folder of lidar-nav train, or one seed's folder of lidar-nav experiment",
    )
    export.add_argument(
        "--out", required=True, help="the .onnx file (its .json sidecar is written beside it)"
    )
    export.add_argument(
        "--check-scans",
        type=POSITIVE,
        default=1_000,
        help="seeded env scans that onnxruntime and torch are compared on",
    )
    export.add_argument(
        "--trust-pickle",
        action="store_true",
        help="load a stable-baselines3 run without policy.safetensors from its model.zip, "
        "which unpickles (only for runs you made yourself)",
    )
    export.set_defaults(run=_export_policy)


def _export_policy(args: argparse.Namespace) -> int:
    from lidar_nav_envs.rl.onnx_export import export_policy

    done = export_policy(
        args.run_dir,
        args.out,
        check_scans=args.check_scans,
        trust_pickle=args.trust_pickle,
        command=args.command_line,
    )
    print(f"exported {args.run_dir} to {done.onnx_path} (sidecar {done.sidecar_path.name})")
    if done.preprocessing_path is not None:
        print(f"the occupancy image is drawn by {done.preprocessing_path} (numpy only)")
    print(
        f"checked on {done.scans} env scans: max |onnxruntime - torch| = "
        f"{done.max_abs_diff_torch:.3g} m, max |onnxruntime - policy on the env's "
        f"observations| = {done.max_abs_diff_policy:.3g} m"
    )
    note = json.loads(done.sidecar_path.read_text())["precision"].get("note")
    if note:
        print(note)
    return 0
