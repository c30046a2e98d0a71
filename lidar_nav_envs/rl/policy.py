"""A trained agent as an artifact: :func:`load_agent` turns a run folder into an
:class:`AgentPolicy`, the deterministic policy with the observation pipeline it was trained on.

Both engines load without unpickling anything:

- ``"batched"``: the actor of one seed, read from the stack's ``checkpoint.safetensors``. A
  ``lidar-nav train`` run folder holds that checkpoint itself; a seed folder of
  ``lidar-nav experiment`` (``<setup>/seed-<k>/``) finds it in the stack folder beside it
  (``<setup>/engine-seeds-<k1>-<k2>.../``, whose ``engine.json`` lists its seeds in the order
  of the stacked networks).
- ``"sb3"``: stable-baselines3's policy rebuilt from ``config.json`` and its weights read from
  ``policy.safetensors``. Only a run without that file (its ``model.zip`` alone, which
  unpickles) needs ``trust_pickle=True``.

Importing this module imports neither torch nor stable-baselines3; :func:`load_agent` does.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from lidar_nav_envs.global_rngs import global_rngs_kept
from lidar_nav_envs.rl.config import AgentConfig, TrainingRunError, read_agent_config
from lidar_nav_envs.rl.envs import frozen_encoder, make_env

ENGINE_RECORD = "engine.json"
"""The batched engine's record of a stack (its seeds, settings and setup)."""


@dataclass(frozen=True)
class AgentPolicy:
    """The deterministic policy of a trained TD3 agent, with the observation pipeline it saw.

    Call it on one observation of the env that :meth:`make_env` builds, or :meth:`act` on a
    batch: the action is the env's, a target ``(x, y)`` in metres in the robot frame (x
    forward, y to the left), float32 in ``[-2, 2]^2``; no exploration noise.

    Attributes:
        config: the run's :class:`~lidar_nav_envs.rl.AgentConfig` (its ``config.json``).
        run_dir: the run folder it was loaded from (a seed's folder for an experiment).
        observation_space: one observation as the agent sees it (a latent, the scan, the
            occupancy image, ranges or the oracle state, beside the goal where the setup has it).
        action_space: the env's action box (metres, robot frame).
        network: the torch module ``observation -> action`` (tensors; actions in metres) on
            the CPU in eval mode; :mod:`lidar_nav_envs.rl.onnx_export` exports it.
        encoder: the setup's frozen encoder (``"latent"``; at the precision the run trained
            with), else ``None``.
        steps: env steps the agent trained for (its last evaluation), ``None`` before any.
    """

    config: AgentConfig
    run_dir: Path
    observation_space: gym.Space
    action_space: spaces.Box
    network: Any
    encoder: Any = None
    steps: int | None = None

    @property
    def engine(self) -> str:
        """``"batched"`` or ``"sb3"``: who trained it."""
        return str(self.config.engine)

    def __call__(self, observation: Any) -> np.ndarray:
        """The action ``(2,)`` float32 (metres, robot frame) for one observation."""
        if isinstance(self.observation_space, spaces.Dict):
            if not isinstance(observation, Mapping):
                raise ValueError(
                    f"the agent observes a Dict with keys {sorted(self.observation_space.spaces)}, "
                    f"got {type(observation).__name__}"
                )
            batch: Any = {k: np.asarray(v)[None] for k, v in observation.items()}
        else:
            batch = np.asarray(observation)[None]
        return self.act(batch)[0]

    def act(self, observations: Any) -> np.ndarray:
        """Actions ``(N, 2)`` float32 (metres, robot frame) for a batch of observations.

        ``observations``: a stacked batch (an array ``(N, *shape)``, or for a ``Dict`` space a
        dict of such arrays, as a vector env returns them) or a sequence of single
        observations.
        """
        import torch

        tensors = self._tensors(observations)
        with torch.inference_mode():
            actions = self.network(tensors)
        return actions.numpy().astype(np.float32, copy=False)

    def make_env(self, env_id: str | None = None, **kwargs: Any) -> gym.Env:
        """The env the agent was trained on: the same env arguments, observation wrappers and
        frozen encoder; ``env_id`` (e.g. ``"ClutteredRoom-v0"``, ``"RealScanReplay-v0"``) puts
        the same pipeline on another env, where its observation fits the agent's.

        ``kwargs`` go to ``gymnasium.make`` (e.g. ``render_mode``, ``max_episode_steps``).

        Raises:
            ValueError: ``env_id`` is not registered, or its observation does not fit the agent.
        """
        config = self.config if env_id is None else replace(self.config, env_id=env_id)
        try:
            env = make_env(config, encoder=self.encoder, **kwargs)
        except (ValueError, TypeError) as error:
            raise ValueError(
                f"the agent of {self.run_dir} does not fit {config.env_id}: {error}"
            ) from error
        problem = _misfit(env.observation_space, self.observation_space)
        if problem:
            env.close()
            raise ValueError(f"the agent of {self.run_dir} does not fit {config.env_id}: {problem}")
        return env

    def _tensors(self, observations: Any) -> Any:
        """A batch (stacked or as a sequence) -> float-ready tensors of the space's shapes."""
        import torch

        space = self.observation_space
        if isinstance(observations, Sequence) and not isinstance(observations, np.ndarray):
            if isinstance(space, spaces.Dict):
                observations = {
                    k: np.stack([np.asarray(o[k]) for o in observations]) for k in space.spaces
                }
            else:
                observations = np.stack([np.asarray(o) for o in observations])

        def tensor(array: Any, box: gym.Space, name: str) -> torch.Tensor:
            array = np.asarray(array)
            if array.shape[1:] != box.shape:
                shape = ", ".join(str(n) for n in box.shape)
                raise ValueError(
                    f"the agent's {name} observations have shape (N, {shape}), got {array.shape}"
                )
            return torch.from_numpy(np.ascontiguousarray(array, dtype=box.dtype))

        if isinstance(space, spaces.Dict):
            if not isinstance(observations, Mapping) or set(observations) != set(space.spaces):
                given = sorted(observations) if isinstance(observations, Mapping) else "an array"
                raise ValueError(
                    f"the agent observes a Dict with keys {sorted(space.spaces)}, got {given}"
                )
            return {k: tensor(observations[k], space[k], k) for k in space.spaces}
        return tensor(observations, space, "")


