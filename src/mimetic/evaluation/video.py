"""mp4 videos of rollouts (imageio with its bundled ffmpeg; no system install needed).

``record_video`` runs one episode of an environment created with ``render_mode="rgb_array"``
and writes its frames; ``write_video`` writes any ``(T, H, W, 3)`` uint8 frames. Files are
written to a temporary name and renamed, so a crash never leaves half a video.
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from mimetic.core.fileio import NoSpaceError, file_size_limit, free_bytes, limits, published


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
        if not mp4_complete(tmp):  # ffmpeg stopped early (imageio does not say why)
            size = os.path.getsize(tmp)
            limit = file_size_limit()
            if (limit is not None and size >= limit) or free_bytes(tmp) < (1 << 20):
                raise NoSpaceError(errno.ENOSPC, f"{path}: ffmpeg stopped after {size} bytes: "
                                   f"{limits(path)}; free space or raise the limit (no "
                                   "video was written)")
            raise RuntimeError(f"{path}: ffmpeg wrote an incomplete mp4 ({size} bytes); no "
                               "video was written")
    return path


def mp4_complete(path: str | os.PathLike[str]) -> bool:
    """Whether the file's top-level MP4 boxes tile it exactly and include the ``moov`` box
    (which ffmpeg writes last): a video cut short by a full disk or a size limit is not."""
    size = os.path.getsize(path)
    seen = set()
    offset = 0
    with open(path, "rb") as handle:
        while offset < size:
            handle.seek(offset)
            head = handle.read(16)
            if len(head) < 8:
                return False
            length, kind = int.from_bytes(head[:4], "big"), head[4:8]
            if length == 1:
                if len(head) < 16:
                    return False
                length = int.from_bytes(head[8:16], "big")
            elif length == 0:
                length = size - offset
            if length < 8 or offset + length > size:
                return False
            seen.add(kind)
            offset += length
    return b"moov" in seen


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
