"""`torchrun -m mimetic train bc` on 2 CPU processes (gloo): the same weights as one process
with the whole batch, and a killed run resumes to the uninterrupted run's weights."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

from mimetic.cli import main
from mimetic.core.types import Trajectory
from mimetic.data.store import DemonstrationStore
from mimetic.policies.checkpoint import read_checkpoint

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    rng = np.random.default_rng(0)
    episodes = []
    for _ in range(12):
        states = rng.normal(size=(31, 4))
        episodes.append(Trajectory(observations={"proprio": states},
                                   actions=np.tanh(states[:30, :2] - states[:30, 2:])))
    path = tmp_path_factory.mktemp("distributed") / "demos.hdf5"
    DemonstrationStore.create(path, "synthetic").append(episodes)
    return path


def _arguments(store: Path, out: Path, steps: int, *extra: str) -> list[str]:
    return ["train", "bc", "--data", str(store), "--trainer.steps", str(steps),
            "--trainer.batch-size", "32", "--trainer.device", "cpu",
            "--policy.hidden", "32", "32", "--policy.features", "32",
            "--trainer.log-every", "10", "--no-progress", "--out-root", str(out), *extra]


def _torchrun(arguments: list[str], processes: int = 2, wait: bool = True
              ) -> subprocess.Popen[str]:
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone",
               f"--nproc_per_node={processes}", "-m", "mimetic", *arguments]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, start_new_session=True,
                               env={**os.environ, "OMP_NUM_THREADS": "1"})
    if wait:
        _, stderr = process.communicate(timeout=300)
        assert process.returncode == 0, stderr[-3000:]
    return process


def _descendants(pid: int) -> list[int]:
    """Every process below ``pid`` (torchrun starts its ranks in sessions of their own)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parent = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(parent, []).append(int(entry.name))
    found, queue = [], [pid]
    while queue:
        for child in children.get(queue.pop(), []):
            found.append(child)
            queue.append(child)
    return found


def _kill_all(process: subprocess.Popen[str]) -> None:
    """SIGKILL torchrun and both ranks at once, as a lost machine would."""
    for pid in [*_descendants(process.pid), process.pid]:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _weights(run_root: Path, name: str = "final") -> dict[str, torch.Tensor]:
    (path,) = run_root.glob(f"*/checkpoints/{name}.safetensors")
    _, tensors = read_checkpoint(path)
    return {k: v for k, v in tensors.items() if k.startswith("model/")}


def test_two_processes_with_half_batches_give_the_single_process_weights(
        store: Path, tmp_path: Path) -> None:
    _torchrun(_arguments(store, tmp_path / "two", 40))
    assert main(_arguments(store, tmp_path / "one", 40)) == 0
    two, one = _weights(tmp_path / "two"), _weights(tmp_path / "one")
    assert two.keys() == one.keys()
    for name in one:
        torch.testing.assert_close(two[name], one[name], rtol=1e-4, atol=1e-5, msg=name)
    (summary,) = (tmp_path / "two").glob("*/summary.json")
    assert '"world_size": 2' in summary.read_text() and '"backend": "gloo"' in \
        summary.read_text()
    assert len(list((tmp_path / "two").iterdir())) == 1  # only rank 0 wrote a run directory


def test_a_killed_two_process_run_resumes_to_the_uninterrupted_weights(
        store: Path, tmp_path: Path) -> None:
    steps, every = 3000, 500
    cadence = ("--trainer.checkpoint-every", str(every))
    _torchrun(_arguments(store, tmp_path / "straight", steps, *cadence))
    victim = _torchrun(_arguments(store, tmp_path / "killed", steps, *cadence), wait=False)
    deadline = time.monotonic() + 240
    checkpoint = None
    while time.monotonic() < deadline and victim.poll() is None:
        found = sorted((tmp_path / "killed").glob("*/checkpoints/step_*.safetensors"))
        if found:
            checkpoint = found[0]
            break
        time.sleep(0.02)
    _kill_all(victim)  # torchrun and both ranks, mid-run
    victim.communicate(timeout=60)
    time.sleep(0.5)
    assert checkpoint is not None, "the run ended before its first checkpoint"
    assert not list((tmp_path / "killed").glob("*/checkpoints/final.safetensors")), \
        "the run finished before it was killed; the test proves nothing"
    metadata, _ = read_checkpoint(checkpoint)
    assert metadata["world_size"] == "2" and int(metadata["step"]) == every
    (metrics,) = (tmp_path / "killed").glob("*/metrics.csv")  # kept up to the checkpoint
    assert f"bc,{every - 10}," in metrics.read_text()
    _torchrun(_arguments(store, tmp_path / "resumed", steps, *cadence,
                         "--resume", str(checkpoint)))
    straight, resumed = _weights(tmp_path / "straight"), _weights(tmp_path / "resumed")
    for name in straight:
        torch.testing.assert_close(resumed[name], straight[name], rtol=0, atol=0, msg=name)