def _misfit(got: gym.Space, want: gym.Space) -> str:
    """What keeps observations of ``got`` from fitting an agent of ``want`` (``""``: nothing)."""
    if isinstance(want, spaces.Dict):
        if not isinstance(got, spaces.Dict) or set(got.spaces) != set(want.spaces):
            keys = sorted(got.spaces) if isinstance(got, spaces.Dict) else "a plain Box"
            return f"it observes {keys}, the agent {sorted(want.spaces)}"
        return next((f"{k}: {p}" for k in want.spaces if (p := _misfit(got[k], want[k]))), "")
    if not isinstance(got, spaces.Box) or got.shape != want.shape or got.dtype != want.dtype:
        return f"it observes {got}, the agent {want}"
    return ""


def load_agent(run_dir: str | os.PathLike, *, trust_pickle: bool = False) -> AgentPolicy:
    """The trained agent in ``run_dir`` as an :class:`AgentPolicy` (CPU, eval mode).

    ``run_dir``: a ``lidar-nav train`` run folder or one seed's folder of
    ``lidar-nav experiment`` (``<out>/<setup>/seed-<k>``), of either engine.
    ``trust_pickle``: a stable-baselines3 run that has no ``policy.safetensors`` (made before
    it was saved) loads its ``model.zip``, which unpickles and could run code: only with
    ``trust_pickle=True``, for runs you made yourself. Nothing else is unpickled.

    Loading leaves the caller's global generators (Python's, numpy's, torch's) as they were:
    rebuilding a stable-baselines3 agent seeds them, building networks draws from them.

    Raises:
        TrainingRunError (a ``ValueError``): the folder holds no trained agent; the message
            says what it holds and what to load instead.
    """
    folder = Path(run_dir)
    if not (folder / "config.json").is_file() and (folder / ENGINE_RECORD).is_file():
        seeds = _record(folder / ENGINE_RECORD).get("seeds", [])
        raise TrainingRunError(
            f"{folder} is the batched engine's folder of a stack of seeds {seeds}: load one "
            f"seed's folder beside it (e.g. {folder.parent / f'seed-{seeds[0] if seeds else 0}'})"
        )
    config = read_agent_config(folder)
    with global_rngs_kept():
        encoder = frozen_encoder(config)
        if config.engine == "batched":
            return _load_batched(folder, config, encoder)
        return _load_sb3(folder, config, encoder, trust_pickle)


