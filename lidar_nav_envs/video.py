"""Videos of episodes: in every frame the top-down view beside what the agent sees, and how the
episode ended written below; written as a GIF (Pillow, ``[plot]``) or an MP4 (the ffmpeg that
imageio-ffmpeg bundles, ``[video]``).

A frame is :data:`PANEL_PIXELS`-square panels side by side over a caption band of
:data:`CAPTION_PIXELS`:

1. the top-down view (``env.render()``), fitted into its panel;
2. the occupancy image of the latest scan, as an image encoder gets it (dark = occupied; the
   robot, blue, at the centre facing up, its left to the left: see
   :mod:`lidar_nav_envs.preprocessing`), the target pole ringed in orange;
3. for an encoder with a decoder, its reconstruction of the posterior mean (grey level =
   the decoder's occupancy probability, for a range VAE its mean ranges drawn as an image),
   with the same ring.

The caption names the agent and the env, the episode and the target (env step) shown, and the
episode's outcome (success, collision or timeout), which is known once the episode has ended:
:class:`EpisodeFilm` holds an episode's frames until then (``ended``), then writes them.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from lidar_nav_envs import seeds
from lidar_nav_envs.episodes import RATES, Episode
from lidar_nav_envs.geometry import to_robot_frame
from lidar_nav_envs.io import atomic_write, write_gif
from lidar_nav_envs.preprocessing import (
    DEFAULT_IMAGE_CONFIG,
    OccupancyImageConfig,
    occupancy_images,
)
from lidar_nav_envs.rendering import BACKGROUND, ROBOT, TARGET
from lidar_nav_envs.sensor import LidarConfig

VIDEO_SUFFIXES = (".gif", ".mp4")
"""The video files :class:`VideoWriter` writes, by suffix."""

PANEL_PIXELS = 320
"""Side of one square panel (the paper's occupancy image, one pixel per image pixel)."""

CAPTION_PIXELS = 48
"""Height of the caption band (the frame's height, 368, is a multiple of 16 for MP4)."""

HOLD_FRAMES = 2
"""How many frames' time longer an episode's last frame stays on screen."""

OUTCOME_COLOURS = {"reached": (0, 150, 70), "collision": (210, 30, 30), "timeout": (110, 110, 110)}
WORDS = {outcome: word for word, outcome in RATES.items()}  # "reached" -> "success"
OCCUPIED = (40, 40, 40)
FREE = (255, 255, 255)
CAPTION_BACKGROUND = (245, 245, 245)
TEXT = (20, 20, 20)


def video_suffix(path: str | os.PathLike) -> str:
    """``.gif`` or ``.mp4``, the suffix of ``path``; a ``ValueError`` for any other."""
    suffix = Path(path).suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(
            f"{path}: a video is written as {' or '.join(VIDEO_SUFFIXES)}, not "
            f"{suffix or 'a file without a suffix'}"
        )
    return suffix


def _pillow():
    try:
        from PIL import Image, ImageDraw, ImageFont
    except ImportError as error:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            "drawing video frames needs Pillow: pip install 'lidar-nav-envs[video]'"
        ) from error
    return Image, ImageDraw, ImageFont


def _ffmpeg():
    try:
        import imageio_ffmpeg
    except ImportError as error:
        from gymnasium.error import DependencyNotInstalled

        raise DependencyNotInstalled(
            "writing MP4 needs imageio-ffmpeg: pip install 'lidar-nav-envs[video]'"
        ) from error
    return imageio_ffmpeg


