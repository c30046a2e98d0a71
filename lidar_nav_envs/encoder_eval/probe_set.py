"""The agent probes' fixed, seeded probe set: the scripted oracle's states, actions and outcomes.

:func:`build_probe_set` plays the scripted oracle (:class:`lidar_nav_envs.agents.ScriptedOracle`,
the expert) on ``episodes`` seeded episodes of an env (analytic backend, the probe set's lidar,
default arguments otherwise) through the one
evaluation loop (:func:`lidar_nav_envs.episodes.evaluate`) and records, for every state it acts
in (every step of every episode):

- ``scans``: the scan as the env observes it (ranges in metres, float32, noise included);
- ``actions``: the oracle's action, the relative target it proposes (robot frame, metres);
- ``episode``, ``step``: which episode (0 ..) and which of its steps;
- ``poses``, ``target_relative``, ``episode_seed``: the robot's pose (world frame), the pole's
  centre in the robot frame (metres) and the seed its episode was reset with (which gives the
  room), to rebuild the state;
- ``candidates`` ``(S, C, 2)``: :attr:`ProbeSetConfig.candidates` relative targets per state in
  the action box, drawn from the named stream
  :data:`~lidar_nav_envs.seeds.AGENT_PROBE_CANDIDATES`: the first ``C - C // 2`` uniform in the
  box, the other ``C // 2`` near the pole, its centre plus Gaussian noise of
  :attr:`ProbeSetConfig.near_std` metres per coordinate (clipped to the box), so that both
  outcomes occur;
- ``reaches`` ``(S, C)``: whether the straight path to that candidate reaches the pole, decided
  as the env decides it (:func:`lidar_nav_envs.task.resolve_path` on the env's own backend and
  configuration space: the first event on the path is ``"reached"``);
- ``collides`` ``(S, C)``: whether it hits a wall or another obstacle first (the first event is
  ``"collision"``; the collision probe's label).

:func:`probe_set_for` keeps one probe set in a folder (``probe_set.npz``, written atomically):
it reuses the one there when its configuration matches, builds it again over one of an older
:data:`PROBE_SET_FORMAT` (a probe set is derived from its configuration alone, so nothing is
lost), and refuses, in one line, one of another configuration.
"""

from __future__ import annotations

import json
import math
import os
import time
import zipfile
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from lidar_nav_envs import __version__, seeds
from lidar_nav_envs._validation import check_integer, check_number
from lidar_nav_envs.agents import ScriptedOracle
from lidar_nav_envs.encoder_eval.errors import BenchmarkError
from lidar_nav_envs.episodes import evaluate
from lidar_nav_envs.geometry import to_robot_frame, to_world_frame
from lidar_nav_envs.io import atomic_write
from lidar_nav_envs.registration import SIMULATED_ENV_IDS
from lidar_nav_envs.sensor import LidarConfig
from lidar_nav_envs.task import configuration_space, resolve_path

PROBE_SET_FORMAT = 2
"""The version of ``probe_set.npz``'s layout (part of a probe set's identity; 2 added
``collides``)."""

PROBE_SET_FILE = "probe_set.npz"
"""The probe set's file in its folder."""

PROBE_AGENT = "scripted-oracle"
"""The expert whose states and actions the probe set records."""

PROBE_BACKEND = "analytic"
"""The lidar backend the probe set's episodes run on (exact and fast)."""

DEFAULT_EPISODES = 1000
"""Episodes of a probe set unless told otherwise: about 1,800 SimpleRoom states, built in
about 3 CPU-seconds; with them the probes' figures of one encoder move by 0.01-0.03 between
seeds (the expert-action MLP's by up to 0.05); 200 episodes gave only about 360 states."""

ARRAYS = (
    "scans",
    "actions",
    "episode",
    "step",
    "poses",
    "target_relative",
    "episode_seed",
    "candidates",
    "reaches",
    "collides",
)
"""The arrays of a probe set, one row per state (see the module docstring)."""


