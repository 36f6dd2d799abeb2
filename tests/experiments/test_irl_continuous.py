"""``mimetic run irl-continuous`` on a tiny budget: every output is written and the summary
holds finite figures for every method."""

from __future__ import annotations

import json
import math
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from mimetic.experiments.irl_continuous import IrlContinuousStudyConfig, _binned_curve, run
from mimetic.irl.gcl import GCLConfig
from mimetic.irl.ppo import PPOConfig
from mimetic.reporting.study import RunOptions


def test_tiny_run_writes_everything(tmp_path: Path) -> None:
    config = IrlContinuousStudyConfig(tasks=("cost-map",), gcl=GCLConfig(lcr=0.01, mono=0.01),
                                 run=RunOptions(quick=True, out_root=str(tmp_path),
                                                progress=False))
    folder = run(config)
    summary = json.loads((folder / "summary.json").read_text())
    task = summary["tasks"]["cost-map"]
    assert set(task["methods"]) == {"ppo-true", "bc", "gcl", "gail", "airl"}
    assert task["expert"]["success"] == 1.0
    for method, row in task["methods"].items():
        assert math.isfinite(row["return"]["mean"]), method
        assert row["return"]["low"] <= row["return"]["mean"] <= row["return"]["high"]
        if method in ("gcl", "gail", "airl"):
            assert math.isfinite(row["reoptimised_return"]["mean"])
            assert -1.0 <= row["correlation"]["mean"] <= 1.0
            assert -1.0 <= row["map_correlation"]["mean"] <= 1.0
            assert row["env_steps"] == 3840
    assert any("re-optimised minus the expert" in s for s in task["sentences"])
    assert any("minus PPO on the true reward" in s for s in task["sentences"])
    # one training seed: the interval is the point, and no significance is claimed; the
    # task's comparisons form one Holm family (3 x 2 re-optimised + 6 method pairs)
    assert all("no significance claimed from fewer than 3 seeds" in s
               for s in task["sentences"])
    assert [c["family"] for c in task["comparisons"]] == [12] * 12
    assert not any(c["significant"] for c in task["comparisons"])
    for name in ("return-vs-steps", "reoptimised-vs-steps", "learned-vs-true-reward"):
        assert (folder / "plots" / f"cost-map-{name}.png").stat().st_size > 1000
    assert {p.name for p in (folder / "videos").iterdir()} >= {"cost-map-gcl.mp4",
                                                               "cost-map-expert.mp4"}
    assert "| GCL |" in (folder / "summary.md").read_text()
    import csv  # every learner's rounds in the metrics; GCL's with its effective sample size

    with open(folder / "metrics.csv") as handle:
        rows = [r for r in csv.DictReader(handle) if r["series"].endswith("/rounds")]
    gcl = [r for r in rows if r["series"] == "cost-map/gcl/seed-0/rounds"]
    assert gcl and {r["series"].split("/")[1] for r in rows} == {"gcl", "gail", "airl"}
    sizes = [float(r["effective_sample_size"]) for r in gcl if r["effective_sample_size"]]
    assert sizes and all(0 < v <= 1 for v in sizes)
    whole = [float(r["trajectory_effective_sample_size"]) for r in gcl
             if r["trajectory_effective_sample_size"]]
    assert whole and all(0 < v <= 1 for v in whole)
    # every policy scored on the validation episodes too: what a sweep chooses on
    assert set(summary["validation"]["cost-map"]) == {
        "ppo-true", "bc", "gcl", "gail", "airl", "gcl-reoptimised", "gail-reoptimised",
        "airl-reoptimised"}
    assert all(math.isfinite(v) for v in summary["validation"]["cost-map"].values())
    assert math.isfinite(task["methods"]["gcl"]["validation_return"]["mean"])


def test_workers_do_not_change_the_figures(tmp_path: Path) -> None:
    tiny = {"tasks": ("cost-map",), "methods": ("bc", "airl"), "training_seeds": 2,
            "demonstrations": 2, "episodes": 3, "steps": 480, "reoptimise_steps": 240,
            "bc_steps": 5, "videos": False, "true_reward_reference": False,
            "ppo": PPOConfig(n_envs=2, n_steps=120)}
    figures = []
    for workers in (1, 2):
        folder = run(IrlContinuousStudyConfig(**tiny, run=RunOptions(  # type: ignore[arg-type]
            workers=workers, out_root=str(tmp_path / str(workers)), progress=False)))
        summary = json.loads((folder / "summary.json").read_text())
        figures.append({m: r["return"] for m, r in summary["tasks"]["cost-map"]["methods"]
                        .items()})
    assert figures[0] == figures[1]
    # a resumed run computes only the training seed whose cell is missing, to the same
    # figures
    (folder / "summary.json").unlink()
    (folder / "cells" / "cost-map" / "seed-1.pkl").unlink()
    config = IrlContinuousStudyConfig(**tiny, run=RunOptions(  # type: ignore[arg-type]
        workers=1, resume=str(folder), progress=False))
    assert run(config) == folder
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["cells"] == {"loaded": 1, "computed": 1}
    assert {m: r["return"] for m, r in summary["tasks"]["cost-map"]["methods"].items()
            } == figures[1]


def test_binned_curve_means_over_seeds() -> None:
    curves = [[(10, 1.0), (20, 3.0)], [(10, 3.0), (20, 5.0)]]
    xs, means, lows, highs = _binned_curve(curves, bins=2)
    assert xs == [10.0, 20.0] and means == [2.0, 4.0]
    assert lows[0] < 2.0 < highs[0]


