"""``mimetic bench store``: what an append to a large camera store costs, and whether
concurrent writers all land.

A store of about ``size_gb`` of camera episodes (random uint8 frames, which gzip cannot
shrink, so the file is as large as its frames) is built in a temporary folder; then
``appends`` single-episode appends are timed two ways:

* ``in place``: no reader has the file open, so the append writes in place and journals the
  pages it overwrites (:mod:`mimetic.core.journal`): its cost is the new episode's;
* ``copy``: a reader holds the file open, so the append writes a copy of the whole file and
  renames it over the original (what every append did up to mimetic 0.6.1): its cost grows
  with the file.

The two kinds alternate, so both meet the same state of the disk's write-back cache (an
append by copy must also flush the whole copy to disk). Then ``writers`` processes each
append ``writer_appends`` episodes one at a time to one small store (a fresh one), and the
bench counts the episodes that landed and runs :func:`mimetic.data.store.check_store`.
Wall and CPU seconds, and the machine's load average beside them (this machine is shared).
``summary.json``: ``{"in_place": {...}, "copy": {...}, "speedup": x, "concurrent": {...}}``.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mimetic.core.configs import check_ranges
from mimetic.core.seeding import numpy_generator, stream
from mimetic.core.types import Trajectory
from mimetic.data.store import DemonstrationStore, check_store, reading
from mimetic.reporting.runs import RunDirectory
from mimetic.reporting.tables import markdown_table


@dataclass(frozen=True)
class StoreBenchConfig:
    """Settings of the store benchmark."""

    size_gb: float = 1.0
    """Size of the camera store the appends are timed on (GB)."""
    steps: int = 100
    """Steps per episode."""
    image: int = 128
    """Side of the square RGB frames (pixels)."""
    appends: int = 5
    """Single-episode appends timed each way."""
    writers: int = 4
    """Processes appending to one store at once."""
    writer_appends: int = 10
    """Single-episode appends by each of them."""
    folder: str | None = None
    """Where the stores are built (default: a temporary folder, removed afterwards)."""
    seed: int = 0
    """Seed of the random frames."""
    out_root: str | None = None
    """Folder that receives the run directory."""

    def __post_init__(self) -> None:
        check_ranges(self, counts=("steps", "image", "appends", "writers", "writer_appends"),
                     positive=("size_gb",))


def camera_episode(generator: np.random.Generator, steps: int, image: int) -> Trajectory:
    """An episode of random RGB frames, an 8-D state and 4-D actions."""
    frames = generator.integers(0, 256, (steps + 1, image, image, 3), dtype=np.uint8)
    return Trajectory(observations={"agentview_image": frames,
                                    "state": generator.normal(size=(steps + 1, 8))},
                      actions=generator.normal(size=(steps, 4)))


def _append_seconds(store: DemonstrationStore, episode: Trajectory, copy: bool
                    ) -> tuple[float, float]:
    """Wall and CPU seconds of one append, in place or (a reader open) by copy."""
    with reading(store.path) if copy else contextlib.nullcontext():
        wall, cpu = time.perf_counter(), time.process_time()
        store.append([episode])
        return time.perf_counter() - wall, time.process_time() - cpu


def _figures(times: list[tuple[float, float]], megabytes: float) -> dict[str, float]:
    walls = [wall for wall, _ in times]
    median = statistics.median(walls)
    return {"median_seconds": median, "min_seconds": min(walls),
            "max_seconds": max(walls),
            "median_cpu_seconds": statistics.median(cpu for _, cpu in times),
            "episode_megabytes": megabytes, "megabytes_per_second": megabytes / median}


def _writer(path: str, index: int, appends: int, seed: int) -> None:
    generator = numpy_generator(stream(seed, 1, index))
    store = DemonstrationStore(path)
    for _ in range(appends):
        store.append([Trajectory(observations=generator.normal(size=(6, 3)),
                                 actions=generator.normal(size=(5, 2)))])


def concurrent_appends(path: Path, writers: int, appends: int, seed: int) -> dict[str, Any]:
    """``writers`` processes each appending ``appends`` episodes to a new store at ``path``:
    how many landed, whether the file checks, and the wall seconds."""
    DemonstrationStore.create(path, "bench", overwrite=True)
    context = multiprocessing.get_context("spawn")
    processes = [context.Process(target=_writer, args=(str(path), i, appends, seed))
                 for i in range(writers)]
    began = time.perf_counter()
    for process in processes:
        process.start()
    for process in processes:
        process.join()
    wall = time.perf_counter() - began
    failed = [p.exitcode for p in processes if p.exitcode != 0]
    store = DemonstrationStore(path)
    return {"writers": writers, "appends_each": appends, "expected": writers * appends,
            "landed": len(store), "problems": check_store(path), "failed_writers": failed,
            "seconds": wall}


def run(config: StoreBenchConfig) -> Path:
    run_dir = RunDirectory.create("bench-store", config.out_root)
    run_dir.write_config(config)
    generator = numpy_generator(stream(config.seed, 0))
    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(dir=config.folder) as folder:
        path = Path(folder) / "camera.hdf5"
        store = DemonstrationStore.create(path, "bench")
        episode = camera_episode(generator, config.steps, config.image)
        per_episode = episode.observations["agentview_image"].nbytes
        count = max(1, round(config.size_gb * 1e9 / per_episode))
        began = time.perf_counter()
        for start in range(0, count, 20):
            store.append([camera_episode(generator, config.steps, config.image)
                          for _ in range(min(20, count - start))])
        built = time.perf_counter() - began
        size = path.stat().st_size / 1e9
        print(f"built {count} episodes, {size:.2f} GB, in {built:.0f} s")
        times: dict[bool, list[tuple[float, float]]] = {False: [], True: []}
        for _ in range(config.appends):  # alternated, so both see the same disk state
            for copy_path in (False, True):
                times[copy_path].append(_append_seconds(store, episode, copy_path))
        in_place = _figures(times[False], per_episode / 1e6)
        copy = _figures(times[True], per_episode / 1e6)
        concurrent = concurrent_appends(Path(folder) / "shared.hdf5", config.writers,
                                        config.writer_appends, config.seed)
        sound = check_store(path, quick=True) == []
    load_after = os.getloadavg()
    speedup = copy["median_seconds"] / in_place["median_seconds"]
    summary = {"episodes": count, "file_gb": size, "build_seconds": built,
               "in_place": in_place, "copy": copy, "speedup": speedup,
               "store_checks": sound, "concurrent": concurrent,
               "load_average_before": list(load_before),
               "load_average_after": list(load_after)}
    run_dir.write_summary(summary)
    rows = [[name, f"{r['median_seconds']:.3f}", f"{r['min_seconds']:.3f}",
             f"{r['max_seconds']:.3f}", f"{r['median_cpu_seconds']:.3f}",
             f"{r['megabytes_per_second']:.0f}"]
            for name, r in (("in place (journaled)", in_place),
                            ("copy and rename (a reader open)", copy))]
    text = "\n".join([
        "# bench store", "",
        f"{count} episodes of {config.steps} steps of {config.image}x{config.image} RGB "
        f"frames: a {size:.2f} GB store. One-episode appends ({per_episode / 1e6:.1f} MB "
        f"of frames), {config.appends} each way, alternated; load average "
        f"{load_before[0]:.2f} before, {load_after[0]:.2f} after (2 cores).", "",
        *markdown_table(["append", "median s", "min s", "max s", "CPU s", "MB/s"], rows), "",
        f"In place is {speedup:.1f}x faster. {concurrent['writers']} writers x "
        f"{concurrent['appends_each']} appends to one store: {concurrent['landed']} of "
        f"{concurrent['expected']} episodes landed in {concurrent['seconds']:.1f} s; "
        f"check_store: {'sound' if not concurrent['problems'] else concurrent['problems']}.",
    ])
    run_dir.write_markdown(text + "\n")
    print(text)
    run_dir.close()
    return run_dir.path
