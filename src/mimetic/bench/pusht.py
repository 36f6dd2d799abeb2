"""``mimetic bench pusht``: mimetic's Push-T (pymunk 7) against gym-pusht 0.1.8 (pymunk 6)
on the same actions, and the seconds per step of each.

The scripted expert drives mimetic's environment from ``episodes`` random starts; its
actions are replayed open-loop in gym-pusht from the same starts
(``mimetic/peers/pusht_reference.py``, run by ``--reference-python``: a virtual environment
with gym-pusht, which cannot be installed beside mimetic's extras). Reported per step
``1, 10, 50, ...``: the median and 90th percentile over episodes of the distance between
the two pushers, the two blocks, their angles and coverages; the share of episodes with the
same outcome; and, separating one step from its consequences, the same distances after
**one** action from each visited state of mimetic's rollouts. Contact dynamics are chaotic,
so open-loop rollouts drift apart after the first differing contact even when every single
step agrees closely.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mimetic import peers
from mimetic.core.seeding import numpy_generator
from mimetic.reporting.runs import RunDirectory

MARKS = (1, 10, 50, 100, 200, 300)


@dataclass(frozen=True)
class PushTBenchConfig:
    """Settings of the Push-T dynamics comparison."""

    episodes: int = 20
    """Starts (drawn as the environments draw them) driven by the scripted expert."""
    steps: int = 300
    """Actions per episode (the expert may succeed earlier: its actions stop there)."""
    one_step_states: int = 500
    """Visited states each given one action in both environments."""
    reference_python: str | None = None
    """Python of a venv with gym-pusht 0.1.8 (see mimetic/peers/pusht_reference.py); None:
    this interpreter, if gym_pusht imports here."""
    seed: int = 0
    """Seeds the starts, the expert and the choice of one-step states."""
    out_root: str | None = None
    """Folder that receives the run directory."""

    def __post_init__(self) -> None:
        for name in ("episodes", "steps", "one_step_states"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name}: expected >= 1, got {getattr(self, name)}")


def _starts(count: int, generator: np.random.Generator) -> np.ndarray:
    """States drawn as both environments' reset draws them."""
    return np.stack([np.array([generator.integers(50, 450), generator.integers(50, 450),
                               generator.integers(100, 400), generator.integers(100, 400),
                               generator.uniform(-np.pi, np.pi)], dtype=np.float64)
                     for _ in range(count)])


def _ours(config: PushTBenchConfig) -> dict[str, Any]:
    from mimetic.envs.push_t import PushTEnv, PushTExpert

    generator = numpy_generator(config.seed)
    starts = _starts(config.episodes, generator)
    env = PushTEnv(max_episode_steps=config.steps)
    trajectories, coverages, actions, visited, successes = [], [], [], [], []
    seconds, count = 0.0, 0
    for index, start in enumerate(starts):
        expert = PushTExpert(seed=config.seed * 1000 + index)
        observation, _ = env.reset(options={"reset_to_state": start})
        states, covered, taken = [observation.tolist()], [], []
        success = False
        for _ in range(config.steps):
            action = expert(observation)
            visited.append((env.get_state(), action))
            began = time.perf_counter()
            observation, _, terminated, truncated, info = env.step(action)
            seconds += time.perf_counter() - began
            count += 1
            states.append(observation.tolist())
            covered.append(float(info["coverage"]))
            taken.append(action.tolist())
            success = bool(info["success"])
            if terminated or truncated:
                break
        trajectories.append(states)
        coverages.append(covered)
        actions.append(taken)
        successes.append(success)
    chosen = generator.choice(len(visited), size=min(config.one_step_states, len(visited)),
                              replace=False)
    one_states = [visited[i][0].tolist() for i in chosen]
    one_actions = [visited[i][1].tolist() for i in chosen]
    one_step, one_coverage = [], []
    for state, action in zip(one_states, one_actions, strict=True):
        env.reset(options={"reset_to_state": state})
        observation, _, _, _, info = env.step(np.asarray(action))
        one_step.append(observation.tolist())
        one_coverage.append(float(info["coverage"]))
    return {"starts": starts.tolist(), "actions": actions, "trajectories": trajectories,
            "coverage": coverages, "success": successes, "one_step_states": one_states,
            "one_step_actions": one_actions, "one_step": one_step,
            "one_step_coverage": one_coverage, "seconds_per_step": seconds / max(count, 1)}


def _reference(config: PushTBenchConfig, request: dict[str, Any]) -> dict[str, Any]:
    return peers.run(_python(config), "pusht", request={
        k: request[k] for k in ("starts", "actions", "one_step_states", "one_step_actions")})


def _python(config: PushTBenchConfig) -> str:
    return config.reference_python or sys.executable