class VideoWriter:
    """Frames ``(H, W, 3)`` uint8, all of one size, into ``path`` (a GIF or an MP4, by suffix).

    A GIF is kept in memory until :meth:`close` (about 1 MB per frame before compression); an
    MP4 streams to ffmpeg (H.264, yuv420p: sides that are multiples of 16 stay as they are).
    The file appears at :meth:`close`, in one step (a failed or interrupted video leaves no
    file, and an old one untouched). A missing optional dependency is raised here, before any
    episode is played.
    """

    def __init__(self, path: str | os.PathLike, *, fps: float = 2.0) -> None:
        self.path = Path(path)
        self.suffix = video_suffix(path)
        if not fps > 0:
            raise ValueError(f"fps must be > 0, got {fps!r}")
        self.fps = float(fps)
        _pillow()  # the frames' text needs it, whatever the format
        self._ffmpeg = _ffmpeg() if self.suffix == ".mp4" else None
        self._frames: list[np.ndarray] = []
        self._repeats: list[int] = []
        self._scratch: tempfile.TemporaryDirectory | None = None
        self._encoder: Any = None
        self.size: tuple[int, int] | None = None  # (width, height)
        self.count = 0  # frames appended (each counted once, whatever its repeat)

    def append(self, frame: np.ndarray, *, repeat: int = 1) -> None:
        """Add ``frame``, shown for ``repeat / fps`` seconds (one GIF frame of that duration;
        ``repeat`` MP4 frames)."""
        frame = np.ascontiguousarray(frame, dtype=np.uint8)
        size = (frame.shape[1], frame.shape[0])
        if self.size is None:
            self.size = size
            if self._ffmpeg is not None:
                self._open_mp4()
        elif size != self.size:
            raise ValueError(f"a video's frames share one size: {self.size}, then {size}")
        if self._encoder is not None:
            for _ in range(repeat):
                self._encoder.send(frame.tobytes())
        else:
            self._frames.append(frame)
            self._repeats.append(repeat)
        self.count += 1

    def _open_mp4(self) -> None:
        self._scratch = tempfile.TemporaryDirectory(prefix="lidar-nav-video-")
        self._encoder = self._ffmpeg.write_frames(
            str(Path(self._scratch.name) / "video.mp4"),
            self.size,
            fps=self.fps,
            codec="libx264",
            pix_fmt_out="yuv420p",
            macro_block_size=16,
            ffmpeg_log_level="error",
        )
        self._encoder.send(None)  # start ffmpeg

    def close(self) -> Path:
        """Write the file (at least one frame must have come) and return its path."""
        if self.count == 0:
            raise ValueError(f"{self.path}: a video needs at least one frame")
        if self._encoder is None:
            path = write_gif(self.path, self._frames, fps=self.fps, repeats=self._repeats)
            self._frames, self._repeats = [], []
            return path
        self._encoder.close()
        self._encoder = None
        assert self._scratch is not None
        with self._scratch:
            data = (Path(self._scratch.name) / "video.mp4").read_bytes()
        with atomic_write(self.path) as handle:
            handle.write(data)
        return self.path

    def discard(self) -> None:
        """Drop what was written (nothing appears at :attr:`path`)."""
        if self._encoder is not None:
            self._encoder.close()
            self._encoder = None
        if self._scratch is not None:
            self._scratch.cleanup()
        self._frames = []

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, kind, *_: Any) -> None:
        if kind is not None:
            self.discard()


@dataclass(frozen=True)
class AgentView:
    """What the agent sees, drawn beside the top-down view.

    Attributes:
        lidar: the sensor that makes the scans.
        image_config: the occupancy image's geometry (an image encoder's own, else the paper's).
        reconstruct: ``scan (num_beams,) metres -> (size, size)`` occupancy probabilities in
            ``[0, 1]`` decoded from the encoder's posterior mean, or ``None`` (no decoder).
        image_label, reconstruction_label: what the two panels are labelled with.
    """

    lidar: LidarConfig
    image_config: OccupancyImageConfig = DEFAULT_IMAGE_CONFIG
    reconstruct: Callable[[np.ndarray], np.ndarray] | None = None
    image_label: str = "occupancy image of the scan"
    reconstruction_label: str = "decoded posterior mean"


