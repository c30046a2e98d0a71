"""The envs of a setup: one env (evaluation, examples), the SB3 vector env, the envs the fast
engine steps (a native vector env where the setup has one), and the setup's frozen encoder,
checked against the setup.

stable-baselines3 and the encoders are imported only when a function needs them.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym

from lidar_nav_envs.registration import SIMULATED_ENV_IDS, VECTOR_ENTRY_POINTS
from lidar_nav_envs.rl.config import AgentConfig, TrainingRunError


def _env_kwargs(config: AgentConfig) -> dict[str, Any]:
    """Env arguments of the setup (besides the observation)."""
    kwargs: dict[str, Any] = {}
    if config.env_id in SIMULATED_ENV_IDS:  # a replay env replays a recording: no backend
        kwargs["backend"] = config.backend
    if config.observation != "oracle":
        kwargs["goal_in_observation"] = config.goal_in_observation
    if not config.target_in_scan:
        kwargs["target_in_scan"] = False
    return kwargs


def _base_observation(config: AgentConfig) -> str:
    """The observation wrapper applied inside each env (``latent`` is batched outside)."""
    return {
        "latent": "scan",
        "range-encoder": "scan",
        "image-encoder": "image",
        "ranges": "ranges",
        "oracle": "oracle",
    }[config.observation]


def make_env(
    config: AgentConfig,
    *,
    render_mode: str | None = None,
    encoder: Any = None,
    observation: str | None = None,
    **kwargs: Any,
) -> gym.Env:
    """One env of the setup, latent observations included (evaluation, examples): the frozen
    ``encoder`` given, else the setup's at its ``encoder_precision``.

    ``observation``: another observation wrapper instead of the setup's (``"scan"``: the raw
    scan, beside the goal where the setup observes it). ``kwargs`` go to ``gymnasium.make``
    beside the setup's own (e.g. ``max_episode_steps``, ``room``) and may override them."""
    setup: dict[str, Any] = {**_env_kwargs(config), "render_mode": render_mode}
    if observation is not None:
        setup["observation"] = observation
    elif config.observation == "latent":
        # the setup's encoder at the run's precision, where none is given
        setup.update(
            observation="latent", encoder=frozen_encoder(config) if encoder is None else encoder
        )
    else:
        setup["observation"] = _base_observation(config)
    return gym.make(config.env_id, **{**setup, **kwargs})


def make_vec_env(config: AgentConfig, encoder: Any = None):
    """The SB3 vector env of the setup; latents are encoded for all sub-envs in one batch."""
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env

    env_kwargs = {**_env_kwargs(config), "observation": _base_observation(config)}
    venv = sb3_make_vec_env(
        config.env_id, n_envs=config.num_envs, seed=config.seed, env_kwargs=env_kwargs
    )
    if config.observation == "latent":
        from lidar_nav_envs.sb3_adapters import VecLatentObservation

        venv = VecLatentObservation(
            venv, encoder=encoder or config.encoder, precision=config.encoder_precision
        )
    return venv


def scan_env(config: AgentConfig) -> gym.Env:
    """One env of the setup as the batched engine steps it (latents are encoded by the engine)."""
    return gym.make(config.env_id, observation=_base_observation(config), **_env_kwargs(config))


def native_vector_env(config: AgentConfig) -> Callable[[int], gym.vector.VectorEnv] | None:
    """The batched engine's training envs of the setup as a native vector env, or ``None``.

    ``native_vector_env(config)(n)`` is ``n`` :func:`scan_env` envs stepped as one native
    vector env (:class:`lidar_nav_envs.envs.LidarNavVectorEnv`, ``SAME_STEP`` autoreset): for
    ``SimpleRoom-v0`` and ``ClutteredRoom-v0`` on the analytic backend (any observation; the
    oracle's computed by the native env itself). ``None`` otherwise (the engine then steps a
    ``SyncVectorEnv`` of :func:`scan_env`). With the sensor noise off a run is the same on
    either; with noise on it is as reproducible but another run, since the native env draws
    the noise of a seed's envs from one generator (seeded from that seed's first env seed)
    where ``SyncVectorEnv``'s envs draw each from their own.
    """
    from lidar_nav_envs.wrappers import VECTOR_OBSERVATIONS

    observation = _base_observation(config)
    if (
        config.env_id not in VECTOR_ENTRY_POINTS
        or config.backend != "analytic"
        or observation not in VECTOR_OBSERVATIONS
    ):
        return None

    def make(num_envs: int) -> gym.vector.VectorEnv:
        return gym.make_vec(
            config.env_id,
            num_envs=num_envs,
            vectorization_mode="vector_entry_point",
            autoreset_mode=gym.vector.AutoresetMode.SAME_STEP,
            observation=observation,
            **_env_kwargs(config),
        )

    return make


def frozen_encoder(config: AgentConfig) -> Any:
    """The setup's frozen encoder (``"latent"``), checked against the setup; else ``None``."""
    if config.observation != "latent":
        return None
    from lidar_nav_envs.encoders import resolve_encoder

    encoder = resolve_encoder(config.encoder, precision=config.encoder_precision)
    _check_encoder_fits(config, encoder)
    return encoder


def _check_encoder_fits(config: AgentConfig, encoder: Any) -> None:
    if config.latent_dim is not None and config.latent_dim != encoder.latent_dim:
        raise TrainingRunError(
            f"latent_dim={config.latent_dim} disagrees with encoder {config.encoder!r}, whose "
            f"latent has {encoder.latent_dim} dimensions"
        )
    meta = getattr(encoder, "metadata", None) or getattr(
        getattr(encoder, "module", None), "metadata", None
    )
    if meta and meta.get("dataset", {}).get("env_id") not in (None, config.env_id):
        raise TrainingRunError(
            f"encoder {config.encoder!r} was trained on {meta['dataset']['env_id']} scans, not "
            f"{config.env_id}; pick a matching encoder (lidar_nav_envs.pretrained.list_models())"
        )
