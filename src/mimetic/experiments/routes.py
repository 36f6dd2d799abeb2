"""Experiment ``routes``: the driver route modelling table of Ziebart et al. 2008 (MaxEnt IRL),
on the Coquimbo / La Serena road network (OpenStreetMap data, (c) OpenStreetMap contributors,
ODbL; shipped in aequilibrae 1.7.2, see :mod:`mimetic.routes.source`).

Pipeline: network (largest strongly connected part) -> synthetic trips of hidden driver
styles (:mod:`mimetic.routes.trips`; 20% train) -> the five models of the table:

* **Time-based**: the fastest route at the segments' (imputed) speeds, no turn costs;
* **Max Margin**: maximum margin planning (Ratliff, Bagnell & Zinkevich 2006);
* **Action** and **Action (Cost)**: Ramachandran & Amir 2007 as the paper adapted it;
* **MaxEnt**: Ziebart et al. 2008, exact per-destination partition functions.

Each model predicts one route per test trip (its cheapest or most probable route), scored by
% matching and % of trips above 90% matched; the probabilistic models also give the test
routes' mean log-probability. Writes the table (``summary.json``), the recovered cost weights
beside the true ones, and maps of example trips with every model's prediction.

Each generator seed (trips, splits, fits and tables) is one cell of the study (saved as it
finishes, skipped on ``--resume RUN_DIR``); ``--workers`` processes score each cell's test
trips. With three or more generator seeds, MaxEnt against each model is decided by paired
t-tests over the seeds, Holm-adjusted over the table's models
(:func:`mimetic.core.statistics.compare`). Seeds: the run seed draws the network (synthetic)
and the trips; the sampled test trips are ``stream(generator seed, TEST_PICK)`` and the
mapped trips ``stream(seed, MAPS)`` (they were ``seed + 1`` and ``seed + 2``).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mimetic.core.configs import check_choices, check_ranges
from mimetic.core.executor import Executor, worker_count
from mimetic.core.seeding import numpy_generator, stream
from mimetic.core.statistics import MIN_SEEDS, compare
from mimetic.reporting.plots import save_figure
from mimetic.reporting.study import RunField, RunOptions, Study
from mimetic.reporting.tables import escape, markdown_table
from mimetic.routes.action import ActionRouteConfig
from mimetic.routes.max_margin import MaxMarginConfig
from mimetic.routes.maxent import MaxEntRouteConfig
from mimetic.routes.source import load_network

MODELS = ("Time-based", "Max Margin", "Action", "Action (Cost)", "MaxEnt")
TEST_PICK, MAPS = 0, 1
"""Children of a generator seed (the sampled test trips, with --test-trips) and of the run
seed (the trips drawn on maps)."""


@dataclass(frozen=True)
class RouteTableConfig:
    """The route table's settings: network, trips and the five models."""

    network: Literal["coquimbo", "synthetic"] = "coquimbo"
    """The real Coquimbo network (fetched and cached on first use) or a synthetic grid."""
    synthetic_size: int = 24
    """Rows and columns of the synthetic grid city."""
    trips: int = 13_000
    """Trips generated (after dropping those shorter than min_segments)."""
    min_segments: int = 10
    """Shortest trip kept, in segments (the paper: 10)."""
    train_share: float = 0.2
    """Share of trips for training (the paper: 20%)."""
    style_shares: tuple[float, ...] = (0.6, 0.4)
    """Shares of the hidden driver styles (hurried, local)."""
    noise: float = 0.35
    """Log-normal noise of the route choice model."""
    trips_per_draw: int = 64
    """Trips that share one noise draw."""
    generator: Literal["perturbed", "maxent"] = "perturbed"
    """Route choice of the hidden drivers: cheapest under noisy costs, or drawn from the
    MaxEnt model of their costs (then a MaxEnt fit should match the oracle)."""
    maxent_scale: float = 10.0
    """Inverse temperature of the 'maxent' generator."""
    test_trips: int = 0
    """Evaluate on at most this many test trips (0: all of them)."""
    maps: int = 3
    """Example test trips drawn on maps."""
    per_style: bool = True
    """Also fit every model to each style's trips alone and predict each test trip with its
    style's model (the headline table; the pooled one is then the robustness row)."""
    seeds: tuple[int, ...] = ()
    """Further generator seeds (trips, splits and fits redone for each) for the paired
    statistics of MaxEnt against each model: with 2 or more seeds in all (seed included) the
    run reports paired differences with 95% intervals over the seeds, and with 3 or more it
    claims orders (paired t-tests, Holm-adjusted over the table's models)."""
    ceiling_mixtures: int = 5
    """Mixtures a c_1 + (1 - a) c_2 of the true costs tried for the best-single-vector
    ceiling (0: no such row)."""
    maxent: MaxEntRouteConfig = field(default_factory=MaxEntRouteConfig)
    """MaxEnt training."""
    action: ActionRouteConfig = field(default_factory=ActionRouteConfig)
    """Action model training."""
    max_margin: MaxMarginConfig = field(default_factory=MaxMarginConfig)
    """Max Margin training."""

    def __post_init__(self) -> None:
        check_choices(self)
        check_ranges(self, counts=("trips", "min_segments", "trips_per_draw"),
                     non_negative=("noise", "ceiling_mixtures"), positive=("maxent_scale",),
                     fractions=("train_share", "style_shares"))
        if not 0 < self.train_share < 1:
            raise ValueError(f"train_share: expected a share in (0, 1), got {self.train_share}")
        if self.synthetic_size < 3 or self.test_trips < 0 or self.maps < 0:
            raise ValueError(f"synthetic_size, test_trips, maps: expected >= 3, >= 0, >= 0; got "
                             f"{self.synthetic_size}, {self.test_trips}, {self.maps}")

    def shrunk(self) -> RouteTableConfig:
        """The --quick settings: at most 1,500 trips, 300 scored test trips, 10 iterations
        per fit, one map and 3 mixtures (applying it twice changes nothing)."""
        return replace(
            self, trips=min(self.trips, 1500),
            test_trips=min(self.test_trips, 300) if self.test_trips else 300,
            maps=min(self.maps, 1), ceiling_mixtures=min(self.ceiling_mixtures, 3),
            maxent=replace(self.maxent, iterations=min(self.maxent.iterations, 10)),
            action=replace(self.action, iterations=min(self.action.iterations, 10)),
            max_margin=replace(self.max_margin, iterations=min(self.max_margin.iterations, 10)))


