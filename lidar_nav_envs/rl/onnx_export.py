"""A trained agent as one ONNX model, from what the robot measures to the action.

:func:`export_policy` writes ``policy.onnx`` (the whole pipeline: the scan's preprocessing that
is torch code, the frozen or end-to-end encoder, the actor, the action's scaling) and beside it
``policy.json`` (the run, opset, inputs with shapes and units, the check) and, for agents that
read occupancy images, ``occupancy_image.py`` (:mod:`lidar_nav_envs.rl.robot_image`: the image
drawn with numpy alone). The inputs:

- ``scan``: ``(N, num_beams)`` float32 ranges in metres, ``0.0`` = no return (range VAE
  latents, the ranges setup, the end-to-end range encoder); or ``image``: ``(N, 1, size, size)``
  float32 occupancy images, ``1.0`` = occupied (image VAE latents, the end-to-end image encoder);
- ``goal``: ``(N, 2)`` float32, the target in the robot frame in metres, where the setup
  observes it.

The output ``action`` ``(N, 2)`` float32 is the env's action: the next target ``(x, y)`` in
metres in the robot frame (x forward, y left), in ``[-2, 2]^2``.

The export is checked: seeded env scans go through onnxruntime and through the torch modules,
and through the loaded policy on the env's own observations; the largest differences are
printed and recorded. The graph computes in fp32; the sidecar's ``precision`` says so beside the
precision the agent trained with (its run record's, which the loaded policy uses on any
machine), and ``machine`` what ran the check. Needs ``pip install 'lidar-nav-envs[onnx]'``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lidar_nav_envs._runtime import machine_record
from lidar_nav_envs.io import atomic_write, write_json
from lidar_nav_envs.rl.config import run_precision
from lidar_nav_envs.rl.policy import AgentPolicy, load_agent

OPSET = 18
"""The ONNX opset written (torch's exporter's default; onnxruntime 1.16+ runs it)."""
IMAGE_FILE = "occupancy_image.py"
"""The numpy preprocessing beside a policy that reads occupancy images."""
CHECK_SEED = 0
"""Seeds the check's env walk (its resets and random actions)."""


@dataclass(frozen=True)
class PolicyExport:
    """What :func:`export_policy` wrote and measured.

    Attributes:
        onnx_path, sidecar_path: the model and its JSON sidecar.
        preprocessing_path: ``occupancy_image.py`` beside an image policy, else ``None``.
        max_abs_diff_torch: the largest ``|onnxruntime - torch|`` over the check's actions
            (metres), on the same inputs.
        max_abs_diff_policy: the largest ``|onnxruntime - policy(obs)|`` (metres), where the
            loaded policy reads the env's own observation of the same state (its wrappers, and
            the encoder at the precision the agent trained with).
        scans: scans in the check.
    """

    onnx_path: Path
    sidecar_path: Path
    preprocessing_path: Path | None
    max_abs_diff_torch: float
    max_abs_diff_policy: float
    scans: int


def _onnx_modules() -> tuple[Any, Any]:
    try:
        import onnx
        import onnxruntime
    except ImportError as error:
        raise ImportError(
            f"exporting a policy to ONNX needs onnx and onnxruntime ({error.name} is missing): "
            "pip install 'lidar-nav-envs[onnx]'"
        ) from error
    return onnx, onnxruntime


def sensor_policy(policy: AgentPolicy) -> tuple[Any, str, str | None]:
    """The torch :class:`~lidar_nav_envs.rl.policy_networks.SensorPolicy` of ``policy``, its
    sensor input's name (``"scan"`` or ``"image"``) and the key its entry has in the agent's
    ``Dict`` observation (``None``: a ``Box``)."""
    from torch import nn

    from lidar_nav_envs.rl.policy_networks import (
        EncoderMean,
        FilledRanges,
        ImageAsObserved,
        SensorPolicy,
    )

    config = policy.config
    observation = config.observation
    if observation == "oracle":
        raise ValueError(
            f"{policy.run_dir} holds an oracle agent: it observes privileged state no sensor "
            "gives, so it has no sensor pipeline to export"
        )
    lidar = _lidar(policy)
    if observation == "latent":
        module = getattr(policy.encoder, "module", None)
        vae = getattr(module, "vae", module)  # an agent's encoder wraps its VAE
        if vae is None or not hasattr(vae, "encode"):
            raise ValueError(
                f"encoder {config.encoder!r} is not a torch module, so it cannot go into the "
                "ONNX graph; export agents of torch encoders (bundled models, export-vae)"
            )
        observe, sensor, key = EncoderMean(vae.float()), _sensor_of(vae.input_kind), "latent"
    elif observation == "ranges":
        observe, sensor, key = FilledRanges(lidar.max_range, lidar.full_circle), "scan", "scan"
    elif observation == "range-encoder":
        observe, sensor, key = nn.Identity(), "scan", "scan"
    else:  # image-encoder
        observe, sensor, key = ImageAsObserved(), "image", "image"
    if not config.goal_in_observation:
        key = None
    return SensorPolicy(observe, policy.network, key).eval(), sensor, key


