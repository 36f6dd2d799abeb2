"""mp4 videos of rollouts (imageio with its bundled ffmpeg; no system install needed).

``record_video`` runs one episode of an environment created with ``render_mode="rgb_array"``
and writes its frames; ``write_video`` writes any ``(T, H, W, 3)`` uint8 frames. Files are
written to a temporary name and renamed, so a crash never leaves half a video.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mimetic.core.fileio import published


def write_video(frames: Sequence[np.ndarray] | np.ndarray, path: str | os.PathLike[str],
                fps: int = 20) -> Path:
    """Write uint8 RGB frames (all the same size) to an H.264 mp4."""
    import imageio.v2 as imageio

    path = Path(path)
    stack = [np.asarray(frame) for frame in frames]
    if not stack:
        raise ValueError("frames: expected at least one frame")
    shape = stack[0].shape
    for index, frame in enumerate(stack):
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"frames[{index}]: expected uint8 (H, W, 3), got {frame.dtype} "
                             f"{frame.shape}")
        if frame.shape != shape:
            raise ValueError(f"frames[{index}]: shape {frame.shape} differs from frames[0]'s "
                             f"{shape}")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=".mp4", dir=path.parent)
    os.close(fd)
    with published(tmp, path):
        writer = imageio.get_writer(tmp, fps=fps, codec="libx264", macro_block_size=1,
                                    format="FFMPEG")
        try:
            for frame in stack:
                writer.append_data(frame)
        finally:
            writer.close()
    return path


def record_video(env: Any, act: Callable[[Any], Any], horizon: int, seed: int,
                   path: str | os.PathLike[str], fps: int = 20) -> tuple[Path, float]:
    """Roll out ``act`` in ``env`` (``render_mode="rgb_array"``); returns the video and the
    episode's return."""
    observation, _ = env.reset(seed=seed)
    frames = [env.render()]
    total = 0.0
    for _ in range(horizon):
        observation, reward, terminated, truncated, _ = env.step(act(observation))
        total += float(reward)
        frames.append(env.render())
        if terminated or truncated:
            break
    if frames[0] is None:
        raise ValueError("env: render() returned None; create it with render_mode='rgb_array'")
    return write_video(frames, path, fps), total
