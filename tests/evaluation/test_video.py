"""mp4 videos of rollouts."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import imageio.v2 as imageio
import numpy as np
import pytest

import mimetic.envs  # noqa: F401  (registers the environments)
from mimetic.evaluation.video import record_video, write_video


def test_write_video_round_trips_frame_count_and_size(tmp_path: Path) -> None:
    frames = [np.full((24, 40, 3), 10 * i, dtype=np.uint8) for i in range(12)]
    path = write_video(frames, tmp_path / "clip.mp4", fps=10)
    reader = imageio.get_reader(path)
    assert reader.count_frames() == 12
    assert tuple(reader.get_meta_data()["size"]) == (40, 24)
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]  # no temporary left


def test_record_video_of_a_gridworld(tmp_path: Path) -> None:
    env = gym.make("mimetic/GridWorld-v0", size=6, macrocells=3, horizon=8,
                   render_mode="rgb_array")
    path, episode_return = record_video(env, lambda o: 3, horizon=8, seed=0,
                                          path=tmp_path / "episode.mp4", fps=4)
    assert imageio.get_reader(path).count_frames() == 9
    assert np.isfinite(episode_return)


def test_bad_frames_are_rejected_naming_the_frame(tmp_path: Path) -> None:
    frames = [np.zeros((8, 8, 3), np.uint8), np.zeros((8, 8, 3), np.float32)]
    with pytest.raises(ValueError, match=r"frames\[1\]: expected uint8"):
        write_video(frames, tmp_path / "bad.mp4")
