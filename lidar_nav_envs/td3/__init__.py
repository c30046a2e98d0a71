"""A fast TD3 engine: the paper's agent for several seeds in one process, on vectorised envs.

The same algorithm as stable-baselines3's ``TD3`` as ``lidar-nav train`` configures it (actor
and twin critics of 2 x 128 ReLU units, delayed policy updates, target policy smoothing,
Gaussian exploration noise, tanh-squashed actions scaled to the action box), but with the
whole loop batched: all envs of all seeds take one policy call and one encoder batch per step,
and the seeds' networks are stacked along a leading dimension so that each layer is one
batched matmul for all of them. Importing this package imports torch.

- :func:`train_seeds`: train (or resume) the seeds of one setup in a run folder.
- :class:`TD3Config`, :class:`Schedule`: hyper-parameters and schedule; :data:`FAST_TD3`: the
  default settings; :data:`SB3_SETTINGS`: those of ``lidar-nav train`` before this engine.
- :class:`ObservationBatcher`: env observations -> network inputs (latents encoded in batch).
"""

from lidar_nav_envs.td3.config import FAST_TD3, SB3_SETTINGS, Schedule, TD3Config
from lidar_nav_envs.td3.observations import ObservationBatcher
from lidar_nav_envs.td3.training import (
    EngineResult,
    EngineRunError,
    TimeSplit,
    seed_dir,
    train_seeds,
)

__all__ = [
    "FAST_TD3",
    "SB3_SETTINGS",
    "EngineResult",
    "EngineRunError",
    "ObservationBatcher",
    "Schedule",
    "TD3Config",
    "TimeSplit",
    "seed_dir",
    "train_seeds",
]
