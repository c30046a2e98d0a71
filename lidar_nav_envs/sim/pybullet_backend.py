"""The pybullet backend: the world as static pybullet bodies, rays by ``rayTestBatch``.

Each backend owns two ``BulletClient(pybullet.DIRECT)`` connections: the *scene* (the obstacles
the lidar sees) and the *configuration space* (obstacles inflated by the robot radius), where one
``rayTest`` from the robot centre to its target finds the first event on the straight path.
The 2D world is extruded: every body is a vertical prism from z = 0 to ``BODY_HEIGHT`` and all
rays run horizontally at ``RAY_HEIGHT``.

Bodies are pooled, so resets neither rebuild the scene nor leak collision shapes
(``removeBody`` does not free shapes, and ``removeCollisionShape`` is not a real free in
pybullet 3.2). A box is split along its long axis into at most two overlapping *tiles* whose
length comes from a fixed ladder (0.125 m, 0.25 m, ... doubling), so walls of random length reuse
the same few shapes; their union is exactly the box. Circles reuse shapes of equal radius. On
reset, pooled bodies are moved into place (``resetBasePositionAndOrientation``, about 1 us) and
unused ones are parked far below the ray plane. Shapes of new dimensions (e.g. the random pole
sizes of cluttered rooms) are created on demand. Shapes that recur stay pooled; the bodies of a
shape used in one load only are removed ``KEEP_ONE_OFF_LOADS`` loads later (so parked bodies do
not slow the ray tests down), and once a client has created ``max_shapes`` shapes it is reset
and rebuilt, which frees them.

Precision: pybullet's ray test has about 1 mm tolerance, so a ray grazing an edge can hit or miss
where exact geometry says otherwise, and a ray that starts within about 1 mm outside a body may
miss it; see the agreement tests against the analytic backend.
"""

from __future__ import annotations

import contextlib
import ctypes
import math
import os
import sys
from collections.abc import Iterator
from operator import itemgetter

import numpy as np

from lidar_nav_envs.geometry import NO_HIT, FloatArray, Primitives, rotate
from lidar_nav_envs.sensor import LidarConfig
from lidar_nav_envs.sim.base import segment_direction

BODY_HEIGHT = 1.0
RAY_HEIGHT = 0.5
PARKING_Z = -10.0
KEEP_ONE_OFF_LOADS = 1
"""Loads after which the bodies of a shape used in a single load are removed from a client."""
MAX_RAYS_PER_BATCH = 16384
TILE_LADDER = tuple(0.125 * 2**k for k in range(10))
"""Tile lengths (metres) that boxes are split into: 0.125 m to 64 m."""
_HIT_BODY = itemgetter(0)
_HIT_FRACTION = itemgetter(2)
"""Fields of a ``rayTestBatch`` result: (body id, link index, fraction, position, normal)."""


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence what pybullet's C code prints on stdout (its build banner, ``argv[0]=``)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        yield
        return
    sys.stdout.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), fd)
        yield
        _flush_c_stdio()
    finally:
        os.dup2(saved, fd)
        os.close(saved)


def _flush_c_stdio() -> None:
    """Flush the C library's stdout buffer (pybullet prints through it)."""
    with contextlib.suppress(Exception):
        ctypes.CDLL(None).fflush(None)


def _pybullet():
    with _quiet_stdout():
        import pybullet
        from pybullet_utils import bullet_client
    return pybullet, bullet_client


def box_tiles(box: FloatArray) -> list[tuple[float, float, float, float, float]]:
    """Split a box into at most two overlapping tiles of ladder length, covering it exactly.

    Returns ``(centre_x, centre_y, tile_length, width, yaw)`` tuples, where ``tile_length`` lies
    along ``yaw`` (the box's long axis).
    """
    cx, cy, hx, hy, yaw = (float(v) for v in box)
    if hy > hx:
        hx, hy, yaw = hy, hx, yaw + math.pi / 2
    length, width = 2 * hx, 2 * hy
    fitting = [t for t in TILE_LADDER if t <= length * (1 + 1e-12)]
    tile = fitting[-1] if fitting else length
    count = max(1, math.ceil(length / tile - 1e-9))
    ux, uy = math.cos(yaw), math.sin(yaw)
    offsets = [-hx + tile / 2 + k * tile for k in range(count - 1)] + [hx - tile / 2]
    return [(cx + o * ux, cy + o * uy, tile, width, yaw) for o in offsets]