def _worker(torchrun: int, rank: int) -> int | None:
    """The pid of torchrun's worker of ``rank`` (its environment says RANK=rank), if any."""
    for pid in _descendants(torchrun):
        try:
            environment = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
        except OSError:
            continue
        if f"RANK={rank}".encode() in environment:
            return pid
    return None


def _all_tensors(run: Path) -> dict[str, torch.Tensor]:
    _, tensors = read_checkpoint(run / "checkpoints" / "final.safetensors")
    return tensors


def test_a_killed_rank_is_restarted_by_torchrun_and_resumes_to_the_uninterrupted_weights(
        store: Path, tmp_path: Path) -> None:
    steps, every = 200, 5

    common = _arguments(store, tmp_path, steps)
    common = common[:common.index("--out-root")]  # a fixed --run-dir instead

    def launch(run: Path, restarts: int) -> subprocess.Popen[str]:
        command = [sys.executable, "-m", "torch.distributed.run", "--standalone",
                   "--nproc_per_node=2", f"--max-restarts={restarts}",
                   "--monitor-interval=0.1", "-m", "mimetic", *common,
                   "--trainer.checkpoint-every", str(every), "--trainer.keep-last", "2",
                   "--run-dir", str(run), "--resume", "auto"]
        return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, start_new_session=True,
                                env={**os.environ, "OMP_NUM_THREADS": "1"})

    began = time.monotonic()
    straight = launch(tmp_path / "straight", 0)
    _, err = straight.communicate(timeout=120)
    assert straight.returncode == 0, err[-3000:]
    straight_seconds = time.monotonic() - began

    began = time.monotonic()
    run = tmp_path / "restarted"
    job = launch(run, 1)
    victim, seen = None, None
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and job.poll() is None:
            found = sorted((run / "checkpoints").glob("step_*.safetensors"))
            if found and int(found[-1].stem.split("_")[1]) >= steps // 4:
                seen = found[-1].name
                victim = _worker(job.pid, 0)  # the writer, mid-run
                if victim is not None:
                    os.kill(victim, signal.SIGKILL)
                    break
            time.sleep(0.005)
        _, err = job.communicate(timeout=120)
    finally:
        _kill_all(job)
    seconds = time.monotonic() - began
    assert victim is not None, f"no rank was killed (the run ended first?): {err[-3000:]}"
    assert job.returncode == 0, err[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    print(f"straight {straight_seconds:.1f} s; killed after {seen}, restarted run "
          f"{seconds:.1f} s, resumed at step {summary['resumed_step']}")
    assert "status" not in summary  # the first attempt's failure is not what is recorded
    assert summary["resumed_step"] is not None and 0 < summary["resumed_step"] < steps
    # two attempts: the first started from scratch, torchrun's restart resumed
    assert err.count("mimetic: no checkpoint to resume") == 1
    assert err.count(f"mimetic: resuming from {run / 'checkpoints' / 'step_'}") == 1
    assert (run / "metrics.csv").read_text() == (tmp_path / "straight" / "metrics.csv"
                                                 ).read_text()
    assert len(list((run / "checkpoints").glob("step_*.safetensors"))) <= 2  # keep_last
    restarted, reference = _all_tensors(run), _all_tensors(tmp_path / "straight")
    assert restarted.keys() == reference.keys()
    unequal = [name for name in reference if not torch.equal(restarted[name], reference[name])]
    assert not unequal, f"tensors differ after the restart: {unequal}"