def agent_view(lidar: LidarConfig, encoder: Any = None, *, seed: int = 0) -> AgentView:
    """The :class:`AgentView` of an agent observing through ``encoder`` (``None``: none).

    An encoder whose decoder :func:`lidar_nav_envs.encoder_eval.reconstruction.find_reconstructor`
    knows (the bundled VAEs; any encoder with ``reconstruct``) gets the reconstruction panel;
    its random samples (never shown) come from the named stream ``[seed, VIDEO_SAMPLES]``.
    """
    config = getattr(encoder, "image_config", None) or DEFAULT_IMAGE_CONFIG
    if encoder is None:
        return AgentView(lidar, config)
    from lidar_nav_envs.encoder_eval.reconstruction import (
        ReconstructionRequest,
        find_reconstructor,
    )
    from lidar_nav_envs.encoders import encode_checked
    from lidar_nav_envs.wrappers import LatentPipeline

    pipeline = LatentPipeline(encoder, lidar)
    request = ReconstructionRequest(
        pipeline.encoder, lidar, config, seed, type(pipeline.encoder).__name__
    )
    found = find_reconstructor(request)
    if found is None:
        return AgentView(lidar, config)
    reconstructor, _ = found
    rng = seeds.stream(seed, seeds.VIDEO_SAMPLES)
    image_label = (
        "occupancy image (encoder input)"
        if pipeline.encoder.input_kind == "image"
        else "occupancy image (encoder: ranges)"
    )

    def reconstruct(scan: np.ndarray) -> np.ndarray:
        inputs = pipeline.inputs(np.asarray(scan, dtype=np.float32)[None])
        mean, _ = encode_checked(pipeline.encoder, inputs)
        expected = reconstructor(inputs, mean, rng)[1]
        return np.clip(np.asarray(expected[0], dtype=np.float32), 0.0, 1.0)

    return AgentView(lidar, config, reconstruct, image_label)


def _latest_scan(env: gym.Env) -> np.ndarray | None:
    """The scan the env measured last (ranges in metres, 0.0 = no return), or ``None`` for an
    env without :attr:`~lidar_nav_envs.envs.LidarNavEnv.last_scan`."""
    return getattr(env.unwrapped, "last_scan", None)


def _font(size: int):
    _, _, ImageFont = _pillow()
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1: one bitmap size
        return ImageFont.load_default()