class _PooledWorld:
    """One DIRECT pybullet client holding primitives as pooled static bodies."""

    def __init__(self, num_threads: int, max_shapes: int) -> None:
        pybullet, bullet_client = _pybullet()
        self._p = pybullet
        with _quiet_stdout():
            self.client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.num_threads = num_threads
        self.max_shapes = max_shapes
        self.shapes_created = 0
        self.rebuilds = 0
        self._clear()

    def _clear(self) -> None:
        self._pool: dict[tuple, list[int]] = {}
        self._last_used: dict[tuple, int] = {}
        self._loads_used: dict[tuple, int] = {}
        self._loads = 0
        self._shapes_since_rebuild = 0
        self._owner = np.full(0, NO_HIT, dtype=np.int64)  # body id -> primitive index
        self._active: list[int] = []

    def _new_body(self, key: tuple) -> int:
        p = self._p
        if key[0] == "cylinder":
            shape = self.client.createCollisionShape(
                p.GEOM_CYLINDER, radius=key[1], height=BODY_HEIGHT
            )
        else:
            shape = self.client.createCollisionShape(
                p.GEOM_BOX, halfExtents=[key[1] / 2, key[2] / 2, BODY_HEIGHT / 2]
            )
        self.shapes_created += 1
        self._shapes_since_rebuild += 1
        body = self.client.createMultiBody(0, shape, -1, [0.0, 0.0, PARKING_Z])
        if body >= len(self._owner):
            self._owner = np.concatenate(
                [self._owner, np.full(body + 1 - len(self._owner) + 64, NO_HIT, dtype=np.int64)]
            )
        return body

    @staticmethod
    def _pieces(primitives: Primitives) -> list[tuple[tuple, float, float, float, int]]:
        pieces = []
        for index, box in enumerate(primitives.boxes):
            for x, y, length, width, yaw in box_tiles(box):
                key = ("box", round(length, 9), round(width, 9))
                pieces.append((key, x, y, yaw, index))
        offset = primitives.num_boxes
        for k, (x, y, radius) in enumerate(primitives.circles):
            pieces.append(
                (("cylinder", round(float(radius), 9)), float(x), float(y), 0.0, offset + k)
            )
        return pieces

    @property
    def num_bodies(self) -> int:
        return int(self.client.getNumBodies())

    def load(self, primitives: Primitives) -> None:
        pieces = self._pieces(primitives)
        if self._shapes_since_rebuild + len(pieces) > self.max_shapes:
            self.client.resetSimulation()
            self.rebuilds += 1
            self._clear()
        self._loads += 1
        reset_pose = self.client.resetBasePositionAndOrientation
        used: dict[tuple, int] = {}
        placed: list[int] = []
        for key, x, y, yaw, index in pieces:
            bodies = self._pool.setdefault(key, [])
            n = used.get(key, 0)
            if n == len(bodies):
                bodies.append(self._new_body(key))
            body = bodies[n]
            used[key] = n + 1
            if self._last_used.get(key) != self._loads:
                self._last_used[key] = self._loads
                self._loads_used[key] = self._loads_used.get(key, 0) + 1
            half = yaw / 2
            reset_pose(body, [x, y, BODY_HEIGHT / 2], [0.0, 0.0, math.sin(half), math.cos(half)])
            self._owner[body] = index
            placed.append(body)
        keep = set(placed)
        for body in self._active:
            if body not in keep:
                reset_pose(body, [0.0, 0.0, PARKING_Z], [0.0, 0.0, 0.0, 1.0])
                self._owner[body] = NO_HIT
        self._active = placed
        oldest = self._loads - KEEP_ONE_OFF_LOADS
        stale = [
            k for k, last in self._last_used.items() if last < oldest and self._loads_used[k] == 1
        ]
        for key in stale:
            for body in self._pool.pop(key):
                self.client.removeBody(body)
            del self._last_used[key], self._loads_used[key]

    def cast(
        self, origin: FloatArray, directions: FloatArray, max_distance: float
    ) -> tuple[FloatArray, np.ndarray]:
        num_rays = directions.shape[0]
        starts = np.empty((num_rays, 3))
        starts[:, 0] = origin[0]
        starts[:, 1] = origin[1]
        starts[:, 2] = RAY_HEIGHT
        ends = starts.copy()
        ends[:, :2] += directions * max_distance
        fractions = np.empty(num_rays)
        bodies = np.empty(num_rays, dtype=np.int64)
        for first in range(0, num_rays, MAX_RAYS_PER_BATCH):
            last = min(first + MAX_RAYS_PER_BATCH, num_rays)
            results = self.client.rayTestBatch(
                starts[first:last], ends[first:last], numThreads=self.num_threads
            )
            count = last - first
            bodies[first:last] = np.fromiter(map(_HIT_BODY, results), np.int64, count)
            fractions[first:last] = np.fromiter(map(_HIT_FRACTION, results), np.float64, count)
        hit = bodies >= 0
        distances = np.where(hit, fractions * max_distance, np.inf)
        indices = np.where(hit, self._owner[np.where(hit, bodies, 0)], NO_HIT)
        return distances, indices

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.client.disconnect()