def _sensor_of(input_kind: str) -> str:
    return "image" if input_kind == "image" else "scan"


def _lidar(policy: AgentPolicy) -> Any:
    env = policy.make_env()
    try:
        return env.unwrapped.lidar
    finally:
        env.close()


def export_policy(
    run_dir: str | os.PathLike,
    out: str | os.PathLike,
    *,
    check_scans: int = 1_000,
    trust_pickle: bool = False,
    command: str = "",
) -> PolicyExport:
    """Write the agent of ``run_dir`` as the ONNX model ``out`` (see the module docstring).

    ``check_scans``: env scans (a seeded random walk) to compare onnxruntime with torch on.
    ``trust_pickle``: as :func:`~lidar_nav_envs.rl.load_agent`. ``command``: recorded.

    Raises:
        ImportError: onnx or onnxruntime is missing (the message names the extra).
        ValueError: the run holds no agent, or one whose pipeline does not export.
    """
    onnx, onnxruntime = _onnx_modules()
    import torch

    out = Path(out)
    if out.suffix != ".onnx":
        raise ValueError(f"--out must name a .onnx file, got {out}")
    if check_scans < 1:
        raise ValueError(f"check_scans must be at least 1, got {check_scans}")
    policy = load_agent(run_dir, trust_pickle=trust_pickle)
    graph, sensor, key = sensor_policy(policy)
    lidar = _lidar(policy)
    raw, observations = _check_data(policy, check_scans)
    image = _image_parameters(policy, lidar) if sensor == "image" else None
    inputs = _sensor_inputs(raw, key, image)
    names = list(inputs)
    example = tuple(torch.from_numpy(inputs[n][:2]) for n in names)
    batch = torch.export.Dim("N", min=1)
    with torch.inference_mode(False), torch.no_grad():
        program = torch.onnx.export(
            graph,
            example,
            input_names=names,
            output_names=["action"],
            dynamic_shapes=tuple({0: batch} for _ in names),
            opset_version=OPSET,
            dynamo=True,
            verbose=False,
        )
    model = program.model_proto
    onnx.checker.check_model(model)
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(out) as handle:
        handle.write(model.SerializeToString())

    session = onnxruntime.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    exported = session.run(["action"], inputs)[0]
    with torch.no_grad():
        reference = graph(*(torch.from_numpy(inputs[n]) for n in names)).numpy()
    from_env = policy.act(observations)
    diff_torch = float(np.max(np.abs(exported - reference)))
    diff_policy = float(np.max(np.abs(exported - from_env)))

    preprocessing = None
    if image is not None:
        preprocessing = out.parent / IMAGE_FILE
        from lidar_nav_envs.rl import robot_image

        with atomic_write(preprocessing, "w") as handle:
            handle.write(Path(robot_image.__file__).read_text())
    sidecar = out.with_suffix(".json")
    write_json(
        sidecar,
        _sidecar(
            policy,
            out,
            inputs,
            lidar=lidar,
            image=image,
            check={
                "scans": check_scans,
                "env_id": policy.config.env_id,
                "seed": CHECK_SEED,
                "max_abs_diff_onnx_vs_torch": diff_torch,
                "max_abs_diff_onnx_vs_policy": diff_policy,
                "units": "metres (action)",
                "onnxruntime": onnxruntime.__version__,
                "torch": torch.__version__,
            },
            command=command,
        ),
    )
    return PolicyExport(out, sidecar, preprocessing, diff_torch, diff_policy, check_scans)


def _check_data(policy: AgentPolicy, count: int) -> tuple[list[Any], list[Any]]:
    """``count`` raw observations (the scan, beside the goal where the setup has it) along a
    seeded random walk, and the agent's own observations of the same states (two envs of the
    same seeds in lockstep)."""
    from lidar_nav_envs.rl.envs import make_env

    config = policy.config
    envs = (make_env(config, observation="scan"), policy.make_env())
    rng = np.random.default_rng(CHECK_SEED)
    found: tuple[list[Any], list[Any]] = ([], [])
    try:
        seed = int(rng.integers(2**31))
        pair = [env.reset(seed=seed)[0] for env in envs]
        while len(found[0]) < count:
            for kept, obs in zip(found, pair, strict=True):
                kept.append(obs)
            action = rng.uniform(-2.0, 2.0, 2).astype(np.float32)
            steps = [env.step(action) for env in envs]
            pair = [step[0] for step in steps]
            if steps[0][2] or steps[0][3]:
                seed = int(rng.integers(2**31))
                pair = [env.reset(seed=seed)[0] for env in envs]
    finally:
        for env in envs:
            env.close()
    return found


