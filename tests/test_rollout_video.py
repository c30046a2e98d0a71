"""``lidar-nav rollout``: a video of an agent's episodes (GIF, or MP4 with the video extra),
each frame the top-down view beside the agent's view, of the expected frame count and size;
one-line errors (exit 2) for a bad suffix or a missing extra."""

from __future__ import annotations

import re
import sys

import numpy as np
import pytest
from agents_for_tests import run_cli as run

from lidar_nav_envs.video import CAPTION_PIXELS, HOLD_FRAMES, PANEL_PIXELS, VideoWriter

Image = pytest.importorskip("PIL.Image")


def targets_played(printed: str) -> list[int]:
    return [int(t) for t in re.findall(r"after +(\d+) targets", printed)]


def gif_frames(path) -> tuple[int, tuple[int, int]]:
    with Image.open(path) as image:
        return image.n_frames, image.size


def test_a_reference_agent_is_filmed_as_a_gif(tmp_path, capsys):
    out = tmp_path / "oracle.gif"
    code, printed, err = run(
        capsys, "rollout", "--agent", "scripted-oracle", "--episodes", "2", "--out", str(out)
    )
    assert code == 0, err
    assert "scripted-oracle agent on SimpleRoom-v0 (analytic), 2 episodes: reached 100%" in printed
    targets = targets_played(printed)
    assert len(targets) == 2
    # one frame after each reset and after each target; no decoder: two panels
    assert gif_frames(out) == (sum(t + 1 for t in targets), (2 * PANEL_PIXELS, 368))


def test_a_trained_agent_is_filmed_with_its_vae_reconstruction(tiny_agent_run, tmp_path, capsys):
    out = tmp_path / "agent.gif"
    code, printed, err = run(
        capsys, "rollout", "--agent", str(tiny_agent_run), "--episodes", "2", "--out", str(out)
    )
    assert code == 0, err
    targets = targets_played(printed)
    count, size = gif_frames(out)
    assert count == sum(t + 1 for t in targets)
    assert size == (3 * PANEL_PIXELS, PANEL_PIXELS + CAPTION_PIXELS)  # top-down, image, decoder
    with Image.open(out) as image:
        image.seek(count - 1)
        frame = np.asarray(image.convert("RGB"))
    reconstruction = frame[:PANEL_PIXELS, 2 * PANEL_PIXELS :]
    assert (reconstruction < 128).any()  # the decoder drew something occupied


def test_an_mp4_when_the_video_extra_is_installed(tmp_path, capsys):
    ffmpeg = pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "walker.mp4"
    code, printed, err = run(
        capsys, "rollout", "--agent", "pole-blind", "--episodes", "2", "--out", str(out)
    )
    assert code == 0, err
    reader = ffmpeg.read_frames(str(out))
    meta = next(reader)
    frames = sum(1 for _ in reader)
    targets = targets_played(printed)
    assert frames == sum(t + 1 + HOLD_FRAMES for t in targets)  # MP4 holds by repeating
    assert tuple(meta["size"]) == (2 * PANEL_PIXELS, PANEL_PIXELS + CAPTION_PIXELS)


def test_without_the_video_extra_an_mp4_is_one_line_naming_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # as if not installed
    code, _, err = run(capsys, "rollout", "--episodes", "1", "--out", str(tmp_path / "x.mp4"))
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "lidar-nav-envs[video]" in err
    assert not (tmp_path / "x.mp4").exists()


@pytest.mark.parametrize("name", ["video.avi", "video"])
def test_an_unknown_suffix_is_one_line_and_exit_2(name, tmp_path, capsys):
    code, _, err = run(capsys, "rollout", "--episodes", "1", "--out", str(tmp_path / name))
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("lidar-nav rollout: error: ") and ".gif or .mp4" in lines[0]


def test_an_unknown_agent_is_one_line_and_exit_2(capsys):
    code, _, err = run(capsys, "rollout", "--agent", "no-such-agent")
    assert code == 2 and len(err.strip().splitlines()) == 1 and "pole-blind" in err, err


def test_the_writer_keeps_one_frame_size_and_writes_nothing_on_failure(tmp_path):
    path = tmp_path / "v.gif"
    with pytest.raises(ValueError, match="one size"), VideoWriter(path) as writer:
        writer.append(np.zeros((4, 6, 3), np.uint8))
        writer.append(np.zeros((6, 4, 3), np.uint8))
    assert not path.exists()
    with pytest.raises(ValueError, match="at least one frame"):
        VideoWriter(path).close()
