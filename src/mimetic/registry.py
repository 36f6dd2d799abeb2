"""The one flat registry, used only at the edges (the CLI and checkpoint loading): name ->
entry points by string.

Library users import classes and functions directly; nothing here is imported eagerly.
An entry's ``config`` is ``"module:factory"`` returning the default config instance, and
``run`` is ``"module:function"`` taking that config and returning the run directory path.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

from mimetic.policies.table import POLICIES as POLICIES  # shown here; lives there


@dataclass(frozen=True)
class Entry:
    """A registered experiment, training job or benchmark."""

    config: str
    """'module:callable' returning the default config dataclass instance."""
    run: str
    """'module:callable' taking the config; returns the run directory."""
    summary: str
    """One line for `--list`."""

    def load_config(self) -> Any:
        return load_entry(self.config)()

    def load_run(self) -> Any:
        return load_entry(self.run)


def load_entry(target: str) -> Any:
    """The object a ``'module:name'`` string names (imported on demand)."""
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


_GRID = "mimetic.experiments.irl_gridworld"
_TABULAR = "mimetic.irl.tabular_jobs"

EXPERIMENTS: dict[str, Entry] = {
    "quickstart": Entry(f"{_GRID}:quickstart_config", f"{_GRID}:run_quickstart",
                        "A one-minute tour: both IRL methods on an 8x8 gridworld."),
    "irl-gridworld": Entry(f"{_GRID}:IrlGridworldStudyConfig", f"{_GRID}:run",
                           "Apprenticeship learning and MaxEnt IRL on an N x N gridworld, "
                           "value difference vs number of demonstrations."),
    "compounding-errors": Entry(
        "mimetic.experiments.compounding_errors:CompoundingErrorsStudyConfig",
        "mimetic.experiments.compounding_errors:run",
        "BC vs DAgger regret against the horizon at a fixed label budget, with epsilon, u "
        "and the T^2 / u T epsilon bounds of Ross & Bagnell 2010 and Ross et al. 2011: lane "
        "keeping on the narrow road where BC compounds (--regime windy: where it does not), "
        "a ridge-linear learner that slips, its learned gains, a sweep of the "
        "demonstrations' start spread; 10 seeds x 200 paired episodes, a few minutes "
        "(--env reacher or carracing)."),
    "interactive-imitation": Entry(
        "mimetic.experiments.interactive_imitation:InteractiveImitationStudyConfig",
        "mimetic.experiments.interactive_imitation:run",
        "BC, DAgger and the gated variants (HG-DAgger, EnsembleDAgger, ThriftyDAgger, "
        "SafeDAgger) with a scripted person as the expert: regret against expert labels and "
        "attention, interventions and failures during training, on the narrow road (10 seeds "
        "x 100 paired episodes) or CarRacing from state features; --expert keyboard: a "
        "person takes over by holding space."),
    "dmp-lasa": Entry("mimetic.experiments.dmp_lasa:DmpLasaStudyConfig",
                      "mimetic.experiments.dmp_lasa:run",
                      "DMPs on the 30 LASA handwriting shapes: reproduction error and a "
                      "gallery (needs the 'lasa' extra; 'mujoco' too unless --no-arm)."),
    "dagger-carracing": Entry(
        "mimetic.experiments.dagger_carracing:DaggerCarRacingStudyConfig",
        "mimetic.experiments.dagger_carracing:run",
        "BC vs DAgger on CarRacing-v3 with a privileged teacher checked first, the learner "
        "from state features (--observation dashboard or pixels: from the frame, hours): "
        "return and success vs labels over 5 seeds x 50 paired tracks, DAgger's learner "
        "chosen on validation tracks, per-round epsilon on its own states, on-road label "
        "share and label predictability, videos (needs the 'box2d' extra; about 20 "
        "minutes; --quick for a smoke run)."),
    "diffusion-multimodal": Entry(
        "mimetic.experiments.diffusion_multimodal:DiffusionMultimodalStudyConfig",
        "mimetic.experiments.diffusion_multimodal:run",
        "BC (MSE, GMM) vs Diffusion Policy (DDPM, DDIM, DPM-Solver++) where demonstrators "
        "succeed two ways: a point mass past an obstacle and Push-T (extra 'pusht'): "
        "success, coverage, mode coverage, sampled chunks, videos; 3 seeds x 50 paired "
        "episodes (point mass 12 minutes, Push-T about an hour on 2 cores, most of it training; "
        "--quick)."),
    "hydra-robosuite": Entry(
        "mimetic.experiments.hydra_robosuite:HydraRobosuiteStudyConfig",
        "mimetic.experiments.hydra_robosuite:run",
        "Relabelled BC-GMM and BC-RNN vs HYDRA (with and without history, executed by "
        "tracking or servoing) on robosuite Lift and PickPlaceCan from noisy minimum-jerk "
        "demonstrators: success vs demonstrations, paired statistics, training budgets, "
        "mode sequences, videos (extra 'robosuite'; resumable; --quick; the full grid: "
        "scripts/hydra-full-grid.sh)."),
    "bc-metaworld": Entry(
        "mimetic.experiments.bc_metaworld:BcMetaWorldStudyConfig",
        "mimetic.experiments.bc_metaworld:run",
        "BC from Meta-World's scripted experts, from state and from two cameras + "
        "proprioception: success rates, videos (needs the 'metaworld' extra)."),
    "routes": Entry(
        "mimetic.experiments.routes:RoutesStudyConfig", "mimetic.experiments.routes:run",
        "Ziebart et al. 2008's driver route table on the Coquimbo road network: Time-based, "
        "Max Margin, Action, Action (Cost) and MaxEnt, fitted per driver style and pooled, "
        "with oracle ceilings; weights and maps."),
    "routes-panel": Entry(
        "mimetic.experiments.routes:RoutesPanelStudyConfig", "mimetic.experiments.routes:run_panel",
        "The route models when drivers take perturbed shortest paths or MaxEnt-drawn "
        "routes, with one style or a mixture, beside each cell's oracle (a synthetic city by "
        "default)."),
    "irl-objectworld": Entry(
        "mimetic.experiments.irl_objectworld:IrlObjectWorldStudyConfig",
        "mimetic.experiments.irl_objectworld:run",
        "Linear MaxEnt, deep MaxEnt (Wulfmeier et al. 2015) and apprenticeship learning on "
        "ObjectWorld: expected value difference vs number of demonstrations over seeds."),
    "irl-continuous": Entry(
        "mimetic.experiments.irl_continuous:IrlContinuousStudyConfig",
        "mimetic.experiments.irl_continuous:run",
        "Guided Cost Learning, GAIL, AIRL and BC on continuous control (a point mass with a "
        "hidden cost map, Reacher-v5, ...): learner return, a fresh policy re-optimised on "
        "the learned reward, learned-vs-true cost correlation, over seeds (--quick)."),
}

RECORDERS: dict[str, Entry] = {
    "robosuite": Entry(
        "mimetic.collection.robosuite_demos:RobosuiteDemosConfig",
        "mimetic.collection.robosuite_demos:record",
        "Record HYDRA's (s, a, w, m) demonstrations of a robosuite task into a store: the "
        "scripted noisy demonstrator, or you at the keyboard with a key that toggles the mode "
        "(extra 'robosuite')."),
}
"""Recorders ``mimetic record`` runs: they write demonstrations into a store, not a study."""

_CHECK = "mimetic.evaluation.expert_check"
EXPERTS: dict[str, Entry] = {
    "lane-keeping": Entry(f"{_CHECK}:lane_keeping_check", f"{_CHECK}:run",
                          "The stabilising lane keeper (mimetic.envs.lane_keeping)."),
    "reacher": Entry(f"{_CHECK}:reacher_check", f"{_CHECK}:run",
                     "Reacher-v5's IK + PD expert (needs the 'mujoco' extra)."),
    "carracing": Entry(f"{_CHECK}:carracing_check", f"{_CHECK}:run",
                       "CarRacing-v3's pursuit expert (needs the 'box2d' extra)."),
}
"""Experts ``mimetic check-expert`` measures: return, recovery from perturbations, and how
predictable their labels are from what a learner sees."""

_STORE_JOB = "mimetic.algorithms.store_job:run"  # every neural policy's store job
_EXPLICIT_TRAINERS: dict[str, Entry] = {
    "bc": Entry("mimetic.algorithms.bc:TrainBCConfig", _STORE_JOB,
                "Behaviour cloning from a demonstration store (--data FILE.hdf5), on one "
                "process or under torchrun."),
    "diffusion": Entry("mimetic.algorithms.diffusion:TrainDiffusionConfig", _STORE_JOB,
                       "Diffusion Policy (Chi et al. 2023) from a demonstration store "
                       "(--data FILE.hdf5), on one process or under torchrun."),
    "hydra": Entry("mimetic.algorithms.hydra:TrainHydraConfig", _STORE_JOB,
                   "HYDRA (Belkhale et al. 2023) from a store with waypoint and mode labels "
                   "(--data FILE.hdf5), on one process or under torchrun."),
    "maxent-irl": Entry(f"{_TABULAR}:TrainMaxEntConfig", f"{_TABULAR}:train",
                        "Maximum Entropy IRL (Ziebart et al. 2008) on a tabular world."),
    "apprenticeship": Entry(f"{_TABULAR}:TrainApprenticeshipConfig", f"{_TABULAR}:train",
                            "Apprenticeship learning (Abbeel & Ng 2004) on a tabular world."),
}


def with_policy_jobs(explicit: dict[str, Entry], policies: dict[str, str]) -> dict[str, Entry]:
    """``explicit`` plus, for each registered policy without a job of its own, the generic
    store job (:func:`mimetic.algorithms.store_job.job_config`): a new policy in
    :data:`mimetic.policies.table.POLICIES` is trainable as ``mimetic train NAME``."""
    jobs = dict(explicit)
    for name, target in policies.items():
        jobs.setdefault(name, Entry(f"mimetic.algorithms.store_job:default_config_{name}",
                                    _STORE_JOB, f"{target.rpartition(':')[2]} from a "
                                    "demonstration store (--data FILE.hdf5)."))
    return jobs


TRAINERS = with_policy_jobs(_EXPLICIT_TRAINERS, POLICIES)

BENCHMARKS: dict[str, Entry] = {
    "irl": Entry("mimetic.bench.irl:IrlBenchConfig", "mimetic.bench.irl:run",
                 "Seconds and peak memory per MaxEnt gradient iteration, sparse vs dense, "
                 "gridworlds of 16^2 .. 256^2 states."),
    "routes": Entry("mimetic.bench.routes:RoutesBenchConfig", "mimetic.bench.routes:run",
                    "Seconds per MaxEnt route gradient on the road network and on sub-networks "
                    "of increasing size (growth exponent in the number of segments)."),
    "train": Entry("mimetic.bench.train:TrainBenchConfig", "mimetic.bench.train:run",
                   "Samples per second of the training core vs a bare PyTorch loop (vector and "
                   "camera inputs), and torchrun with 2 processes vs 1."),
    "dmp": Entry("mimetic.bench.dmp:DmpBenchConfig", "mimetic.bench.dmp:run",
                 "Fit and roll out all 210 LASA demonstrations, and one DMP to many goals, "
                 "beside movement_primitives and pydmps."),
    "diffusion": Entry(
        "mimetic.bench.diffusion:DiffusionBenchConfig", "mimetic.bench.diffusion:run",
        "Diffusion Policy: milliseconds to one action chunk (DDPM-100, DDIM-10, DPM-Solver++) "
        "and training samples/s, beside lerobot 0.3.2's U-Net with diffusers' schedulers "
        "(--reference-python)."),
    "pusht": Entry(
        "mimetic.bench.pusht:PushTBenchConfig", "mimetic.bench.pusht:run",
        "mimetic's Push-T (pymunk 7) vs gym-pusht 0.1.8 on the same actions: one-step and "
        "open-loop agreement, seconds per step (--reference-python: a venv with gym-pusht)."),
    "eval": Entry(
        "mimetic.bench.evaluation:EvalBenchConfig", "mimetic.bench.evaluation:run",
        "Evaluation episodes per second, one at a time against one lockstep batch, for "
        "Diffusion Policy (point mass, Push-T), BC (lane keeping) and HYDRA (Lift)."),
    "store": Entry(
        "mimetic.bench.store:StoreBenchConfig", "mimetic.bench.store:run",
        "Seconds per append to a 1 GB camera store, in place (journaled) vs copy and "
        "rename, and 4 concurrent writers x 10 appends that must all land."),
    "irl-continuous": Entry(
        "mimetic.bench.irl_continuous:IrlContinuousBenchConfig",
        "mimetic.bench.irl_continuous:run",
        "Environment steps per second of the whole GAIL / AIRL / GCL loop (rollouts, reward "
        "update, policy update), beside imitation 1.0.1's GAIL and AIRL "
        "(--reference-python)."),
}