@dataclass(frozen=True)
class RoutesStudyConfig(RouteTableConfig):
    """The route table: network, trips and the five models."""

    run: RunField = field(default_factory=lambda: RunOptions(workers=0))
    """Seed (of the synthetic network, the trips and the split), workers (processes that
    score the test trips; 0: one per CPU core), --quick (at most 1,500 trips, 300 scored
    test trips, 10 iterations per fit, one map), output, resume."""

    def effective(self) -> RoutesStudyConfig:
        """The settings actually run (``quick`` applied; applying it twice changes nothing)."""
        if not self.run.quick:
            return self
        shrunk = self.shrunk()  # a replace() of self: still a RoutesStudyConfig
        assert isinstance(shrunk, RoutesStudyConfig)
        return shrunk


def _chunks(count: int, executor: Executor) -> list[np.ndarray]:
    """Contiguous index pieces: one when the executor has one worker, else four per worker
    (the figures do not depend on the split)."""
    workers = worker_count(executor.workers)
    pieces = 1 if workers <= 1 else min(count, 4 * workers)
    return [piece for piece in np.array_split(np.arange(count), max(pieces, 1)) if piece.size]


def _cheapest_job(job: tuple[Any, np.ndarray, np.ndarray, np.ndarray]
                  ) -> list[np.ndarray | None]:
    from mimetic.routes.trips import cheapest_routes

    graph, origins, destinations, bounds = job
    return cheapest_routes(graph, origins, destinations, bounds=bounds)


def _cheapest(network: Any, segment_cost: np.ndarray, turn_cost: np.ndarray,
              routes: list[np.ndarray], executor: Executor) -> list[np.ndarray]:
    """Each trip's cheapest route under the costs; the demonstrated route's cost bounds each
    search (the same cheapest cost, a few times faster), in pieces on ``executor``."""
    from mimetic.routes.trips import route_costs, segment_graph

    graph = segment_graph(network, segment_cost, turn_cost)
    origins = np.array([r[0] for r in routes], dtype=np.int64)
    destinations = np.array([r[-1] for r in routes], dtype=np.int64)
    bounds = route_costs(graph, routes)
    pieces = _chunks(len(routes), executor)
    found = executor.map(_cheapest_job, [(graph, origins[p], destinations[p], bounds[p])
                                         for p in pieces], "routes", progress=False)
    return _every([route for part in found for route in part])


def _action_job(job: tuple[Any, np.ndarray, list[np.ndarray], bool]
                ) -> tuple[list[np.ndarray | None], np.ndarray | None]:
    from mimetic.routes.action import score_action_routes

    network, w, routes, predict = job
    return score_action_routes(network, w, np.array([r[0] for r in routes]),
                               np.array([r[-1] for r in routes]), routes, predict=predict)