def _image_parameters(policy: AgentPolicy, lidar: Any) -> dict[str, Any]:
    """The occupancy image's parameters, as :mod:`~lidar_nav_envs.rl.robot_image` takes them."""
    from lidar_nav_envs.preprocessing import OccupancyImageConfig

    config = getattr(policy.encoder, "image_config", None) or OccupancyImageConfig()
    return {
        "beam_angles": [float(a) for a in lidar.beam_angles],
        "mount": [float(lidar.mount_x), float(lidar.mount_y)],
        "size": int(config.size),
        "extent": float(config.extent),
        "max_range": float(config.max_range),
    }


def _sensor_inputs(
    raw: list[Any], key: str | None, image: dict[str, Any] | None
) -> dict[str, np.ndarray]:
    """The ONNX inputs of raw observations: the scan (or its image), then the goal."""
    scans = np.stack([np.asarray(o["scan"] if key else o, dtype=np.float32) for o in raw])
    if image is None:
        inputs = {"scan": scans}
    else:
        from lidar_nav_envs.rl.robot_image import drawer

        inputs = {"image": drawer(image)(scans)}
    if key is not None:
        inputs["goal"] = np.stack([np.asarray(o["goal"], dtype=np.float32) for o in raw])
    return inputs


def _policy_precision(policy: AgentPolicy) -> str:
    """The precision the loaded policy computes in (its frozen encoder's; otherwise fp32)."""
    return str(getattr(policy.encoder, "precision", "fp32"))


def _precision_entry(policy: AgentPolicy) -> dict[str, str]:
    """The sidecar's ``precision``: what the ONNX graph computes, what the agent trained with
    (its run record), and what the check's policy computed (the same: the run's own)."""
    trained = run_precision(policy.config)
    entry = {
        "onnx_graph": "fp32",
        "agent_trained_with": trained,
        "policy_in_check": _policy_precision(policy),
    }
    if trained != "fp32":
        entry["note"] = (
            f"the graph computes in fp32 where the agent trained on {trained} latents: "
            "check.max_abs_diff_onnx_vs_policy measures what that changes"
        )
    return entry


def _sidecar(
    policy: AgentPolicy,
    out: Path,
    inputs: dict[str, np.ndarray],
    *,
    lidar: Any,
    image: dict[str, Any] | None,
    check: dict[str, Any],
    command: str,
) -> dict[str, Any]:
    units = {
        "scan": "ranges in metres in the sensor frame, 0.0 = no return",
        "image": "occupancy image, 1.0 = occupied; robot at the centre, +x up (row 0), +y left "
        f"(column 0); draw it with {IMAGE_FILE} (numpy only) from the scan",
        "goal": "the target's (x, y) in the robot frame, metres (x forward, y left)",
    }
    config = policy.config
    record: dict[str, Any] = {
        "model": out.name,
        "opset": OPSET,
        "run": {
            "run_dir": str(policy.run_dir),
            "engine": config.engine,
            "observation": config.observation,
            "encoder": config.encoder if config.observation == "latent" else None,
            "env_id": config.env_id,
            "seed": config.seed,
            "steps": policy.steps,
            "goal_in_observation": config.goal_in_observation,
        },
        "inputs": [
            {
                "name": name,
                "shape": ["N", *array.shape[1:]],
                "dtype": "float32",
                "units": units[name],
            }
            for name, array in inputs.items()
        ],
        "output": {
            "name": "action",
            "shape": ["N", 2],
            "dtype": "float32",
            "units": "the next target (x, y) in the robot frame, metres (x forward, y left), "
            "in [-2, 2]^2",
        },
        "lidar": {
            "num_beams": int(lidar.num_beams),
            "max_range": float(lidar.max_range),
            "fov_deg": float(getattr(lidar, "fov_deg", 360.0)),
        },
        "precision": _precision_entry(policy),
        "check": check,
        "machine": machine_record(precision=_policy_precision(policy)),
        "command": command,
    }
    if image is not None:
        record["image"] = {**image, "preprocessing": IMAGE_FILE}
    return record


__all__ = ["CHECK_SEED", "IMAGE_FILE", "OPSET", "PolicyExport", "export_policy", "sensor_policy"]
