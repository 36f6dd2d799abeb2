"""`mimetic bench diffusion` times chunks and training for each U-Net size (and runs the
LeRobot reference script when given its venv); `mimetic bench pusht` compares rollouts of
two Push-T implementations (tested here against itself and against a perturbed copy)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from mimetic.bench import pusht
from mimetic.bench.diffusion import DiffusionBenchConfig
from mimetic.bench.diffusion import run as run_diffusion
from mimetic.peers import PeerUnavailable


def test_bench_diffusion_reports_every_sampler_for_every_size(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    config = DiffusionBenchConfig(sizes=((8, 16),), step_embedding=8, repeats=2,
                                  train_batch=4, fast_steps=3, out_root=str(tmp_path))
    summary = json.loads((run_diffusion(config) / "summary.json").read_text())
    (row,) = summary["mimetic"]
    assert row["down_dims"] == [8, 16] and row["parameters"] > 0
    for name in ("forward_ms", "ddpm100_ms", "ddim10_ms", "dpm_solver_ms",
                 "train_samples_per_second"):
        assert row[name] > 0
    assert summary["lerobot"] is None
    out = capsys.readouterr().out
    assert "load average" in out and "No reference run" in out
    with pytest.raises(PeerUnavailable, match="no such interpreter"):
        run_diffusion(DiffusionBenchConfig(sizes=((8, 16),), reference_python="/nope/python",
                                           out_root=str(tmp_path)))
    with pytest.raises(ValueError, match="sizes"):
        DiffusionBenchConfig(sizes=((4,),))


def test_pusht_comparison_is_zero_against_itself_and_sees_a_difference() -> None:
    config = pusht.PushTBenchConfig(episodes=2, steps=30, one_step_states=20)
    ours = pusht._ours(config)
    same = pusht.compare(ours, ours)
    assert same["same_outcome"] == 1.0
    assert all(value == 0.0 for value in same["one_step"].values())
    assert all(row["block_px_p90"] == 0.0 for row in same["open_loop"])
    shifted = json.loads(json.dumps(ours))
    for states in shifted["trajectories"]:
        for state in states[1:]:
            state[2] += 3.0  # the block 3 px further right after every action
    for state in shifted["one_step"]:
        state[4] += np.radians(2.0)
    other = pusht.compare(ours, shifted)
    assert other["open_loop"][0]["block_px_median"] == pytest.approx(3.0)
    assert other["one_step"]["angle_deg_median"] == pytest.approx(2.0)


def test_pusht_bench_names_a_missing_reference(tmp_path: Path) -> None:
    config = pusht.PushTBenchConfig(episodes=1, steps=5, one_step_states=2,
                                    reference_python=sys.executable, out_root=str(tmp_path))
    with pytest.raises(PeerUnavailable, match=r"cannot import gym_pusht"):
        pusht.run(config)