def _record(path: Path) -> dict[str, Any]:
    try:
        record = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise TrainingRunError(f"{path} is not a JSON record: {error}") from error
    if not isinstance(record, dict):
        raise TrainingRunError(f"{path} is not a JSON record of the engine")
    return record


def _stack_of(folder: Path, config: AgentConfig) -> tuple[Path, int]:
    """The batched engine's folder that trained ``folder``'s seed, and the seed's member index."""
    candidates = [folder / ENGINE_RECORD] if (folder / ENGINE_RECORD).is_file() else []
    candidates = candidates or sorted(folder.parent.glob(f"engine-seeds-*/{ENGINE_RECORD}"))
    for path in candidates:
        seeds = [int(s) for s in _record(path).get("seeds", [])]
        if config.seed in seeds:
            return path.parent, seeds.index(config.seed)
    raise TrainingRunError(
        f"{folder} is a batched-engine run of seed {config.seed}, but neither it nor a stack "
        f"folder beside it (engine-seeds-*/{ENGINE_RECORD}) holds that seed's engine state"
    )


def _load_batched(folder: Path, config: AgentConfig, encoder: Any) -> AgentPolicy:
    from safetensors import SafetensorError, safe_open

    from lidar_nav_envs.rl.policy_networks import StackMemberActor
    from lidar_nav_envs.rl.sb3 import trained_steps
    from lidar_nav_envs.td3.training import CHECKPOINT

    stack, member = _stack_of(folder, config)
    path = stack / CHECKPOINT
    if not path.is_file():
        raise TrainingRunError(
            f"{stack} has no {CHECKPOINT}: the engine writes it after the first epoch (an "
            "experiment trained in other storage keeps it there)"
        )
    try:
        with safe_open(str(path), framework="pt") as handle:
            names = sorted(
                (k for k in handle.keys() if k.startswith("actor.") and k[6:].isdigit()),
                key=lambda k: int(k[6:]),
            )
            layers = [handle.get_tensor(k)[member] for k in names]
    except (SafetensorError, OSError) as error:
        raise TrainingRunError(f"{path} is not a safetensors checkpoint: {error}") from error
    if len(layers) < 2 or len(layers) % 2:
        raise TrainingRunError(f"{path} holds no actor networks of the engine")
    env = make_env(config, encoder=encoder)
    try:
        observation_space, action_space = env.observation_space, env.action_space
    finally:
        env.close()
    network = StackMemberActor(
        weights=layers[0::2],
        biases=layers[1::2],
        keys=tuple(observation_space.spaces)
        if isinstance(observation_space, spaces.Dict)
        else None,
        action_scale=np.asarray(action_space.high, dtype=np.float32),
    )
    features = int(gym.spaces.flatdim(observation_space))
    if network.in_features != features:
        raise TrainingRunError(
            f"{path} holds an actor of {network.in_features} inputs, but the setup's observation "
            f"has {features} features"
        )
    return AgentPolicy(
        config=config,
        run_dir=folder,
        observation_space=observation_space,
        action_space=action_space,
        network=network.eval(),
        encoder=encoder,
        steps=trained_steps(folder),
    )


def _load_sb3(folder: Path, config: AgentConfig, encoder: Any, trust_pickle: bool) -> AgentPolicy:
    from lidar_nav_envs.rl.policy_networks import SB3Actor
    from lidar_nav_envs.rl.sb3 import POLICY_WEIGHTS, policy_weights, rebuilt_agent, trained_steps

    if (folder / POLICY_WEIGHTS).is_file() or not (folder / "model.zip").is_file():
        model = rebuilt_agent(config, policy_weights(folder), encoder=encoder)
    elif not trust_pickle:
        raise TrainingRunError(
            f"{folder} has no {POLICY_WEIGHTS}, only stable-baselines3's model.zip, which "
            "unpickles and could run code: pass trust_pickle=True for a run you made yourself"
        )
    else:
        from stable_baselines3 import TD3

        model = TD3.load(folder / "model.zip", device="cpu")
    policy = model.policy.eval()
    return AgentPolicy(
        config=config,
        run_dir=folder,
        observation_space=policy.observation_space,
        action_space=policy.action_space,
        network=SB3Actor(policy).eval(),
        encoder=encoder,
        steps=trained_steps(folder),
    )


__all__ = ["ENGINE_RECORD", "AgentPolicy", "load_agent"]