def distances(ours: np.ndarray, theirs: np.ndarray) -> dict[str, np.ndarray]:
    """Per row of ``(N, 5)`` state observations: pusher and block distances (pixels) and
    the wrapped angle difference (degrees)."""
    angle = (ours[:, 4] - theirs[:, 4] + np.pi) % (2 * np.pi) - np.pi
    return {"agent_px": np.linalg.norm(ours[:, :2] - theirs[:, :2], axis=1),
            "block_px": np.linalg.norm(ours[:, 2:4] - theirs[:, 2:4], axis=1),
            "angle_deg": np.degrees(np.abs(angle))}


def compare(ours: dict[str, Any], theirs: dict[str, Any], threshold: float = 0.95
            ) -> dict[str, Any]:
    """Open-loop and one-step agreement of two sets of rollouts (see the module docstring)."""
    rows = []
    for mark in MARKS:
        pairs = [(np.asarray(a[mark]), np.asarray(b[mark]), ca[mark - 1], cb[mark - 1])
                 for a, b, ca, cb in zip(ours["trajectories"], theirs["trajectories"],
                                         ours["coverage"], theirs["coverage"], strict=True)
                 if len(a) > mark]
        if not pairs:
            continue
        gaps = distances(np.stack([p[0] for p in pairs]), np.stack([p[1] for p in pairs]))
        gaps["coverage"] = np.abs(np.array([p[2] - p[3] for p in pairs]))
        rows.append({"step": mark, "episodes": len(pairs), **{
            f"{name}_{stat}": float(np.percentile(values, q)) for name, values in gaps.items()
            for stat, q in (("median", 50), ("p90", 90))}})
    reference_success = [bool(max(c, default=0.0) > threshold) for c in theirs["coverage"]]
    one = distances(np.asarray(ours["one_step"]), np.asarray(theirs["one_step"]))
    one["coverage"] = np.abs(np.asarray(ours["one_step_coverage"])
                             - np.asarray(theirs["one_step_coverage"]))
    return {"open_loop": rows,
            "same_outcome": float(np.mean(np.array(ours["success"])
                                          == np.array(reference_success))),
            "success_ours": float(np.mean(ours["success"])),
            "success_reference_same_actions": float(np.mean(reference_success)),
            "one_step": {f"{name}_{stat}": float(np.percentile(values, q))
                         for name, values in one.items()
                         for stat, q in (("median", 50), ("p90", 90), ("max", 100))},
            "one_step_states": len(ours["one_step"])}


def run(config: PushTBenchConfig) -> Path:
    """Run the comparison; returns the run directory."""
    peers.require(_python(config), "pusht")  # before anything is timed or written
    run_dir = RunDirectory.create("bench-pusht", config.out_root)
    run_dir.write_config(config)
    load = os.getloadavg()
    ours = _ours(config)
    theirs = _reference(config, ours)
    summary = {**compare(ours, theirs), "seconds_per_step": {
        "mimetic": ours["seconds_per_step"], "gym-pusht": theirs["seconds_per_step"]},
        "reference_pymunk": theirs.get("pymunk"), "load_average": list(load)}
    run_dir.write_summary(summary)
    lines = ["# bench pusht: mimetic Push-T (pymunk 7) vs gym-pusht 0.1.8 (pymunk "
             f"{summary['reference_pymunk']})", "",
             f"Load average before the run: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}.", "",
             f"One action from {summary['one_step_states']} states visited by the expert: "
             "pusher / block distance (px), angle (deg), coverage difference:", "",
             "| | median | 90th percentile | max |", "|---|---|---|---|"]
    for name in ("agent_px", "block_px", "angle_deg", "coverage"):
        one = summary["one_step"]
        lines.append(f"| {name} | {one[f'{name}_median']:.3g} | {one[f'{name}_p90']:.3g} | "
                     f"{one[f'{name}_max']:.3g} |")
    lines += ["", "Open loop, the expert's actions replayed from the same starts:", "",
              "| step | episodes | block px (median / p90) | angle deg (median / p90) | "
              "coverage diff (median / p90) |", "|---|---|---|---|---|"]
    for row in summary["open_loop"]:
        lines.append(f"| {row['step']} | {row['episodes']} | {row['block_px_median']:.3g} / "
                     f"{row['block_px_p90']:.3g} | {row['angle_deg_median']:.3g} / "
                     f"{row['angle_deg_p90']:.3g} | {row['coverage_median']:.3g} / "
                     f"{row['coverage_p90']:.3g} |")
    seconds = summary["seconds_per_step"]
    lines += ["", f"Success of the expert's actions: mimetic {summary['success_ours']:.2f}, "
              f"gym-pusht {summary['success_reference_same_actions']:.2f}; same outcome in "
              f"{summary['same_outcome']:.0%} of episodes.",
              f"Seconds per step: mimetic {seconds['mimetic'] * 1e3:.2f} ms, gym-pusht "
              f"{seconds['gym-pusht'] * 1e3:.2f} ms."]
    run_dir.write_markdown("\n".join(lines) + "\n")
    print("\n".join(lines))
    run_dir.close()
    return run_dir.path