def _score_action(network: Any, w: np.ndarray, routes: list[np.ndarray], executor: Executor,
                  predict: bool = True) -> tuple[list[np.ndarray], np.ndarray]:
    """The Action row: most probable routes (when ``predict``) and the demonstrated routes'
    log-probabilities, trips grouped by destination (one cost-to-go each) on
    ``executor``."""
    from mimetic.routes.features import route_turns

    route_turns(network, routes)  # a bad route is named by its index here, not in a worker's piece
    destinations = np.array([r[-1] for r in routes], dtype=np.int64)
    unique, inverse = np.unique(destinations, return_inverse=True)
    groups = [np.flatnonzero(np.isin(inverse, piece))
              for piece in _chunks(len(unique), executor)]
    results = executor.map(_action_job, [(network, w, [routes[k] for k in members], predict)
                                         for members in groups], "Action", progress=False)
    found: list[np.ndarray | None] = [None] * len(routes)
    log_probs = np.zeros(len(routes))
    for members, (part, logs) in zip(groups, results, strict=True):
        assert logs is not None
        log_probs[members] = logs
        for k, route in zip(members, part, strict=True):
            found[k] = route
    return (_every(found) if predict else []), log_probs


def _every(found: list[np.ndarray | None]) -> list[np.ndarray]:
    """The routes, one per trip: none is missing on a strongly connected network."""
    missing = [k for k, route in enumerate(found) if route is None]
    if missing:
        raise RuntimeError(f"trip {missing[0]}: no route found, but the network is strongly "
                           "connected")
    return [route for route in found if route is not None]