@dataclass(frozen=True)
class ProbeSetConfig:
    """What a probe set is made of (its identity, with :data:`PROBE_SET_FORMAT`).

    Attributes:
        env_id: the env the oracle plays (``SimpleRoom-v0``, ``ClutteredRoom-v0``), analytic
            backend, default arguments otherwise.
        episodes: how many episodes it plays (each state of each is a probe state; SimpleRoom's
            oracle takes about 1.8 steps an episode, so the default 1,000 give about 1,800
            states).
        seed: the seed of the named streams ``AGENT_PROBE_*`` of :mod:`lidar_nav_envs.seeds`.
        candidates: candidate targets per state for the reward probe (half uniform, half near
            the pole).
        near_std: metres; the spread of the candidates near the pole.
        lidar: the env's sensor, which makes the scans (the benchmark passes its dataset's, so
            that a range encoder of that dataset takes them).
    """

    env_id: str = "SimpleRoom-v0"
    episodes: int = DEFAULT_EPISODES
    seed: int = 0
    candidates: int = 16
    near_std: float = 0.3
    lidar: LidarConfig = field(default_factory=LidarConfig)

    def __post_init__(self) -> None:
        name = type(self).__name__
        if self.env_id not in SIMULATED_ENV_IDS:
            raise ValueError(
                f"{name}.env_id must be one of {list(SIMULATED_ENV_IDS)}, got {self.env_id!r}"
            )
        check_integer(name, "episodes", self.episodes, low=4, high=10**6)
        check_integer(name, "seed", self.seed, low=0, high=2**63 - 1)
        check_integer(name, "candidates", self.candidates, low=2, high=10**4)
        check_number(name, "near_std", self.near_std, low=0.0, high=10.0, low_inclusive=False)
        if not isinstance(self.lidar, LidarConfig):
            raise TypeError(f"{name}.lidar must be a LidarConfig, got {self.lidar!r}")

    def identity(self) -> dict[str, Any]:
        """Everything that makes two probe sets the same (JSON-able)."""
        return {
            **asdict(self),
            "format": PROBE_SET_FORMAT,
            "agent": PROBE_AGENT,
            "backend": PROBE_BACKEND,
        }


@dataclass(frozen=True, eq=False)
class ProbeSet:
    """The oracle's states of :attr:`config`'s episodes (arrays: see the module docstring).

    Attributes:
        config: how it was made (its ``lidar`` made the scans).
        record: how the build went: ``cpu_seconds`` (``time.process_time``), the oracle's
            ``success_rate`` on the episodes, the ``first_episode_seed``, the package version.
    """

    config: ProbeSetConfig
    scans: np.ndarray
    actions: np.ndarray
    episode: np.ndarray
    step: np.ndarray
    poses: np.ndarray
    target_relative: np.ndarray
    episode_seed: np.ndarray
    candidates: np.ndarray
    reaches: np.ndarray
    collides: np.ndarray
    record: dict[str, Any]

    def __post_init__(self) -> None:
        states = len(self.scans)
        wrong = [name for name in ARRAYS if len(getattr(self, name)) != states]
        shapes = {
            "scans": (states, self.config.lidar.num_beams),
            "candidates": (states, self.config.candidates, 2),
            "reaches": (states, self.config.candidates),
            "collides": (states, self.config.candidates),
        }
        wrong += [name for name, shape in shapes.items() if getattr(self, name).shape != shape]
        if wrong or states == 0:
            raise ValueError(
                f"a probe set needs one row per state in every array ({states} scans); "
                f"these do not fit: {sorted(set(wrong)) or 'no states at all'}"
            )

    @property
    def lidar(self) -> LidarConfig:
        """The sensor that made the scans."""
        return self.config.lidar

    @property
    def states(self) -> int:
        """How many states it holds (one per oracle step)."""
        return len(self.scans)

    def describe(self) -> dict[str, Any]:
        """Its ``results.json`` entry: the configuration, sizes and how the build went."""
        return {
            "config": self.config.identity(),
            "states": self.states,
            "candidates": int(self.reaches.size),
            "reaching_fraction": float(self.reaches.mean()) if self.reaches.size else math.nan,
            "colliding_fraction": float(self.collides.mean()) if self.collides.size else math.nan,
            "num_beams": self.lidar.num_beams,
            **self.record,
        }


