"""TorchRL over the registered ids: ``torchrl.envs.GymEnv`` builds both rooms and a latent
observation, ``check_env_specs`` passes and seeded rollouts run and repeat, one env and four
(issue 41), and four in gymnasium's async vector env (``GymEnv(id, num_envs=4)``) with
``numeric_info=True``.

``GymEnv`` passes ``frameskip=`` to ``gymnasium.make`` and drops it only when the env refuses it
in Python's own words ("unexpected keyword argument 'frameskip'"): building at all is what the
first tests pin. Skipped where torchrl is not installed (``pip install -e '.[torchrl]'``; the
``dev`` set has it).
"""

from __future__ import annotations

import multiprocessing

import gymnasium as gym
import numpy as np
import pytest

_START_METHOD = multiprocessing.get_start_method(allow_none=True)
pytest.importorskip("torchrl")
# Importing torchrl sets the process's multiprocessing start method to "spawn"; the rest of the
# test session keeps the one it had.
multiprocessing.set_start_method(_START_METHOD, force=True)

import torch  # noqa: E402
from torchrl.envs import EnvBase, GymEnv, GymWrapper, SerialEnv  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

import lidar_nav_envs  # noqa: E402, F401  (registers the ids)

STEPS = 4
LATENT = {"observation": "latent", "encoder": "range-vae-simple-k16"}

BUILDS = {
    "SimpleRoom-v0": lambda: GymEnv("SimpleRoom-v0"),
    "ClutteredRoom-v0": lambda: GymEnv("ClutteredRoom-v0"),
    "SimpleRoom-v0-latent": lambda: GymEnv("SimpleRoom-v0", **LATENT),
    # GymEnv's own backend= picks gym or gymnasium: the lidar backend goes through gym.make.
    "SimpleRoom-v0-analytic": lambda: GymWrapper(gym.make("SimpleRoom-v0", backend="analytic")),
}
"""Name -> a TorchRL env over one registered env (the lidar backend: pybullet unless named)."""


def seeded_policy(env: EnvBase, seed: int):
    """A policy drawing uniform actions in the env's action box from its own generator (the
    global torch generator is left alone)."""
    rng = np.random.default_rng(seed)
    spec = env.action_spec
    low, high = spec.space.low.numpy(), spec.space.high.numpy()

    def policy(tensordict):
        action = rng.uniform(low, high).astype(np.float32)
        return tensordict.set("action", torch.as_tensor(action, dtype=spec.dtype))

    return policy


def seeded_rollout(env: EnvBase, seed: int):
    env.set_seed(seed)
    return env.rollout(STEPS, policy=seeded_policy(env, seed), break_when_any_done=False)


@pytest.mark.parametrize("name", BUILDS)
def test_one_env_passes_the_spec_check_and_rolls_out_repeatably(name):
    env = BUILDS[name]()
    check_env_specs(env, seed=0)
    first = seeded_rollout(env, 0)
    assert first.batch_size == torch.Size([STEPS])
    assert (first == seeded_rollout(BUILDS[name](), 0)).all()
    assert not (first == seeded_rollout(env, 1)).all()
    env.close()


@pytest.mark.parametrize("name", BUILDS)
def test_four_envs_pass_the_spec_check_and_roll_out_repeatably(name):
    """TorchRL's own batch of four (``SerialEnv``), each sub-env seeded ``seed + i``."""
    env = SerialEnv(4, BUILDS[name])
    check_env_specs(env, seed=0)
    first = seeded_rollout(env, 0)
    assert first.batch_size == torch.Size([4, STEPS])
    assert (first == seeded_rollout(SerialEnv(4, BUILDS[name]), 0)).all()
    assert not (first[0] == first[1]).all()
    env.close()


def gym_env_of_four(**kwargs) -> GymEnv:
    """``GymEnv(id, num_envs=4)``: gymnasium's async vector env of four, in subprocesses
    (started by "spawn" under torchrl: hence the module-prefixed id)."""
    return GymEnv("lidar_nav_envs:SimpleRoom-v0", num_envs=4, **kwargs)


def test_gym_env_num_envs_with_numeric_info_passes_the_spec_check_and_rolls_out_repeatably():
    """``numeric_info=True`` (``info["event"]`` the event's code): every info key is a number
    or an array, which ``GymEnv(num_envs=N)`` reads into its specs and its data alike.

    The steps repeat under a seed; the first step's root does not: where the env's previous
    rollout (``check_env_specs``'s, here) ended with some sub-envs done, TorchRL's
    ``VecGymEnvTransform`` writes that rollout's last data there in place of the reset's."""
    env = gym_env_of_four(numeric_info=True)
    check_env_specs(env, seed=0)
    first = seeded_rollout(env, 0)
    assert first.batch_size == torch.Size([4, STEPS])
    assert first["next", "event"].dtype == torch.int64
    again = gym_env_of_four(numeric_info=True)
    second = seeded_rollout(again, 0)
    assert (first["next"] == second["next"]).all()
    assert (first[:, 1:] == second[:, 1:]).all()
    assert not (first[0] == first[1]).all()
    again.close()
    env.close()


@pytest.mark.xfail(
    strict=True,
    raises=KeyError,
    reason="TorchRL's behaviour: GymEnv(num_envs=N) reads every info key into its specs, and "
    "its batched info reader leaves the default info['event'] (a string: gymnasium batches it "
    "as an object array) out of the specs but not of the data, so its own check_env_specs "
    "fails in the constructor; numeric_info=True gives the event's code instead",
)
def test_gym_env_num_envs_with_the_default_string_event_fails():
    env = gym_env_of_four()
    check_env_specs(env, seed=0)
    env.close()
