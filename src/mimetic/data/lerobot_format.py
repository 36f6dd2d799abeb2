"""LeRobot datasets (format v2.1) in and out of the demonstration store.

LeRobot (Cadene et al. 2024, "LeRobot: State-of-the-art Machine Learning for Real-World
Robotics in Pytorch", github.com/huggingface/lerobot) stores a dataset as a directory; this
module reads and writes its codebase version **v2.1** (reads v2.0 too, which differs only in
its statistics file), without LeRobot itself (it pins its own torch), using pyarrow for the
tables and PyAV for the videos::

    meta/info.json               codebase_version "v2.1", fps, features {name: {dtype, shape,
                                 names[, info]}}, totals, chunks_size, data_path, video_path
    meta/episodes.jsonl          {"episode_index", "tasks": [str], "length"} per line
    meta/tasks.jsonl             {"task_index", "task"} per line
    meta/episodes_stats.jsonl    {"episode_index", "stats": {feature: {min, max, mean, std,
                                 count}}} per line (v2.1)
    meta/stats.json              the same, over all episodes (v2.0; written too)
    data/chunk-000/episode_000000.parquet    one row per frame: every non-video feature plus
                                 timestamp, frame_index, episode_index, index, task_index
    videos/chunk-000/<feature>/episode_000000.mp4   one video per camera and episode

A row (frame ``t``) holds the observation ``o_t`` and the action ``a_t`` taken in it, so an
episode of ``T`` actions has ``T`` rows and no final observation ``o_T``. The mapping:

================================  ===================================================
store (episode i)                 LeRobot
================================  ===================================================
``obs/<cam>`` (uint8 H, W, 3)     ``observation.images.<cam>``, dtype video: mp4 (H.264,
                                  yuv420p -- yuv444p for odd sizes -- CRF ``crf``, GOP 2)
                                  holding ``T + 1`` frames, the last one ``o_T`` (LeRobot
                                  only decodes the frames of its rows' timestamps)
``obs/<key>`` (vectors)           ``observation.<key>`` (``state`` -> ``observation.state``)
final vector obs o_T              ``meta/mimetic.json`` ``episodes[i].final_observation``
``actions``                       ``action``
``rewards``                       ``next.reward`` (when some episode has rewards)
``terminated``                    ``next.done`` (True on the last row when terminated)
labels                            ``label.<name>``
env_args, key map, shapes         ``meta/mimetic.json`` (LeRobot ignores it)
================================  ===================================================

Vectors are stored exactly (fixed-size list columns of their own dtype); camera frames go
through a lossy video codec, so images come back close, not equal. Datasets mimetic did not
write import with ``observation.images.<cam>`` / ``observation.image`` / ``observation.<key>``
as observations (videos, or PNG-embedded ``image`` columns), ``action`` as actions,
``next.reward`` / ``next.done`` when present, and the final observation a repeat of the last
row's; their timestamps, indices, tasks and other columns are not kept. Format v3.0
(``file-XXX.parquet`` holding many episodes) is refused with a message.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from mimetic.core.fileio import published, published_directory
from mimetic.core.types import Trajectory
from mimetic.data.store import (
    ARRAY_KEY,
    DemonstrationStore,
    _is_image,
    _temporary,
    _temporary_directory,
    reading,
)

CODEBASE_VERSION = "v2.1"
READS = ("v2.0", "v2.1")
CHUNKS_SIZE = 1000
DATA_PATH = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet"
VIDEO_PATH = "videos/chunk-{episode_chunk:03d}/{video_key}/episode_{episode_index:06d}.mp4"
EXTRAS = "meta/mimetic.json"
EXTRAS_FORMAT, EXTRAS_VERSION = "mimetic.lerobot-extras", 1
IMAGE_PREFIX, OBSERVATION_PREFIX, LABEL_PREFIX = "observation.images.", "observation.", "label."
ACTION, REWARD, DONE = "action", "next.reward", "next.done"
ENCODERS = ("libx264", "libsvtav1")
"""H.264 first (fast, decoded everywhere), else SVT-AV1 (LeRobot's own default)."""
NUMERIC = {"bool", "float16", "float32", "float64", "int8", "int16", "int32", "int64", "uint8",
           "uint16", "uint32", "uint64"}


class LeRobotFormatError(ValueError):
    """A LeRobot dataset that cannot be converted; the message names file, episode and key."""


def _require() -> tuple[Any, Any, Any]:
    """pyarrow, pyarrow.parquet and av, or a ModuleNotFoundError naming the extra."""
    try:
        import av
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError as error:
        raise ModuleNotFoundError(f'{error}; LeRobot datasets need pyarrow and av: pip '
                                  'install "mimetic[lerobot]"') from error
    return pa, pq, av


def is_lerobot_dataset(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is a directory with ``meta/info.json``; reads nothing."""
    return (Path(path) / "meta" / "info.json").is_file()


# ------------------------------------------------------------------------------ reading
def _json_lines(path: Path) -> list[dict[str, Any]]:
    try:
        return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    except json.JSONDecodeError as error:
        raise LeRobotFormatError(f"{path}: not JSON lines ({error})") from error


def _finite(values: np.ndarray, where: str, name: str) -> np.ndarray:
    if np.issubdtype(values.dtype, np.floating) and not np.all(np.isfinite(values)):
        raise LeRobotFormatError(f"{where}, key {name}: contains NaN or infinite values; clean "
                                 "or drop the episode first")
    return values


def _column(table: Any, name: str, where: str, shape: tuple[int, ...],
            stored: tuple[int, ...] | None = None) -> np.ndarray:
    """A numeric column as ``(rows, *per_sample)`` (``stored``: the per-sample shape mimetic
    wrote, which ``meta/info.json`` spells ``[1]`` for ``()``); lists must not be ragged."""
    import pyarrow as pa
    import pyarrow.compute as pc

    column = table.column(name)
    if column.null_count:
        raise LeRobotFormatError(f"{where}, key {name}: {column.null_count} missing (null) "
                                 "values")
    array = column.combine_chunks()
    rows, dims = len(array), []
    while (pa.types.is_list(array.type) or pa.types.is_large_list(array.type)
           or pa.types.is_fixed_size_list(array.type)):
        sizes = pc.list_value_length(array).to_numpy(zero_copy_only=False)
        if sizes.size and (sizes.min() != sizes.max()):
            raise LeRobotFormatError(f"{where}, key {name}: rows of different lengths "
                                     f"({int(sizes.min())} to {int(sizes.max())}); expected "
                                     f"shape {list(shape)} in every row")
        dims.append(int(sizes[0]) if sizes.size else 0)
        array = array.flatten()
        if array.null_count:
            raise LeRobotFormatError(f"{where}, key {name}: missing (null) values")
    values = array.to_numpy(zero_copy_only=False).reshape(rows, *dims)
    if tuple(dims) != shape and not (shape == (1,) and not dims):
        raise LeRobotFormatError(f"{where}, key {name}: per-frame shape {tuple(dims)}, "
                                 f"meta/info.json says {list(shape)}")
    return values if stored is None else values.reshape(rows, *stored)


def _png_column(table: Any, name: str, where: str) -> np.ndarray:
    """An ``image`` feature (PNG or JPEG bytes in a struct column) as uint8 RGB frames,
    decoded with PyAV's image codecs (no Pillow needed)."""
    _, _, av = _require()
    frames = []
    for row, cell in enumerate(table.column(name).to_pylist()):
        data = cell.get("bytes") if isinstance(cell, dict) else None
        if not data:
            raise LeRobotFormatError(f"{where}, key {name}, frame {row}: no embedded image "
                                     "bytes (images kept as separate files are not read)")
        codec = "mjpeg" if data[:2] == b"\xff\xd8" else "png"
        try:
            decoded = av.CodecContext.create(codec, "r").decode(av.Packet(data))
            frames.append(decoded[0].to_ndarray(format="rgb24"))
        except (av.error.FFmpegError, IndexError, ValueError) as error:
            raise LeRobotFormatError(f"{where}, key {name}, frame {row}: not a readable image "
                                     f"({error})") from error
    return np.stack(frames)


def _decode(path: Path, where: str, name: str) -> np.ndarray:
    """Every frame of the video at ``path`` as uint8 ``(N, H, W, 3)``."""
    _, _, av = _require()
    if not path.is_file():
        raise LeRobotFormatError(f"{where}, key {name}: video {path} is missing")
    try:
        with av.open(str(path)) as container:
            frames = [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]
    except (av.error.FFmpegError, OSError, ValueError) as error:
        raise LeRobotFormatError(f"{where}, key {name}: video {path} cannot be decoded "
                                 f"({error})") from error
    if not frames:
        raise LeRobotFormatError(f"{where}, key {name}: video {path} has no frames")
    return np.stack(frames)


def _roles(root: Path, features: dict[str, Any], extras: dict[str, Any]) -> dict[str, Any]:
    """Which features are observations (-> store key), labels, rewards and dones."""
    if extras:
        roles: dict[str, Any] = {"observations": dict(extras.get("observations", {})),
                                 "labels": dict(extras.get("labels", {})),
                                 "reward": extras.get("reward"),
                                 "done": DONE if DONE in features else None}
        for name in [*roles["observations"], *roles["labels"], roles["reward"] or ACTION]:
            if name not in features:
                raise LeRobotFormatError(f"{root / EXTRAS}: names feature {name!r}, which "
                                         "meta/info.json does not list; the two files "
                                         "disagree (was one of them edited?)")
        return roles
    observations: dict[str, str] = {}
    labels: dict[str, str] = {}
    for name, feature in features.items():
        dtype = str(feature.get("dtype"))
        if name.startswith(OBSERVATION_PREFIX) and (dtype in NUMERIC
                                                    or dtype in ("video", "image")):
            key = (name[len(IMAGE_PREFIX):] if name.startswith(IMAGE_PREFIX)
                   else name[len(OBSERVATION_PREFIX):])
            if key in observations.values() or "/" in key or not key:
                raise LeRobotFormatError(f"{root / 'meta/info.json'}: feature {name!r} maps to "
                                         f"observation key {key!r}, which is empty, contains "
                                         "'/' or is taken; rename the feature")
            observations[name] = key
        elif name.startswith(LABEL_PREFIX) and dtype in NUMERIC:
            labels[name] = name[len(LABEL_PREFIX):]
    return {"observations": observations, "labels": labels,
            "reward": REWARD if REWARD in features else None,
            "done": DONE if DONE in features else None}


def read_lerobot(source: str | os.PathLike[str]) -> tuple[list[Trajectory], dict[str, Any]]:
    """Every episode of the LeRobot v2.0/v2.1 dataset directory ``source``, checked (videos
    decoded), and its env_args. Raises :class:`LeRobotFormatError`."""
    _, pq, _ = _require()
    import pyarrow as pa

    root = Path(source)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such directory")
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise LeRobotFormatError(f"{root}: no meta/info.json; not a LeRobot dataset directory")
    try:
        info = json.loads(info_path.read_text())
    except json.JSONDecodeError as error:
        raise LeRobotFormatError(f"{info_path}: not JSON ({error})") from error
    version = str(info.get("codebase_version"))
    if version not in READS:
        raise LeRobotFormatError(f"{info_path}: codebase_version {version!r}; mimetic reads "
                                 f"LeRobot {', '.join(READS)} (per-episode parquet files and "
                                 "videos); convert the dataset to v2.1 with LeRobot first")
    for key in ("features", "fps"):
        if key not in info:
            raise LeRobotFormatError(f"{info_path}: missing key {key!r}")
    features: dict[str, Any] = info["features"]
    if ACTION not in features:
        raise LeRobotFormatError(f"{info_path}: features has no {ACTION!r} (features: "
                                 f"{sorted(features)}); mimetic needs the actions")
    extras: dict[str, Any] = {}
    if (root / EXTRAS).is_file():
        try:
            extras = dict(json.loads((root / EXTRAS).read_text()))
        except (json.JSONDecodeError, TypeError, ValueError) as error:
            raise LeRobotFormatError(f"{root / EXTRAS}: not a JSON object ({error})") from error
        if extras.get("format") != EXTRAS_FORMAT or extras.get("version") != EXTRAS_VERSION:
            raise LeRobotFormatError(f"{root / EXTRAS}: format {extras.get('format')!r} version "
                                     f"{extras.get('version')!r}; this mimetic reads "
                                     f"{EXTRAS_FORMAT!r} version {EXTRAS_VERSION}")
    roles = _roles(root, features, extras)
    if not roles["observations"]:
        raise LeRobotFormatError(f"{info_path}: no observation.* features (features: "
                                 f"{sorted(features)})")
    episodes_path = root / "meta" / "episodes.jsonl"
    if not episodes_path.is_file():
        raise LeRobotFormatError(f"{root}: missing meta/episodes.jsonl (one line per episode "
                                 "with episode_index and length)")
    listed = sorted(_json_lines(episodes_path), key=lambda e: int(e.get("episode_index", -1)))
    chunks_size = int(info.get("chunks_size", CHUNKS_SIZE))
    data_path = str(info.get("data_path") or DATA_PATH)
    video_path = str(info.get("video_path") or VIDEO_PATH)
    shapes = {name: tuple(int(n) for n in f.get("shape", ())) for name, f in features.items()}
    stored_shapes = {k: tuple(v) for k, v in extras.get("shapes", {}).items()}
    extra_episodes = list(extras.get("episodes", []))
    if extras and len(extra_episodes) != len(listed):
        raise LeRobotFormatError(f"{root / EXTRAS}: {len(extra_episodes)} episodes, "
                                 f"meta/episodes.jsonl lists {len(listed)}")
    episodes = []
    for position, entry in enumerate(listed):
        if "episode_index" not in entry or "length" not in entry:
            raise LeRobotFormatError(f"{episodes_path}: line {position + 1} lacks "
                                     "episode_index or length")
        index, length = int(entry["episode_index"]), int(entry["length"])
        file = root / data_path.format(episode_chunk=index // chunks_size, episode_index=index)
        where = f"{file}: episode {index}"
        if not file.is_file():
            raise LeRobotFormatError(f"{where}: the episode's parquet file is missing")
        try:
            table = pq.read_table(file)
        except (pa.ArrowException, OSError) as error:
            raise LeRobotFormatError(f"{where}: not a readable parquet file ({error})") from error
        if table.num_rows != length or length < 1:
            raise LeRobotFormatError(f"{where}: {table.num_rows} rows, meta/episodes.jsonl says "
                                     f"length {length} (and an episode needs at least one)")
        if "episode_index" in table.column_names:
            found = _column(table, "episode_index", where, (1,))
            if np.any(found != index):
                raise LeRobotFormatError(f"{where}, key episode_index: holds "
                                         f"{sorted(set(found.tolist()))}, expected {index}")
        wanted = [ACTION, *roles["labels"], *([roles["reward"]] if roles["reward"] else []),
                  *([roles["done"]] if roles["done"] else []),
                  *[n for n in roles["observations"] if features[n]["dtype"] != "video"]]
        for name in wanted:
            if name not in table.column_names:
                raise LeRobotFormatError(f"{where}: missing key {name!r} (meta/info.json lists "
                                         "it as a feature)")

        def values(name: str, table: Any = table, where: str = where) -> np.ndarray:
            return _finite(_column(table, name, where, shapes[name], stored_shapes.get(name)),
                           where, name)

        finals = extra_episodes[position].get("final_observation", {}) if extras else {}
        observations = {}
        for name, key in roles["observations"].items():
            dtype = features[name]["dtype"]
            if dtype == "video":
                video = root / video_path.format(episode_chunk=index // chunks_size,
                                                 video_key=name, episode_index=index)
                frames = _decode(video, where, name)
                if len(frames) < length:
                    raise LeRobotFormatError(f"{where}, key {name}: video {video} has "
                                             f"{len(frames)} frames, the episode {length} rows")
                final = frames[length] if extras and len(frames) > length else frames[length - 1]
                observations[key] = np.concatenate([frames[:length], final[None]])
                continue
            rows = _png_column(table, name, where) if dtype == "image" else values(name)
            if name in finals:
                final = np.asarray(finals[name], dtype=rows.dtype).reshape(rows.shape[1:])
            else:
                final = rows[-1]
            observations[key] = np.concatenate([rows, final[None]])
        obs: Any = (observations[ARRAY_KEY] if extras.get("array_observations")
                    and list(observations) == [ARRAY_KEY] else observations)
        done = values(roles["done"]) if roles["done"] else np.zeros(length, dtype=bool)
        try:
            episodes.append(Trajectory(
                observations=obs, actions=values(ACTION),
                rewards=values(roles["reward"]).reshape(length) if roles["reward"] else None,
                terminated=bool(done.reshape(length)[-1]),
                labels={label: values(name) for name, label in roles["labels"].items()}
                or None))
        except ValueError as error:
            raise LeRobotFormatError(f"{where}: {error}") from error
    env_args = dict(extras.get("env_args") or {"env_name": info.get("robot_type") or root.name,
                                                "env_kwargs": {"fps": info["fps"]}})
    return episodes, env_args


def import_lerobot(source: str | os.PathLike[str], target: str | os.PathLike[str], *,
                   overwrite: bool = False) -> DemonstrationStore:
    """A new store at ``target`` holding every episode of the LeRobot v2.0/v2.1 dataset
    directory ``source``, in episode-index order. Every episode is read and checked (videos
    decoded) before the store is written; see the module docstring for the mapping."""
    target = Path(target)
    if target.exists() and not overwrite:
        raise FileExistsError(f"{target}: exists; pass overwrite=True (--overwrite) to "
                              "replace it")
    episodes, env_args = read_lerobot(source)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temporary(target)
    with published(tmp, target):
        store = DemonstrationStore.create(tmp, str(env_args.get("env_name")),
                                          dict(env_args.get("env_kwargs") or {}),
                                          overwrite=True)
        if episodes:
            store.append(episodes)
    return DemonstrationStore(target)


# ------------------------------------------------------------------------------ writing
def _encode(path: Path, frames: np.ndarray, fps: int, crf: int) -> dict[str, Any]:
    """``frames`` (N, H, W, 3) uint8 as an H.264 mp4; LeRobot's ``info`` of the video."""
    _, _, av = _require()
    height, width = frames.shape[1:3]
    pix_fmt = "yuv420p" if height % 2 == 0 and width % 2 == 0 else "yuv444p"
    path.parent.mkdir(parents=True, exist_ok=True)
    encoder = next((name for name in ENCODERS if name in av.codecs_available), None)
    if encoder is None:
        raise ModuleNotFoundError(f"this PyAV build has none of the video encoders {ENCODERS}; "
                                  "install PyAV's own wheel: pip install av")
    with av.open(str(path), "w", format="mp4") as container:
        stream = container.add_stream(encoder, rate=fps)
        stream.width, stream.height, stream.pix_fmt = width, height, pix_fmt
        stream.options = {"crf": str(crf), "g": "2"}  # GOP 2 as LeRobot: cheap random access
        for frame in frames:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")))
        container.mux(stream.encode())
        codec = stream.codec_context.codec.name
    return {"video.fps": fps, "video.height": int(height), "video.width": int(width),
            "video.channels": 3, "video.codec": "av1" if "av1" in codec else "h264",
            "video.pix_fmt": pix_fmt, "video.is_depth_map": False, "has_audio": False}


def _arrow(values: np.ndarray) -> Any:
    """``(rows, *shape)`` as a plain column (shape () or (1,)) or fixed-size lists."""
    import pyarrow as pa

    rows, shape = values.shape[0], values.shape[1:]
    if int(np.prod(shape, dtype=np.int64)) == 1 and len(shape) <= 1:
        return pa.array(values.reshape(rows))
    array = pa.array(np.ascontiguousarray(values).reshape(-1))
    for size in reversed(shape):
        array = pa.FixedSizeListArray.from_arrays(array, size)
    return array


def _stats(values: np.ndarray, image: bool) -> dict[str, Any]:
    """LeRobot's per-episode statistics: over rows; images per channel, (3, 1, 1), in 0..1."""
    array = values.astype(np.float64)
    if image:
        array = array.reshape(-1, array.shape[-1]) / 255.0
    stats = {"min": array.min(axis=0), "max": array.max(axis=0), "mean": array.mean(axis=0),
             "std": array.std(axis=0)}
    if image:
        stats = {k: v.reshape(-1, 1, 1) for k, v in stats.items()}
    elif array.ndim == 1:
        stats = {k: v.reshape(1) for k, v in stats.items()}
    return {**{k: v.tolist() for k, v in stats.items()}, "count": [int(values.shape[0])]}


def _pooled(per_episode: list[dict[str, Any]]) -> dict[str, Any]:
    """Statistics over all episodes from the per-episode ones (pooled mean and variance)."""
    counts = np.array([s["count"][0] for s in per_episode], dtype=np.float64)
    means = np.array([s["mean"] for s in per_episode])
    variances = np.array([s["std"] for s in per_episode]) ** 2
    weights = counts.reshape(-1, *[1] * (means.ndim - 1))
    mean = (means * weights).sum(axis=0) / counts.sum()
    variance = ((variances + (means - mean) ** 2) * weights).sum(axis=0) / counts.sum()
    return {"min": np.min([s["min"] for s in per_episode], axis=0).tolist(),
            "max": np.max([s["max"] for s in per_episode], axis=0).tolist(),
            "mean": mean.tolist(), "std": np.sqrt(variance).tolist(),
            "count": [int(counts.sum())]}


def _feature_names(path: Path, layout: dict[str, Any]) -> dict[str, str]:
    """Store observation key -> LeRobot feature, checked before anything is written."""
    names = {}
    for key, (shape, dtype) in layout["obs"].items():
        image = _is_image(np.empty((0, *shape), dtype=dtype))
        if image and (len(shape) != 3 or shape[-1] != 3):
            raise LeRobotFormatError(f"{path}: episode 0, key obs/{key}: camera frames of shape "
                                     f"{shape}; LeRobot videos hold RGB frames (H, W, 3): "
                                     "convert them (e.g. repeat a grey channel) first")
        names[key] = (IMAGE_PREFIX if image else OBSERVATION_PREFIX) + key
    taken = {ACTION, REWARD, DONE, *[LABEL_PREFIX + k for k in layout["labels"]]}
    for key, name in names.items():
        if name in taken or list(names.values()).count(name) > 1:
            raise LeRobotFormatError(f"{path}: episode 0, key obs/{key}: feature {name!r} is "
                                     "taken; rename the observation")
    return names


def export_lerobot(store_path: str | os.PathLike[str], target: str | os.PathLike[str], *,
                   overwrite: bool = False, fps: int = 10, task: str | None = None,
                   crf: int = 18) -> Path:
    """Write the store at ``store_path`` as a LeRobot v2.1 dataset directory ``target``,
    atomically. ``fps`` sets the timestamps and videos (the store keeps no rate), ``task``
    the single task every episode gets (default: the env name), ``crf`` the H.264 quality
    (0 lossless-ish luma, 18 about visually lossless, 23 ffmpeg's default)."""
    pa, pq, _ = _require()

    store = DemonstrationStore(store_path)
    target = Path(target)
    if target.exists() or target.is_symlink():
        if not overwrite:
            raise FileExistsError(f"{target}: exists; pass overwrite=True (--overwrite) to "
                                  "replace it")
        if target.is_dir() and any(target.iterdir()) and not is_lerobot_dataset(target):
            raise FileExistsError(f"{target}: a directory that is not a LeRobot dataset; "
                                  "refusing to replace it (remove it yourself or pick another "
                                  "target)")
    if fps < 1:
        raise ValueError(f"fps: expected a positive integer, got {fps}")
    layout = store.layout()
    if layout["actions"] is None:
        raise LeRobotFormatError(f"{store.path}: the store has no episodes; a LeRobot dataset "
                                 "needs at least one")
    names = _feature_names(store.path, layout)
    images = {key for key, name in names.items() if name.startswith(IMAGE_PREFIX)}
    env_args = store.env_args
    task = task if task is not None else str(env_args.get("env_name", ""))
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(_temporary_directory(target))
    with published_directory(tmp, target, replace=overwrite):
        (tmp / "meta").mkdir()
        with reading(store.path) as handle:
            with_rewards = any(bool(handle["data"][f"demo_{i}"].attrs.get("has_rewards", True))
                               for i in range(len(store)))
        lines, stats_lines, extra_episodes = [], [], []
        all_stats: dict[str, list[dict[str, Any]]] = {}
        video_info: dict[str, dict[str, Any]] = {}
        dtypes: dict[str, str] = {}
        first_row = 0
        for index in range(len(store)):
            episode = store.episode(index)
            length = len(episode)
            observations: dict[str, np.ndarray] = (
                dict(episode.observations) if isinstance(episode.observations, Mapping)
                else {ARRAY_KEY: np.asarray(episode.observations)})
            chunk = index // CHUNKS_SIZE
            columns: dict[str, np.ndarray] = {}
            finals = {}
            for key, name in names.items():
                values = observations[key]
                if key in images:
                    video = tmp / VIDEO_PATH.format(episode_chunk=chunk, video_key=name,
                                                    episode_index=index)
                    video_info[name] = _encode(video, values, fps, crf)
                    all_stats.setdefault(name, []).append(_stats(values[:length], True))
                else:
                    columns[name] = values[:length]
                    finals[name] = values[length].tolist()
            columns[ACTION] = episode.actions
            if with_rewards:
                columns[REWARD] = (episode.rewards if episode.rewards is not None
                                   else np.zeros(length))
            done = np.zeros(length, dtype=bool)
            done[-1] = episode.terminated
            columns[DONE] = done
            for label, values in (episode.labels or {}).items():
                columns[LABEL_PREFIX + label] = values
            columns.update({
                "timestamp": (np.arange(length) / fps).astype(np.float32),
                "frame_index": np.arange(length, dtype=np.int64),
                "episode_index": np.full(length, index, dtype=np.int64),
                "index": np.arange(first_row, first_row + length, dtype=np.int64),
                "task_index": np.zeros(length, dtype=np.int64)})
            first_row += length
            episode_stats = {}
            for name, values in columns.items():
                dtypes[name] = str(values.dtype)
                episode_stats[name] = _stats(values, False)
                all_stats.setdefault(name, []).append(episode_stats[name])
            episode_stats.update({name: all_stats[name][-1] for name in video_info})
            file = tmp / DATA_PATH.format(episode_chunk=chunk, episode_index=index)
            file.parent.mkdir(parents=True, exist_ok=True)
            pq.write_table(pa.table({name: _arrow(v) for name, v in columns.items()}), file)
            lines.append({"episode_index": index, "tasks": [task], "length": length})
            stats_lines.append({"episode_index": index, "stats": episode_stats})
            extra_episodes.append({"final_observation": finals})
        shapes = {ACTION: layout["actions"][0],
                  **{names[k]: shape for k, (shape, _) in layout["obs"].items()},
                  **{LABEL_PREFIX + k: shape for k, (shape, _) in layout["labels"].items()}}
        features: dict[str, Any] = {}
        for name, dtype in dtypes.items():
            shape = list(shapes.get(name, ())) or [1]
            features[name] = {"dtype": dtype, "shape": shape, "names": None}
        for name, info in video_info.items():
            features[name] = {"dtype": "video", "shape": [info["video.height"],
                                                          info["video.width"], 3],
                              "names": ["height", "width", "channels"], "info": info}
        count = len(store)
        info_json = {
            "codebase_version": CODEBASE_VERSION, "robot_type": None,
            "total_episodes": count, "total_frames": first_row, "total_tasks": 1,
            "total_videos": count * len(video_info),
            "total_chunks": math.ceil(count / CHUNKS_SIZE), "chunks_size": CHUNKS_SIZE,
            "fps": fps, "splits": {"train": f"0:{count}"}, "data_path": DATA_PATH,
            "video_path": VIDEO_PATH if video_info else None, "features": features}
        extras = {
            "format": EXTRAS_FORMAT, "version": EXTRAS_VERSION, "env_args": env_args,
            "array_observations": bool(layout["array_observations"]),
            "observations": {name: key for key, name in names.items()},
            "labels": {LABEL_PREFIX + k: k for k in layout["labels"]},
            "reward": REWARD if with_rewards else None,
            "shapes": {name: list(shape) for name, shape in shapes.items()},
            "episodes": extra_episodes}
        meta = tmp / "meta"
        (meta / "info.json").write_text(json.dumps(info_json, indent=4))
        (meta / "tasks.jsonl").write_text(json.dumps({"task_index": 0, "task": task}) + "\n")
        (meta / "episodes.jsonl").write_text("".join(json.dumps(line) + "\n" for line in lines))
        (meta / "episodes_stats.jsonl").write_text(
            "".join(json.dumps(line) + "\n" for line in stats_lines))
        (meta / "stats.json").write_text(json.dumps(
            {name: _pooled(per_episode) for name, per_episode in all_stats.items()}, indent=4))
        (tmp / EXTRAS).write_text(json.dumps(extras))
    return target