class _RecordingOracle:
    """The scripted oracle, recording each state it acts in, its action and the candidates."""

    name = PROBE_AGENT

    def __init__(self, config: ProbeSetConfig) -> None:
        self.oracle = ScriptedOracle()
        self.config = config
        self.rng = seeds.stream(config.seed, seeds.AGENT_PROBE_CANDIDATES)
        self.rows: dict[str, list[Any]] = {name: [] for name in ARRAYS}
        self.episode, self.step, self.seed = -1, 0, -1

    def reset(self, seed: int | None = None) -> None:
        self.oracle.reset(seed)
        self.episode, self.step, self.seed = self.episode + 1, 0, int(seed or 0)

    def __call__(self, observation: Any, env: gym.Env) -> np.ndarray:
        action = self.oracle(observation, env)
        base = env.unwrapped
        world, pose, task = base.world, base.robot_pose, base.task
        pole = to_robot_frame(pose, world.target_position)
        candidates = self._candidates(pole, task.action_limit)
        space = configuration_space(world, task)
        ends = to_world_frame(pose, candidates)
        events = [
            resolve_path(base.backend, space, pose[:2], end, float(pose[2])).event for end in ends
        ]
        scan = observation["scan"] if isinstance(observation, dict) else observation
        for name, value in (
            ("scans", np.asarray(scan, dtype=np.float32)),
            ("actions", np.asarray(action, dtype=np.float32)),
            ("episode", self.episode),
            ("step", self.step),
            ("poses", pose),
            ("target_relative", pole),
            ("episode_seed", self.seed),
            ("candidates", candidates.astype(np.float32)),
            ("reaches", np.array([event == "reached" for event in events], dtype=bool)),
            ("collides", np.array([event == "collision" for event in events], dtype=bool)),
        ):
            self.rows[name].append(value)
        self.step += 1
        return action

    def _candidates(self, pole: np.ndarray, limit: float) -> np.ndarray:
        near = self.config.candidates // 2
        uniform = seeds.uniform(self.rng, -limit, limit, (self.config.candidates - near, 2))
        around = pole + self.rng.normal(0.0, self.config.near_std, (near, 2))
        # float32 first: the labels are those of the candidates as stored
        both = np.vstack([uniform, np.clip(around, -limit, limit)]).astype(np.float32)
        return both.astype(np.float64)


def build_probe_set(config: ProbeSetConfig, *, progress: bool = False) -> ProbeSet:
    """Play the oracle on ``config``'s episodes and record its states (module docstring).

    Episode ``i`` (and the oracle) is reset with ``first + i``, ``first`` drawn from the named
    stream :data:`~lidar_nav_envs.seeds.AGENT_PROBE_EPISODES` of ``config.seed``."""
    started = time.process_time()
    first = int(seeds.stream(config.seed, seeds.AGENT_PROBE_EPISODES).integers(2**31))
    env = gym.make(config.env_id, backend=PROBE_BACKEND, lidar=config.lidar)
    recorder = _RecordingOracle(config)
    try:
        played = evaluate(recorder, env, episodes=config.episodes, seed=first, progress=progress)
    finally:
        env.close()
    arrays = {name: np.stack(rows) for name, rows in recorder.rows.items()}
    record = {
        "cpu_seconds": time.process_time() - started,
        "success_rate": played.success_rate,
        "first_episode_seed": first,
        "package_version": __version__,
    }
    return ProbeSet(config=config, record=record, **_typed(arrays))