def _split_costs(network: Any, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from mimetic.routes.network import SEGMENT_FEATURES

    return (network.segment_features() @ w[:SEGMENT_FEATURES],
            network.turn_features() @ w[SEGMENT_FEATURES:])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


@dataclass
class _Fitted:
    """The three learned models of one training population, and their fit histories."""

    margin: Any
    action: Any
    maxent: Any

    @property
    def costs(self) -> dict[str, np.ndarray]:
        return {"Max Margin": self.margin.w, "Action": self.action.w,
                "MaxEnt": -self.maxent.theta}


def _fit(network: Any, train: list[np.ndarray], config: RouteTableConfig, progress: bool,
         timings: dict[str, float], prefix: str = "") -> _Fitted:
    from mimetic.routes.action import fit_action_model
    from mimetic.routes.max_margin import fit_max_margin
    from mimetic.routes.maxent import fit_maxent

    clock = time.perf_counter()
    margin = fit_max_margin(network, train, config.max_margin, progress=progress)
    timings[f"{prefix}max_margin_fit_s"] = time.perf_counter() - clock
    clock = time.perf_counter()
    action = fit_action_model(network, train, config.action, progress=progress)
    timings[f"{prefix}action_fit_s"] = time.perf_counter() - clock
    clock = time.perf_counter()
    maxent = fit_maxent(network, train, config.maxent, progress=progress)
    timings[f"{prefix}maxent_fit_s"] = time.perf_counter() - clock
    return _Fitted(margin, action, maxent)


def _predict(network: Any, fitted: _Fitted, test: list[np.ndarray], executor: Executor
             ) -> tuple[dict[str, list[np.ndarray]], dict[str, np.ndarray]]:
    """Each model's route for every test trip, and the probabilistic models' log-probs."""
    from mimetic.routes.maxent import RouteModel, route_log_probabilities

    travel_minutes = network.travel_time_s() / 60.0
    action_routes, action_log_probs = _score_action(network, fitted.action.w, test, executor)
    predictions = {
        "Time-based": _cheapest(network, travel_minutes, np.full(network.num_turns, 1e-6),
                                test, executor),
        "Max Margin": _cheapest(network, *_split_costs(network, fitted.margin.w), test,
                                executor),
        "Action": action_routes,
        "Action (Cost)": _cheapest(network, *_split_costs(network, fitted.action.w), test,
                                   executor),
        "MaxEnt": _cheapest(network, *_split_costs(network, -fitted.maxent.theta), test,
                            executor),
    }
    log_probs = {
        "Action": action_log_probs,
        "MaxEnt": route_log_probabilities(RouteModel.build(network, fitted.maxent.theta), test),
    }
    return predictions, log_probs


def _train_log_probs(network: Any, fitted: _Fitted, train: list[np.ndarray],
                     executor: Executor) -> dict[str, np.ndarray]:
    """Per-trip log-probabilities of the training routes under the probabilistic models (the
    paper reports them on its training trips)."""
    from mimetic.routes.maxent import RouteModel, route_log_probabilities

    return {"Action": _score_action(network, fitted.action.w, train, executor,
                                    predict=False)[1],
            "MaxEnt": route_log_probabilities(RouteModel.build(network, fitted.maxent.theta),
                                              train)}


def _attach_train(rows: list[dict[str, Any]], values: dict[str, list[np.ndarray]]) -> None:
    for row in rows:
        found = values.get(row["model"])
        row["log_prob_train"] = (float(np.mean(np.concatenate(found))) if found else None)


def _rows(network: Any, test: list[np.ndarray], predictions: dict[str, list[np.ndarray]],
          log_probs: dict[str, np.ndarray], styles: np.ndarray,
          shares_out: dict[str, np.ndarray] | None = None) -> list[dict[str, Any]]:
    """One row per model: the table's metrics, and % matching per style (each trip's matched
    share per model goes to ``shares_out`` when given, for paired statistics)."""
    from mimetic.routes.metrics import matched_share, score_routes

    rows = []
    for name, routes in predictions.items():
        scores = score_routes(network.length_m, test, routes, log_probs.get(name))
        shares = np.array([matched_share(network.length_m, d, p)
                           for d, p in zip(test, routes, strict=True)])
        if shares_out is not None:
            shares_out[name] = shares
        by_style = {int(k): float(100.0 * shares[styles == k].mean())
                    for k in np.unique(styles)}
        rows.append({"model": name, **asdict(scores), "matching_by_style": by_style})
    return rows


def _ceilings(network: Any, test: list[np.ndarray], styles: np.ndarray,
              trip_styles: tuple[Any, ...], mixtures: int, executor: Executor
              ) -> tuple[dict[str, list[np.ndarray]], dict[str, Any]]:
    """What any model of the table could reach: the oracle (each trip's true style, without
    the noise the trips were drawn with) and the best single cost vector among mixtures
    ``a c_1 + (1 - a) c_2`` of the (unit) true costs of the first two styles."""
    from mimetic.routes.metrics import matched_share

    oracle: list[np.ndarray] = [np.empty(0, dtype=np.int64)] * len(test)
    for k, style in enumerate(trip_styles):
        members = np.flatnonzero(styles == k)
        if members.size:
            found = _cheapest_true(network, np.asarray(style.costs),
                                   [test[i] for i in members], executor)
            for i, route in zip(members, found, strict=True):
                oracle[i] = route
    predictions = {"oracle: each trip's true style, no noise": oracle}
    detail: dict[str, Any] = {}
    if len(trip_styles) >= 2 and mixtures >= 2:
        first, second = (_unit(np.asarray(s.costs)) for s in trip_styles[:2])
        best: tuple[float, float, list[np.ndarray]] | None = None
        tried = {}
        for a in np.linspace(0.0, 1.0, mixtures):
            routes = _cheapest_true(network, a * first + (1 - a) * second, test, executor)
            matching = float(np.mean([matched_share(network.length_m, d, p)
                                      for d, p in zip(test, routes, strict=True)]))
            tried[f"{a:.3g}"] = 100.0 * matching
            if best is None or matching > best[0]:
                best = (matching, float(a), routes)
        assert best is not None
        predictions[f"best single cost vector between the styles (a = {best[1]:.3g})"] = best[2]
        detail = {"mixture_matching": tried, "best_mixture": best[1]}
    return predictions, detail


def _cheapest_true(network: Any, costs: np.ndarray, test: list[np.ndarray],
                   executor: Executor) -> list[np.ndarray]:
    segment, turn = _split_costs(network, costs)
    return _cheapest(network, segment, turn + 1e-6, test, executor)


@dataclass
class _SeedRun:
    """One generator seed's trips, fits, predictions and tables."""

    trips: Any
    train: list[np.ndarray]
    test: list[np.ndarray]
    test_styles: np.ndarray
    pooled: _Fitted
    predictions: dict[str, list[np.ndarray]]
    pooled_rows: list[dict[str, Any]]
    per_style_rows: list[dict[str, Any]] | None
    ceiling_rows: list[dict[str, Any]]
    ceiling_detail: dict[str, Any]
    per_style_costs: dict[str, dict[str, np.ndarray]]
    shares: dict[str, dict[str, np.ndarray]]
    timings: dict[str, float]
    """Seconds of the trips, of each fit and of each table's scoring."""


@dataclass(frozen=True)
class _TableJob:
    """What one generator seed's cell needs (plain inputs)."""

    network: Any
    trip_config: Any
    config: RouteTableConfig
    progress: bool
    executor: Executor
    """Where the test trips are scored."""


def trip_config_of(config: RouteTableConfig, seed: int) -> Any:
    """The trip generator's settings of ``config`` for generator seed ``seed``."""
    from mimetic.routes.trips import TripConfig

    return TripConfig(trips=config.trips, min_segments=config.min_segments,
                      train_share=config.train_share, style_shares=config.style_shares,
                      noise=config.noise, trips_per_draw=config.trips_per_draw, seed=seed,
                      generator=config.generator, maxent_scale=config.maxent_scale)


def _seed_tables(job: _TableJob) -> _SeedRun:
    """Trips of ``trip_config.seed``, every fit and the three tables; the per-trip matched
    shares of each table's models in ``shares[table][model]``."""
    from mimetic.routes.trips import generate_trips

    network, trip_config, config, executor = (job.network, job.trip_config, job.config,
                                              job.executor)
    timings: dict[str, float] = {}
    clock = time.perf_counter()
    trips = generate_trips(network, trip_config)
    timings["trips_s"] = time.perf_counter() - clock
    train_index = np.flatnonzero(trips.train)
    test_index = np.flatnonzero(~trips.train)
    if config.test_trips:
        pick = numpy_generator(stream(trip_config.seed, TEST_PICK)).choice(
            len(test_index), size=min(config.test_trips, len(test_index)), replace=False)
        test_index = test_index[np.sort(pick)]
    train = [trips.routes[k] for k in train_index]
    test = [trips.routes[k] for k in test_index]
    train_styles, test_styles = trips.style[train_index], trips.style[test_index]
    style_names = [style.name for style in trip_config.styles]
    print(f"routes (generator seed {trip_config.seed}): {network.num_segments} segments, "
          f"{network.num_turns} turns; {len(trips.routes)} trips ({len(train)} train, "
          f"{len(test)} test)")
    shares: dict[str, dict[str, np.ndarray]] = {"pooled": {}, "per_style": {},
                                                "ceilings": {}}

    # the pooled population: one model for every trip, whatever its style
    pooled = _fit(network, train, config, job.progress, timings)
    clock = time.perf_counter()
    predictions, log_probs = _predict(network, pooled, test, executor)
    pooled_rows = _rows(network, test, predictions, log_probs, test_styles, shares["pooled"])
    _attach_train(pooled_rows, {k: [v] for k, v in
                                _train_log_probs(network, pooled, train, executor).items()})
    timings["predict_s"] = time.perf_counter() - clock

    # per style: each model fitted to one style's trips, each test trip predicted by the
    # model of its own style (the driver known, as PROCAB conditions on the driver)
    per_style_rows: list[dict[str, Any]] | None = None
    per_style_costs: dict[str, dict[str, np.ndarray]] = {}
    if config.per_style and len(style_names) > 1:
        merged: dict[str, list[np.ndarray]] = {m: [np.empty(0)] * len(test) for m in MODELS}
        merged_log: dict[str, np.ndarray] = {m: np.zeros(len(test)) for m in log_probs}
        train_logs: dict[str, list[np.ndarray]] = {m: [] for m in log_probs}
        for k, name in enumerate(style_names):
            own = [train[i] for i in np.flatnonzero(train_styles == k)]
            members = np.flatnonzero(test_styles == k)
            if members.size and not own:
                raise ValueError(f"per-style table: style {name!r} has {members.size} test "
                                 "trips but no training trips to fit its models; raise "
                                 "--trips or the style's --style-shares, or pass "
                                 "--no-per-style")
            if not members.size:
                continue
            fitted = _fit(network, own, config, job.progress, timings, prefix=f"{name}_")
            per_style_costs[name] = fitted.costs
            clock = time.perf_counter()
            routes, logs = _predict(network, fitted, [test[i] for i in members], executor)
            for model, found in routes.items():
                for i, route in zip(members, found, strict=True):
                    merged[model][i] = route
            for model, values in logs.items():
                merged_log[model][members] = values
            for model, values in _train_log_probs(network, fitted, own, executor).items():
                train_logs[model].append(values)
            timings[f"{name}_predict_s"] = time.perf_counter() - clock
        per_style_rows = _rows(network, test, merged, merged_log, test_styles,
                               shares["per_style"])
        _attach_train(per_style_rows, train_logs)

    clock = time.perf_counter()
    ceilings, ceiling_detail = _ceilings(network, test, test_styles, trip_config.styles,
                                         config.ceiling_mixtures, executor)
    timings["ceilings_s"] = time.perf_counter() - clock
    ceiling_rows = _rows(network, test, ceilings, {}, test_styles, shares["ceilings"])
    return _SeedRun(trips, train, test, test_styles, pooled, predictions, pooled_rows,
                    per_style_rows, ceiling_rows, ceiling_detail, per_style_costs, shares,
                    timings)


def _seed_shares(job: _TableJob) -> dict[str, dict[str, np.ndarray]]:
    """A further generator seed's cell: only the per-trip matched shares of its tables."""
    return _seed_tables(job).shares


def _paired(seed_shares: dict[int, dict[str, dict[str, np.ndarray]]]) -> dict[str, Any]:
    """MaxEnt minus each other model, per table: the per-seed mean paired difference of %
    matching (the same test trips), their mean over seeds with a 95% Student-t interval over
    the seeds, and a paired t-test Holm-adjusted over the table's models; an order is
    claimed only where that is significant, from at least 3 seeds."""
    out: dict[str, Any] = {}
    first = next(iter(seed_shares.values()))
    for table in ("per_style", "pooled"):
        if not first.get(table):
            continue
        per_seed = {other: {seed: float(100.0 * np.mean(shares[table]["MaxEnt"]
                                                        - shares[table][other]))
                            for seed, shares in seed_shares.items()}
                    for other in first[table] if other != "MaxEnt"}
        found = compare({("MaxEnt", other): np.array(list(values.values()))
                         for other, values in per_seed.items()},
                        what=f"% matching, {table.replace('_', ' ')} table")
        rows = {}
        for comparison in found:
            other, entry = comparison.b, comparison.interval
            verdict = (f"no order claimed (fewer than {MIN_SEEDS} seeds)"
                       if not entry.claimable else
                       ("MaxEnt better" if entry.mean > 0 else f"{other} better")
                       if comparison.significant else "no order (not significant)")
            rows[other] = {"per_seed": {str(k): v for k, v in per_seed[other].items()},
                           **comparison.to_json(), "ci95": [entry.low, entry.high],
                           "verdict": verdict}
        out[table] = rows
    return out


def run(config: RoutesStudyConfig) -> Path:
    """Build the tables; returns the run directory."""
    from mimetic.routes.network import FEATURE_NAMES

    config = config.effective()
    study = Study.start("routes", config)
    executor = study.executor()
    seed = config.run.seed
    timings: dict[str, float] = {}
    clock = time.perf_counter()
    network = load_network(config.network, config.synthetic_size, seed)
    timings["network_s"] = time.perf_counter() - clock
    trip_config = trip_config_of(config, seed)
    seed_run: _SeedRun = study.cell(
        f"generator-seed-{seed}", _seed_tables,
        _TableJob(network, trip_config, config, config.run.progress, executor))
    timings.update(seed_run.timings)
    trips, train, test = seed_run.trips, seed_run.train, seed_run.test
    pooled = seed_run.pooled
    predictions = seed_run.predictions
    pooled_rows, per_style_rows = seed_run.pooled_rows, seed_run.per_style_rows
    ceiling_rows, ceiling_detail = seed_run.ceiling_rows, seed_run.ceiling_detail
    per_style_costs = seed_run.per_style_costs
    style_names = [style.name for style in trip_config.styles]
    for name, history in (("max_margin", pooled.margin.objective),
                          ("action", pooled.action.log_likelihood),
                          ("maxent", pooled.maxent.log_likelihood)):
        for step, value in enumerate(history):
            study.run_dir.log(f"fit_{name}", step, value=value)
    seed_shares = {seed: seed_run.shares}
    for extra in config.seeds:
        if extra not in seed_shares:
            seed_shares[extra] = study.cell(
                f"generator-seed-{extra}", _seed_shares,
                _TableJob(network, trip_config_of(config, extra), config,
                          config.run.progress, executor))
    paired = _paired(seed_shares) if len(seed_shares) > 1 else None
    rows = per_style_rows if per_style_rows is not None else pooled_rows

    # recovered vs true cost weights (unit vectors; costs are identified up to scale)
    true = {style.name: np.asarray(style.costs) for style in trip_config.styles}
    learned = {f"{k} (pooled)": v for k, v in pooled.costs.items()}
    for style, costs in per_style_costs.items():
        learned.update({f"{k} ({style})": v for k, v in costs.items()})
    unit_learned = {k: _unit(v).tolist() for k, v in learned.items()}
    weights: dict[str, Any] = {
        "features": list(FEATURE_NAMES),
        "true": {k: _unit(v).tolist() for k, v in true.items()},
        "learned": unit_learned,
        "cosine": {k: {s: float(_unit(v) @ _unit(t)) for s, t in true.items()}
                   for k, v in learned.items()}}
    plots = [_weights_plot(study, {**weights, "learned": {
        k: v for k, v in unit_learned.items() if k.endswith("(pooled)")}})]
    rng = numpy_generator(study.stream(MAPS))
    for k, index in enumerate(rng.choice(len(test), size=min(config.maps, len(test)),
                                         replace=False)):
        plots.append(_map(study, network, test[index],
                          {name: predictions[name][index] for name in MODELS}, k,
                          credit=config.network == "coquimbo"))
    summary: dict[str, Any] = {
        "experiment": "routes", "network": config.network, "quick": config.run.quick,
        "segments": network.num_segments, "turns": network.num_turns,
        "trips": len(trips.routes), "train_trips": len(train), "test_trips": len(test),
        "styles": style_names,
        "trip_config": asdict(trip_config),  # every generator setting, styles' costs included
        "table": rows, "table_kind": "per style" if per_style_rows is not None else "pooled",
        "pooled_table": pooled_rows, "ceilings": ceiling_rows, **ceiling_detail,
        "generator_seeds": sorted(seed_shares), "paired_maxent_minus": paired,
        "weights": weights, "timings": timings,
        "plots": [study.relative(p) for p in plots]}
    lines = [escape(f"{network.num_segments} segments, {len(train)} training and {len(test)} "
                    f"test trips, styles {' / '.join(style_names)} in shares "
                    f"{' / '.join(f'{s:g}' for s in config.style_shares)}."), ""]
    if per_style_rows is not None:
        lines += ["Per style (the headline: each model fitted to one style's training trips, "
                  "each test trip predicted by its style's model):", ""]
        lines += _markdown_table(per_style_rows + ceiling_rows, style_names)
        lines += ["", "Pooled (robustness: one model for the mixture of styles, whose best "
                  "single cost vector is the ceiling):", ""]
    lines += _markdown_table(pooled_rows + ceiling_rows, style_names)
    if paired is not None:
        lines += ["", f"MaxEnt minus each model, % matching, paired on the same test trips, "
                  f"over generator seeds {', '.join(str(k) for k in sorted(seed_shares))} "
                  "(95% Student-t interval over the seeds; paired t-tests Holm-adjusted over "
                  f"each table's models, no order claimed from fewer than {MIN_SEEDS} "
                  "seeds):", "",
                  *markdown_table(["table", "model", "mean", "95% interval", "p (Holm)",
                                   "order"], [
                      [table.replace("_", " "), model, f"{row['mean']:+.2f}",
                       f"[{row['low']:+.2f}, {row['high']:+.2f}]", f"{row['p_holm']:.3g}",
                       row["verdict"]]
                      for table, found in paired.items() for model, row in found.items()])]
    if config.run.quick:
        lines += ["", "A --quick smoke run: few trips and iterations; no conclusions."]
    markdown = ["# routes", "", *lines, "", *(f"![{Path(p).stem}]({p})"
                                              for p in summary["plots"])]
    return study.finish(summary, markdown, lines)


def _markdown_table(rows: list[dict[str, Any]], styles: list[str]) -> list[str]:
    present = sorted(rows[0]["matching_by_style"]) if rows else []
    table = []
    for row in rows:
        low, high = row["above_90_interval"]
        log_prob = ("N/A" if row["log_prob"] is None
                    else f"{row['log_prob']:.2f} +/- {row['log_prob_ci95']:.2f}")
        train = row.get("log_prob_train")
        table.append([row["model"], f"{row['matching']:.2f} +/- {row['matching_ci95']:.2f}",
                      f"{row['above_90']:.2f} ({low:.1f}-{high:.1f})", log_prob,
                      "N/A" if train is None else f"{train:.2f}",
                      *(f"{row['matching_by_style'][k]:.1f}" for k in present)])
    return markdown_table(["model", "% matching", "% > 90% match", "log prob (test)",
                           "log prob (train)", *(f"% {styles[k]}" for k in present)], table)


def _weights_plot(study: Study, weights: dict[str, Any]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series = {**{f"true: {k}": v for k, v in weights["true"].items()}, **weights["learned"]}
    names = weights["features"]
    figure, axis = plt.subplots(figsize=(12, 4.5))
    width = 0.8 / len(series)
    for k, (label, values) in enumerate(series.items()):
        axis.bar(np.arange(len(names)) + k * width, values, width, label=label)
    axis.set_xticks(np.arange(len(names)) + 0.4 - width / 2, names, rotation=70, ha="right",
                    fontsize=8)
    axis.set_ylabel("cost weight (unit norm)")
    axis.set_title("Recovered vs true cost weights")
    axis.legend(fontsize=8)
    figure.tight_layout()
    path = study.plot_path("weights")
    save_figure(figure, path, dpi=120)
    plt.close(figure)
    return path


def _map(study: Study, network: Any, demonstrated: np.ndarray,
         predicted: dict[str, np.ndarray], index: int, credit: bool) -> Path:
    """One panel per model: the network, the demonstrated route and the model's route."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    from mimetic.routes.metrics import matched_share

    xy = network.node_xy

    def lines(segments: np.ndarray) -> list[np.ndarray]:
        return list(np.stack([xy[network.tail[segments]], xy[network.head[segments]]], axis=1))

    points = np.concatenate(lines(np.concatenate([demonstrated, *predicted.values()])))
    low, high = points.min(axis=0), points.max(axis=0)
    pad = 0.15 * float(max(high - low)) + 100.0
    background = lines(np.arange(network.num_segments))
    colours = plt.get_cmap("tab10")
    figure, axes = plt.subplots(2, 3, figsize=(13, 9))
    for k, axis in enumerate(axes.ravel()):
        axis.add_collection(LineCollection(background, colors="0.82", linewidths=0.4))
        axis.add_collection(LineCollection(lines(demonstrated), colors="black", linewidths=4.5,
                                           label="demonstrated"))
        if k == 0:
            axis.set_title("demonstrated route")
        else:
            name = list(predicted)[k - 1]
            route = predicted[name]
            axis.add_collection(LineCollection(lines(route), colors=[colours(k - 1)],
                                               linewidths=2.0, label=name))
            share = 100 * matched_share(network.length_m, demonstrated, route)
            axis.set_title(f"{name}: {share:.0f}% matched")
        axis.plot(*xy[network.tail[demonstrated[0]]], "o", color="green", ms=8)
        axis.plot(*xy[network.head[demonstrated[-1]]], "s", color="red", ms=8)
        axis.set_xlim(low[0] - pad, high[0] + pad)
        axis.set_ylim(low[1] - pad, high[1] + pad)
        axis.set_aspect("equal")
        axis.set_xticks([])
        axis.set_yticks([])
    figure.suptitle(f"Test trip {index + 1} (origin: circle, destination: square)")
    if credit:
        figure.text(0.01, 0.005, "Map data (c) OpenStreetMap contributors, ODbL", fontsize=8)
    figure.tight_layout(rect=(0.0, 0.02, 1.0, 0.96))  # room for the title and credit
    path = study.plot_path(f"map_{index + 1}")
    save_figure(figure, path, dpi=110)
    plt.close(figure)
    return path


# ------------------------------------------------------------------------ generator panel
GENERATORS: tuple[Literal["perturbed", "maxent"], ...] = ("perturbed", "maxent")


@dataclass(frozen=True)
class RoutesPanelStudyConfig:
    """The generator panel: how each model fares when the trips come from perturbed
    shortest paths or from the MaxEnt model, with one driver style or the mixture."""

    routes: RouteTableConfig = field(default_factory=lambda: RouteTableConfig(
        network="synthetic", synthetic_size=16, trips=1500, per_style=False, maps=0))
    """The route table's settings for every cell (generator and style_shares are set per
    cell; per_style is not used: each cell is one pooled table with its ceilings)."""
    single_style: tuple[float, ...] = (1.0, 0.0)
    """style_shares of the one-style cells."""
    run: RunField = field(default_factory=lambda: RunOptions(workers=0))
    """Seed (of the synthetic network and every cell's trips), workers (processes that score
    each cell's test trips; 0: one per CPU core), --quick (the route table's: at most 1,500
    trips, 300 scored test trips, 10 iterations per fit), output, resume."""

    def __post_init__(self) -> None:
        if isinstance(self.routes, RoutesStudyConfig):
            raise TypeError("routes: expected the table's settings (RouteTableConfig), got a "
                            "RoutesStudyConfig; the panel's run options are its own `run`")

    def effective(self) -> RoutesPanelStudyConfig:
        """The settings actually run (``quick`` applied; applying it twice changes nothing)."""
        return replace(self, routes=self.routes.shrunk()) if self.run.quick else self


def _panel_cell(job: _TableJob) -> dict[str, float]:
    """One cell of the panel: % matching per model and ceiling of one pooled table."""
    result = _seed_tables(job)
    return {_short(row["model"]): row["matching"]
            for row in result.pooled_rows + result.ceiling_rows}


def run_panel(config: RoutesPanelStudyConfig) -> Path:
    """``mimetic run routes-panel``: four cells, one table of % matching with the oracle and
    the best single vector per cell."""
    config = config.effective()
    base = config.routes
    if base.generator != "perturbed" or base.maps or base.seeds:
        raise ValueError("routes-panel runs both generators in its cells and one fit per cell "
                         "without maps: leave --routes.generator, --routes.maps and "
                         "--routes.seeds at their defaults (use `mimetic run routes` for them)")
    study = Study.start("routes-panel", config)
    executor = study.executor()
    network = load_network(base.network, base.synthetic_size, config.run.seed)
    panel: dict[str, dict[str, float]] = {}
    for generator in GENERATORS:
        for label, shares in (("one style", config.single_style),
                              ("mixture", base.style_shares)):
            cell = replace(base, generator=generator, style_shares=shares, per_style=False)
            panel[f"{generator}, {label}"] = study.cell(
                f"{generator}-{label.replace(' ', '-')}", _panel_cell,
                _TableJob(network, trip_config_of(cell, config.run.seed), cell,
                          config.run.progress, executor))
    names = list(next(iter(panel.values())))
    lines = [f"% matching on {base.network} ({base.trips} trips per cell, seed "
             f"{config.run.seed}); each cell one pooled fit per model.", "",
             *markdown_table(["model", *panel], [
                 [name, *(f"{found[name]:.2f}" if name in found else "-"
                          for found in panel.values())] for name in names])]
    if config.run.quick:
        lines += ["", "A --quick smoke run: few trips and iterations; no conclusions."]
    return study.finish({"experiment": "routes-panel", "quick": config.run.quick,
                         "panel": panel}, ["# routes-panel", "", *lines], lines)


def _short(model: str) -> str:
    """A ceiling row's name without the details that differ between cells."""
    return ("best single vector" if model.startswith("best single") else
            "oracle" if model.startswith("oracle") else model)