def test_config_errors() -> None:
    with pytest.raises(ValueError, match="tasks"):
        IrlContinuousStudyConfig(tasks=("hopper",))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="reference_python"):
        IrlContinuousStudyConfig(reference_python="/no/such/python")
    with pytest.raises(ValueError, match="episodes"):
        IrlContinuousStudyConfig(episodes=0)


def _fake_peer(tmp_path: Path) -> Path:
    """An executable standing in for imitation's venv: keeps the payload and the
    demonstrations it was given, answers with one return per test seed."""
    fake = tmp_path / "python"
    fake.write_text(f"""#!{sys.executable}
import json, pathlib, shutil, sys
if sys.argv[1:2] == ["-c"]:  # mimetic.peers asks which modules are missing: none
    sys.exit(0)
payload = json.loads(sys.stdin.read())
folder = pathlib.Path({str(tmp_path)!r})
(folder / "payload.json").write_text(json.dumps(payload))
shutil.copy(payload["demonstrations"], folder / "demos.npz")
print(json.dumps({{"returns": [1.0] * len(payload["eval_seeds"]), "wall_seconds": 1.0,
                   "cpu_seconds": 1.0, "env_steps": payload["total_timesteps"]}}))
""")
    fake.chmod(0o755)
    return fake


def test_double_pendulum_run_and_what_the_peer_is_told(tmp_path: Path) -> None:
    config = IrlContinuousStudyConfig(
        tasks=("double-pendulum",), methods=("bc", "gail"), training_seeds=1,
        demonstrations=2, episodes=2, steps=480, reoptimise_steps=240, bc_steps=5,
        videos=False, true_reward_reference=False,
        ppo=PPOConfig(n_envs=2, n_steps=120), reference_python=str(_fake_peer(tmp_path)),
        absorbing=True, run=RunOptions(out_root=str(tmp_path / "runs"), progress=False))
    folder = run(config)
    task = json.loads((folder / "summary.json").read_text())["tasks"]["double-pendulum"]
    assert task["expert"]["success"] == 1.0 and task["expert"]["return"][0] > 9300
    assert set(task["methods"]) == {"bc", "gail", "imitation-gail", "imitation-airl"}
    assert task["absorbing"] is True
    assert task["methods"]["gail"]["success"]["mean"] < 1.0  # 480 steps cannot balance
    payload = json.loads((tmp_path / "payload.json").read_text())
    assert payload["env"]["id"] == "InvertedDoublePendulum-v4"
    assert payload["allow_variable_horizon"] is True
    assert payload["max_episode_steps"] == 1000
    demos = np.load(tmp_path / "demos.npz")
    assert demos["obs"].shape == (2000, 11) and int(demos["dones"].sum()) == 2


def test_learners_train_in_an_absorbing_state_only_where_episodes_end_early() -> None:
    from mimetic.envs.irl_tasks import AbsorbAfterTermination, continuous_irl_task
    from mimetic.experiments.irl_continuous import _training_make

    pendulum = continuous_irl_task("double-pendulum", 30)
    cost_map = continuous_irl_task("cost-map")
    on, off = IrlContinuousStudyConfig(), IrlContinuousStudyConfig(absorbing=False)
    assert on.absorbing  # the default: falling is judged by the learned reward
    env = _training_make(on, pendulum)()
    assert isinstance(env, AbsorbAfterTermination) and env.horizon == 30
    env.close()
    assert _training_make(off, pendulum) is pendulum.make
    assert _training_make(on, cost_map) is cost_map.make


def test_quick_shrinks_the_run_once() -> None:
    quick = IrlContinuousStudyConfig(run=RunOptions(quick=True)).effective()
    assert quick.training_seeds == 1 and quick.episodes == 5 and quick.steps == 3840
    assert quick.run.quick and quick.effective() == quick


def test_absorbing_is_on_by_default_and_no_absorbing_turns_it_off() -> None:
    from mimetic.cli import parse_command

    default, code = parse_command("run", "irl-continuous", [])
    assert code == 0 and default.absorbing  # type: ignore[union-attr]
    config, code = parse_command("run", "irl-continuous", ["--no-absorbing"])
    assert code == 0 and not config.absorbing  # type: ignore[union-attr]


def test_gcl_pays_for_actions_only_where_the_true_reward_does() -> None:
    from mimetic.envs.irl_tasks import cost_map_task
    from mimetic.experiments.irl_continuous import _learner

    plain = cost_map_task()
    charged = replace(plain, control_cost=True)
    config = IrlContinuousStudyConfig(gcl=GCLConfig(action_weight=0.3))
    assert GCLConfig().action_weight > 0 and GCLConfig().lcr > 0 and GCLConfig().mono > 0
    assert _learner(config, charged, "gcl", 10, 0).gcl.action_weight == 0.3
    assert _learner(config, plain, "gcl", 10, 0).gcl.action_weight == 0.0
    everywhere = replace(config, gcl_action_cost="all-tasks")
    assert _learner(everywhere, plain, "gcl", 10, 0).gcl.action_weight == 0.3


def test_validation_seeds_are_their_own_and_leave_the_test_seeds_alone() -> None:
    from mimetic.core.seeding import env_seeds, stream
    from mimetic.experiments.irl_continuous import split_seeds

    test, validation = split_seeds(stream(0, 0), 50, 20)
    assert test == env_seeds(stream(0, 0, 0), 50)  # as before validation existed
    assert len(validation) == 20 and not set(test) & set(validation)