def _typed(arrays: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    types = {
        "episode": np.int64,
        "step": np.int64,
        "episode_seed": np.int64,
        "reaches": bool,
        "collides": bool,
    }
    floats = {"scans": np.float32, "actions": np.float32, "candidates": np.float32}
    return {
        name: np.asarray(arrays[name], dtype=types.get(name, floats.get(name, np.float64)))
        for name in ARRAYS
    }


def save_probe_set(probe_set: ProbeSet, path: str | os.PathLike) -> Path:
    """Write ``probe_set`` as one ``.npz`` (atomically; its configuration inside as JSON)."""
    header = {"identity": probe_set.config.identity(), "record": probe_set.record}
    arrays = {name: getattr(probe_set, name) for name in ARRAYS}
    with atomic_write(path) as handle:
        np.savez(handle, header=np.array(json.dumps(header, sort_keys=True)), **arrays)
    return Path(path)


def load_probe_set(path: str | os.PathLike) -> ProbeSet:
    """Read a probe set written by :func:`save_probe_set`.

    Raises:
        BenchmarkError: the file is not a readable probe set (one line, naming it).
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            header = json.loads(str(data["header"]))
            arrays = {name: data[name] for name in ARRAYS}
        identity = header["identity"]
        if identity.get("format") != PROBE_SET_FORMAT:
            raise ValueError(f"format {identity.get('format')}, expected {PROBE_SET_FORMAT}")
        names = {f.name for f in fields(ProbeSetConfig)}
        given = {k: v for k, v in identity.items() if k in names}
        config = ProbeSetConfig(**{**given, "lidar": LidarConfig(**given["lidar"])})
        return ProbeSet(config=config, record=header["record"], **_typed(arrays))
    except (OSError, zipfile.BadZipFile, KeyError, ValueError, TypeError) as error:
        raise BenchmarkError(
            f"{path} is not a readable probe set ({error}); delete it to build it again"
        ) from error


def _format_of(path: Path) -> int:
    """The :data:`PROBE_SET_FORMAT` a probe-set file was written in (the current one where the
    file cannot tell: :func:`load_probe_set` then says what is wrong with it)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            found = json.loads(str(data["header"]))["identity"]["format"]
    except (OSError, zipfile.BadZipFile, KeyError, ValueError, TypeError):
        return PROBE_SET_FORMAT
    return found if isinstance(found, int) else PROBE_SET_FORMAT


def probe_set_for(
    folder: str | os.PathLike, config: ProbeSetConfig, *, progress: bool = False
) -> ProbeSet:
    """The probe set of ``config`` kept in ``folder``: the one there when it has the same
    configuration, else built and written there (``probe_set.npz``; also over one of an older
    :data:`PROBE_SET_FORMAT`, which lacks arrays the probes need).

    Raises:
        BenchmarkError: ``folder`` holds a probe set of another configuration (one line: the
            fields that differ, and what to do).
    """
    path = Path(folder) / PROBE_SET_FILE
    if path.exists() and _format_of(path) >= PROBE_SET_FORMAT:
        kept = load_probe_set(path)
        if kept.config.identity() != config.identity():
            wanted = config.identity()
            differ = ", ".join(
                f"{key} {value!r} (asked {wanted.get(key)!r})"
                for key, value in kept.config.identity().items()
                if wanted.get(key) != value
            )
            raise BenchmarkError(
                f"{path} holds a probe set of another configuration: {differ}; use another "
                "folder, or delete that file to build it again"
            )
        return kept
    probe_set = build_probe_set(config, progress=progress)
    save_probe_set(probe_set, path)
    return probe_set


__all__ = [
    "ARRAYS",
    "DEFAULT_EPISODES",
    "PROBE_AGENT",
    "PROBE_BACKEND",
    "PROBE_SET_FILE",
    "PROBE_SET_FORMAT",
    "ProbeSet",
    "ProbeSetConfig",
    "build_probe_set",
    "load_probe_set",
    "probe_set_for",
    "save_probe_set",
]