class EpisodeFilm:
    """The ``watch`` and ``ended`` callbacks of :func:`lidar_nav_envs.episodes.play_episodes`
    (through ``evaluate``) that film episodes into a :class:`VideoWriter`.

    ``watch(i, env)`` draws a frame of episode ``i`` (``env`` renders ``rgb_array``);
    ``ended(i, episode)`` captions the episode's frames with its outcome and writes them,
    episodes in order of their index: ``1 + targets`` frames an episode, the last shown
    ``1 + hold`` times as long.

    Args:
        writer: where the frames go.
        view: what the agent sees (the second and third panels).
        title: the caption's first line (the agent and the env, say).
        episodes: how many episodes are filmed (for "episode 2 of 5").
        hold: how many frames' time longer each episode's last frame is shown.
    """

    def __init__(
        self,
        writer: VideoWriter,
        view: AgentView,
        *,
        title: str,
        episodes: int,
        hold: int = HOLD_FRAMES,
    ) -> None:
        self.writer = writer
        self.view = view
        self.title = title
        self.episodes = episodes
        self.hold = hold
        self._pending: dict[int, list[np.ndarray]] = {}
        self._ended: dict[int, Episode] = {}
        self._next = 0
        self._large, self._small = _font(16), _font(13)

    @property
    def panels(self) -> int:
        return 3 if self.view.reconstruct is not None else 2

    @property
    def frame_size(self) -> tuple[int, int]:
        """``(width, height)`` of every frame in pixels."""
        return self.panels * PANEL_PIXELS, PANEL_PIXELS + CAPTION_PIXELS

    def watch(self, episode: int, env: gym.Env) -> None:
        self._pending.setdefault(episode, []).append(self._panels(env))

    def ended(self, episode: int, played: Episode) -> None:
        self._ended[episode] = played
        while self._next in self._ended:
            self._write(self._next, self._ended.pop(self._next))
            self._next += 1

    def _write(self, episode: int, played: Episode) -> None:
        frames = self._pending.pop(episode, [])
        for target, panels in enumerate(frames):
            last = target == len(frames) - 1
            frame = self._captioned(panels, episode, target, played)
            self.writer.append(frame, repeat=1 + (self.hold if last else 0))

    # -- drawing -----------------------------------------------------------------------------

    def _panels(self, env: gym.Env) -> np.ndarray:
        Image, ImageDraw, _ = _pillow()
        base = env.unwrapped
        view = self.view
        top = _fitted(np.asarray(env.render()), PANEL_PIXELS)
        scan = _latest_scan(env)
        if scan is None:
            raise TypeError(f"{type(base).__name__} keeps no scan to draw the agent's view from")
        pole = to_robot_frame(base.robot_pose, np.asarray(base.world.target_position)[None])[0]
        image = occupancy_images(np.asarray(scan)[None], view.lidar, view.image_config)[0]
        panels = [top, self._egocentric(np.where(image, 1.0, 0.0), pole, base)]
        labels = ["top-down", view.image_label]
        if view.reconstruct is not None:
            panels.append(self._egocentric(view.reconstruct(scan), pole, base))
            labels.append(view.reconstruction_label)
        picture = Image.fromarray(np.hstack(panels))
        draw = ImageDraw.Draw(picture)
        for k, label in enumerate(labels):
            draw.text((k * PANEL_PIXELS + 6, 4), label, fill=TEXT, font=self._small)
        return np.asarray(picture)

    def _egocentric(self, occupancy: np.ndarray, pole: np.ndarray, base: Any) -> np.ndarray:
        """Occupancy probabilities ``(size, size)`` as a panel: the robot and the pole marked."""
        Image, ImageDraw, _ = _pillow()
        config = self.view.image_config
        p = np.clip(occupancy, 0.0, 1.0)[..., None]
        rgb = (np.array(FREE) * (1 - p) + np.array(OCCUPIED) * p).astype(np.uint8)
        scale = PANEL_PIXELS / config.size
        picture = Image.fromarray(rgb).resize((PANEL_PIXELS, PANEL_PIXELS), Image.NEAREST)
        draw = ImageDraw.Draw(picture)
        row, col = config.pixel_of(pole)
        ring = max(0.35 / config.resolution * scale, 6.0)
        x, y = col * scale, row * scale
        draw.ellipse((x - ring, y - ring, x + ring, y + ring), outline=TARGET, width=2)
        robot = max(float(base.task.robot_radius) / config.resolution * scale, 3.0)
        centre = PANEL_PIXELS / 2
        draw.ellipse((centre - robot, centre - robot, centre + robot, centre + robot), fill=ROBOT)
        return np.asarray(picture)

    def _captioned(self, panels: np.ndarray, episode: int, target: int, played: Episode):
        Image, ImageDraw, _ = _pillow()
        width, height = self.frame_size
        picture = Image.new("RGB", (width, height), CAPTION_BACKGROUND)
        picture.paste(Image.fromarray(panels), (0, 0))
        draw = ImageDraw.Draw(picture)
        draw.text((8, PANEL_PIXELS + 4), self.title, fill=TEXT, font=self._small)
        line = (
            f"episode {episode + 1} of {self.episodes} (seed {played.seed}), "
            f"target {target} of {played.targets}: "
        )
        draw.text((8, PANEL_PIXELS + 24), line, fill=TEXT, font=self._large)
        offset = draw.textlength(line, font=self._large)
        outcome = played.outcome
        draw.text(
            (8 + offset, PANEL_PIXELS + 24),
            WORDS.get(outcome, outcome),
            fill=OUTCOME_COLOURS.get(outcome, TEXT),
            font=self._large,
        )
        return np.asarray(picture)


def _fitted(image: np.ndarray, side: int) -> np.ndarray:
    """``image`` scaled to fit a ``side`` x ``side`` square, centred on the background."""
    Image, _, _ = _pillow()
    height, width = image.shape[:2]
    scale = side / max(height, width)
    size = (max(1, round(width * scale)), max(1, round(height * scale)))
    scaled = Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8)).resize(
        size, Image.BILINEAR
    )
    square = Image.new("RGB", (side, side), BACKGROUND)
    square.paste(scaled, ((side - size[0]) // 2, (side - size[1]) // 2))
    return np.asarray(square)


__all__ = [
    "CAPTION_PIXELS",
    "HOLD_FRAMES",
    "PANEL_PIXELS",
    "VIDEO_SUFFIXES",
    "AgentView",
    "EpisodeFilm",
    "VideoWriter",
    "agent_view",
    "video_suffix",
]