class PyBulletBackend:
    """Lidar and straight-path checks in pybullet.

    Args:
        num_threads: threads for ``rayTestBatch`` (1 suits vector envs with one process per
            env; 0 lets pybullet use all cores).
        max_shapes: collision shapes a client may create before it is reset and rebuilt
            (bounds memory when rooms keep bringing shapes of new dimensions).
    """

    name = "pybullet"

    def __init__(self, *, num_threads: int = 1, max_shapes: int = 4096) -> None:
        if not isinstance(num_threads, int) or num_threads < 0:
            raise ValueError(f"num_threads must be a non-negative integer, got {num_threads!r}")
        if not isinstance(max_shapes, int) or max_shapes < 256:
            raise ValueError(f"max_shapes must be an integer >= 256, got {max_shapes!r}")
        self.num_threads = num_threads
        self.max_shapes = max_shapes
        self._scene: _PooledWorld | None = None
        self._space: _PooledWorld | None = None

    def __getstate__(self) -> dict[str, object]:
        """Pickle the settings only: the owner reloads the world after unpickling."""
        return {
            "num_threads": self.num_threads,
            "max_shapes": self.max_shapes,
            "_scene": None,
            "_space": None,
        }

    def load(self, scene: Primitives, configuration_space: Primitives) -> None:
        if self._scene is None or self._space is None:
            self._scene = _PooledWorld(self.num_threads, self.max_shapes)
            self._space = _PooledWorld(self.num_threads, self.max_shapes)
        self._scene.load(scene)
        self._space.load(configuration_space)

    def _loaded(self) -> tuple[_PooledWorld, _PooledWorld]:
        if self._scene is None or self._space is None:
            raise RuntimeError("the backend has no world loaded: call load() (env.reset()) first")
        return self._scene, self._space

    def cast_scan(self, origin: FloatArray, yaw: float, lidar: LidarConfig) -> FloatArray:
        scene, _ = self._loaded()
        return scene.cast(origin, rotate(lidar.beam_directions, yaw), lidar.max_range)[0]

    def cast_path(self, start: FloatArray, end: FloatArray) -> tuple[float, int]:
        _, space = self._loaded()
        direction, length = segment_direction(start, end)
        if length == 0.0:
            return np.inf, NO_HIT
        distances, indices = space.cast(start, direction[None, :], length)
        return float(distances[0]), int(indices[0])

    @property
    def stats(self) -> dict[str, int]:
        """Bodies and shapes held by both clients (for leak checks)."""
        scene, space = self._loaded()
        return {
            "bodies": scene.num_bodies + space.num_bodies,
            "shapes_created": scene.shapes_created + space.shapes_created,
            "rebuilds": scene.rebuilds + space.rebuilds,
        }

    def close(self) -> None:
        for world in (self._scene, self._space):
            if world is not None:
                world.close()
        self._scene = None
        self._space = None
