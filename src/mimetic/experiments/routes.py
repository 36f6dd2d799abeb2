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
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np

from mimetic.core.configs import check_choices
from mimetic.reporting.runs import RunDirectory
from mimetic.routes.action import ActionRouteConfig
from mimetic.routes.max_margin import MaxMarginConfig
from mimetic.routes.maxent import MaxEntRouteConfig
from mimetic.routes.source import load_network

MODELS = ("Time-based", "Max Margin", "Action", "Action (Cost)", "MaxEnt")


@dataclass(frozen=True)
class RoutesConfig:
    """The route table: network, trips and the five models."""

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
    statistics of MaxEnt against each model; with 2 or more seeds in all (seed included) the
    run reports paired differences with 95% intervals over the seeds."""
    ceiling_mixtures: int = 5
    """Mixtures a c_1 + (1 - a) c_2 of the true costs tried for the best-single-vector
    ceiling (0: no such row)."""
    maxent: MaxEntRouteConfig = field(default_factory=MaxEntRouteConfig)
    """MaxEnt training."""
    action: ActionRouteConfig = field(default_factory=ActionRouteConfig)
    """Action model training."""
    max_margin: MaxMarginConfig = field(default_factory=MaxMarginConfig)
    """Max Margin training."""
    seed: int = 0
    """Seed of the trips and the split."""
    out_root: str | None = None
    """Folder that receives the run directory."""
    progress: bool = True
    """Show progress bars."""
    workers: int = 0
    """Worker processes that score the test trips (0: one per CPU core of this process)."""

    def __post_init__(self) -> None:
        check_choices(self)
        if self.workers < 0:
            raise ValueError(f"workers: expected >= 0 (0: one per core), got {self.workers}")
        if self.synthetic_size < 3 or self.test_trips < 0 or self.maps < 0:
            raise ValueError(f"synthetic_size, test_trips, maps: expected >= 3, >= 0, >= 0; got "
                             f"{self.synthetic_size}, {self.test_trips}, {self.maps}")


def _chunks(count: int, workers: int) -> list[np.ndarray]:
    """Contiguous index pieces: one when ``workers <= 1``, else four per worker."""
    pieces = 1 if workers <= 1 else min(count, 4 * workers)
    return [piece for piece in np.array_split(np.arange(count), max(pieces, 1)) if piece.size]


def _cheapest_job(job: tuple[Any, np.ndarray, np.ndarray, np.ndarray]
                  ) -> list[np.ndarray | None]:
    from mimetic.routes.trips import cheapest_routes

    graph, origins, destinations, bounds = job
    return cheapest_routes(graph, origins, destinations, bounds=bounds)


def _cheapest(network: Any, segment_cost: np.ndarray, turn_cost: np.ndarray,
              routes: list[np.ndarray], workers: int = 1) -> list[np.ndarray]:
    """Each trip's cheapest route under the costs; the demonstrated route's cost bounds each
    search (the same cheapest cost, a few times faster), on ``workers`` processes."""
    from mimetic.core.executor import map_jobs
    from mimetic.routes.trips import route_costs, segment_graph

    graph = segment_graph(network, segment_cost, turn_cost)
    origins = np.array([r[0] for r in routes], dtype=np.int64)
    destinations = np.array([r[-1] for r in routes], dtype=np.int64)
    bounds = route_costs(graph, routes)
    pieces = _chunks(len(routes), workers)
    found = map_jobs(_cheapest_job, [(graph, origins[p], destinations[p], bounds[p])
                                     for p in pieces], workers, "routes", progress=False)
    return _every([route for part in found for route in part])


def _action_job(job: tuple[Any, np.ndarray, list[np.ndarray], bool]
                ) -> tuple[list[np.ndarray | None], np.ndarray | None]:
    from mimetic.routes.action import score_action_routes

    network, w, routes, predict = job
    return score_action_routes(network, w, np.array([r[0] for r in routes]),
                               np.array([r[-1] for r in routes]), routes, predict=predict)


def _score_action(network: Any, w: np.ndarray, routes: list[np.ndarray], workers: int,
                  predict: bool = True) -> tuple[list[np.ndarray], np.ndarray]:
    """The Action row: most probable routes (when ``predict``) and the demonstrated routes'
    log-probabilities, trips grouped by destination (one cost-to-go each) over ``workers``
    processes."""
    from mimetic.core.executor import map_jobs
    from mimetic.routes.features import route_turns

    route_turns(network, routes)  # a bad route is named by its index here, not in a worker's piece
    destinations = np.array([r[-1] for r in routes], dtype=np.int64)
    unique, inverse = np.unique(destinations, return_inverse=True)
    groups = [np.flatnonzero(np.isin(inverse, piece)) for piece in _chunks(len(unique), workers)]
    results = map_jobs(_action_job, [(network, w, [routes[k] for k in members], predict)
                                     for members in groups], workers, "Action", progress=False)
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


def _fit(network: Any, train: list[np.ndarray], config: RoutesConfig,
         timings: dict[str, float], prefix: str = "") -> _Fitted:
    from mimetic.routes.action import fit_action_model
    from mimetic.routes.max_margin import fit_max_margin
    from mimetic.routes.maxent import fit_maxent

    clock = time.perf_counter()
    margin = fit_max_margin(network, train, config.max_margin, progress=config.progress)
    timings[f"{prefix}max_margin_fit_s"] = time.perf_counter() - clock
    clock = time.perf_counter()
    action = fit_action_model(network, train, config.action, progress=config.progress)
    timings[f"{prefix}action_fit_s"] = time.perf_counter() - clock
    clock = time.perf_counter()
    maxent = fit_maxent(network, train, config.maxent, progress=config.progress)
    timings[f"{prefix}maxent_fit_s"] = time.perf_counter() - clock
    return _Fitted(margin, action, maxent)


def _predict(network: Any, fitted: _Fitted, test: list[np.ndarray], workers: int = 1
             ) -> tuple[dict[str, list[np.ndarray]], dict[str, np.ndarray]]:
    """Each model's route for every test trip, and the probabilistic models' log-probs."""
    from mimetic.routes.maxent import RouteModel, route_log_probabilities

    travel_minutes = network.travel_time_s() / 60.0
    action_routes, action_log_probs = _score_action(network, fitted.action.w, test, workers)
    predictions = {
        "Time-based": _cheapest(network, travel_minutes, np.full(network.num_turns, 1e-6),
                                test, workers),
        "Max Margin": _cheapest(network, *_split_costs(network, fitted.margin.w), test,
                                workers),
        "Action": action_routes,
        "Action (Cost)": _cheapest(network, *_split_costs(network, fitted.action.w), test,
                                   workers),
        "MaxEnt": _cheapest(network, *_split_costs(network, -fitted.maxent.theta), test,
                            workers),
    }
    log_probs = {
        "Action": action_log_probs,
        "MaxEnt": route_log_probabilities(RouteModel.build(network, fitted.maxent.theta), test),
    }
    return predictions, log_probs


def _train_log_probs(network: Any, fitted: _Fitted, train: list[np.ndarray],
                     workers: int = 1) -> dict[str, np.ndarray]:
    """Per-trip log-probabilities of the training routes under the probabilistic models (the
    paper reports them on its training trips)."""
    from mimetic.routes.maxent import RouteModel, route_log_probabilities

    return {"Action": _score_action(network, fitted.action.w, train, workers,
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
              trip_styles: tuple[Any, ...], mixtures: int, workers: int = 1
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
                                   [test[i] for i in members], workers)
            for i, route in zip(members, found, strict=True):
                oracle[i] = route
    predictions = {"oracle: each trip's true style, no noise": oracle}
    detail: dict[str, Any] = {}
    if len(trip_styles) >= 2 and mixtures >= 2:
        first, second = (_unit(np.asarray(s.costs)) for s in trip_styles[:2])
        best: tuple[float, float, list[np.ndarray]] | None = None
        tried = {}
        for a in np.linspace(0.0, 1.0, mixtures):
            routes = _cheapest_true(network, a * first + (1 - a) * second, test, workers)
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
                   workers: int = 1) -> list[np.ndarray]:
    segment, turn = _split_costs(network, costs)
    return _cheapest(network, segment, turn + 1e-6, test, workers)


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
    trips_seconds: float


def _seed_tables(network: Any, trip_config: Any, config: RoutesConfig,
                 timings: dict[str, float]) -> _SeedRun:
    """Trips of ``trip_config.seed``, every fit and the three tables; the per-trip matched
    shares of each table's models in ``shares[table][model]``."""
    from mimetic.core.executor import worker_count
    from mimetic.routes.trips import generate_trips

    clock = time.perf_counter()
    trips = generate_trips(network, trip_config)
    trips_seconds = time.perf_counter() - clock
    train_index = np.flatnonzero(trips.train)
    test_index = np.flatnonzero(~trips.train)
    if config.test_trips:
        pick = np.random.default_rng(trip_config.seed + 1).choice(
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
    pooled = _fit(network, train, config, timings)
    clock = time.perf_counter()
    workers = worker_count(config.workers)
    predictions, log_probs = _predict(network, pooled, test, workers)
    pooled_rows = _rows(network, test, predictions, log_probs, test_styles, shares["pooled"])
    _attach_train(pooled_rows, {k: [v] for k, v in
                                _train_log_probs(network, pooled, train, workers).items()})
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
            fitted = _fit(network, own, config, timings, prefix=f"{name}_")
            per_style_costs[name] = fitted.costs
            clock = time.perf_counter()
            routes, logs = _predict(network, fitted, [test[i] for i in members], workers)
            for model, found in routes.items():
                for i, route in zip(members, found, strict=True):
                    merged[model][i] = route
            for model, values in logs.items():
                merged_log[model][members] = values
            for model, values in _train_log_probs(network, fitted, own, workers).items():
                train_logs[model].append(values)
            timings[f"{name}_predict_s"] = time.perf_counter() - clock
        per_style_rows = _rows(network, test, merged, merged_log, test_styles,
                               shares["per_style"])
        _attach_train(per_style_rows, train_logs)

    clock = time.perf_counter()
    ceilings, ceiling_detail = _ceilings(network, test, test_styles, trip_config.styles,
                                         config.ceiling_mixtures, workers)
    timings["ceilings_s"] = time.perf_counter() - clock
    ceiling_rows = _rows(network, test, ceilings, {}, test_styles, shares["ceilings"])
    return _SeedRun(trips, train, test, test_styles, pooled, predictions, pooled_rows,
                    per_style_rows, ceiling_rows, ceiling_detail, per_style_costs, shares,
                    trips_seconds)


def _paired(seed_shares: dict[int, dict[str, dict[str, np.ndarray]]]) -> dict[str, Any]:
    """MaxEnt minus each other model, per table: the per-seed mean paired difference of %
    matching (the same test trips), and their mean over seeds with a 95% Student-t interval
    over the seeds; an order is claimed only where the interval excludes zero."""
    from scipy import stats

    out: dict[str, Any] = {}
    first = next(iter(seed_shares.values()))
    for table in ("per_style", "pooled"):
        if not first.get(table):
            continue
        rows = {}
        for other in first[table]:
            if other == "MaxEnt":
                continue
            per_seed = {seed: float(100.0 * np.mean(shares[table]["MaxEnt"]
                                                    - shares[table][other]))
                        for seed, shares in seed_shares.items()}
            values = np.array(list(per_seed.values()))
            mean = float(values.mean())
            half = float(stats.t.ppf(0.975, len(values) - 1) * values.std(ddof=1)
                         / np.sqrt(len(values)))
            verdict = ("MaxEnt better" if mean - half > 0 else
                       f"{other} better" if mean + half < 0 else "no order (interval holds 0)")
            rows[other] = {"per_seed": {str(k): v for k, v in per_seed.items()},
                           "mean": mean, "ci95": [mean - half, mean + half],
                           "verdict": verdict}
        out[table] = rows
    return out


def run(config: RoutesConfig) -> Path:
    """Build the tables; returns the run directory."""
    from mimetic.routes.network import FEATURE_NAMES
    from mimetic.routes.trips import TripConfig

    run_dir = RunDirectory.create("routes", config.out_root)
    run_dir.write_config(config)
    timings: dict[str, float] = {}
    clock = time.perf_counter()
    network = load_network(config.network, config.synthetic_size, config.seed)
    timings["network_s"] = time.perf_counter() - clock
    trip_config = TripConfig(trips=config.trips, min_segments=config.min_segments,
                             train_share=config.train_share, style_shares=config.style_shares,
                             noise=config.noise, trips_per_draw=config.trips_per_draw,
                             seed=config.seed, generator=config.generator,
                             maxent_scale=config.maxent_scale)
    clock = time.perf_counter()
    seed_run = _seed_tables(network, trip_config, config, timings)
    timings["trips_s"] = seed_run.trips_seconds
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
            run_dir.log(f"fit_{name}", step, value=value)
    seed_shares = {config.seed: seed_run.shares}
    for extra in config.seeds:
        if extra == config.seed:
            continue
        other = _seed_tables(network, replace(trip_config, seed=extra), config, {})
        seed_shares[extra] = other.shares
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
    plots = [_weights_plot(run_dir, {**weights, "learned": {
        k: v for k, v in unit_learned.items() if k.endswith("(pooled)")}})]
    rng = np.random.default_rng(config.seed + 2)
    for k, index in enumerate(rng.choice(len(test), size=min(config.maps, len(test)),
                                         replace=False)):
        plots.append(_map(run_dir, network, test[index],
                          {name: predictions[name][index] for name in MODELS}, k,
                          credit=config.network == "coquimbo"))
    summary: dict[str, Any] = {
        "experiment": "routes", "network": config.network,
        "segments": network.num_segments, "turns": network.num_turns,
        "trips": len(trips.routes), "train_trips": len(train), "test_trips": len(test),
        "styles": style_names,
        "trip_config": asdict(trip_config),  # every generator setting, styles' costs included
        "table": rows, "table_kind": "per style" if per_style_rows is not None else "pooled",
        "pooled_table": pooled_rows, "ceilings": ceiling_rows, **ceiling_detail,
        "generator_seeds": sorted(seed_shares), "paired_maxent_minus": paired,
        "weights": weights, "timings": timings,
        "plots": [str(p.relative_to(run_dir.path)) for p in plots]}
    run_dir.write_summary(summary)
    run_dir.close()
    lines = ["# routes", "",
             f"{network.num_segments} segments, {len(train)} training and {len(test)} test "
             f"trips, styles {' / '.join(style_names)} in shares "
             f"{' / '.join(f'{s:g}' for s in config.style_shares)}.", ""]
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
                  "(95% Student-t interval over the seeds):", "",
                  "| table | model | mean | 95% interval | order |", "|---|---|---|---|---|"]
        for table, found in paired.items():
            for model, row in found.items():
                low, high = row["ci95"]
                lines.append(f"| {table.replace('_', ' ')} | {model} | {row['mean']:+.2f} | "
                             f"[{low:+.2f}, {high:+.2f}] | {row['verdict']} |")
    lines += [""] + [f"![{Path(p).stem}]({p})" for p in summary["plots"]]
    run_dir.write_markdown("\n".join(lines) + "\n")
    print("\n".join(lines[4:]).split("\n![")[0])
    return run_dir.path


def _markdown_table(rows: list[dict[str, Any]], styles: list[str]) -> list[str]:
    present = sorted(rows[0]["matching_by_style"]) if rows else []
    head = " | ".join(f"% {styles[k]}" for k in present)
    lines = [f"| model | % matching | % > 90% match | log prob (test) | log prob (train) | "
             f"{head} |", "|---|---|---|---|---|" + "---|" * len(present)]
    for row in rows:
        low, high = row["above_90_interval"]
        log_prob = ("N/A" if row["log_prob"] is None
                    else f"{row['log_prob']:.2f} +/- {row['log_prob_ci95']:.2f}")
        by_style = " | ".join(f"{row['matching_by_style'][k]:.1f}" for k in present)
        train = row.get("log_prob_train")
        lines.append(f"| {row['model']} | {row['matching']:.2f} +/- {row['matching_ci95']:.2f}"
                     f" | {row['above_90']:.2f} ({low:.1f}-{high:.1f}) | {log_prob} | "
                     f"{'N/A' if train is None else f'{train:.2f}'} | {by_style} |")
    return lines


def _weights_plot(run_dir: RunDirectory, weights: dict[str, Any]) -> Path:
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
    path = run_dir.plot_path("weights")
    figure.savefig(path, dpi=120)
    plt.close(figure)
    return path


def _map(run_dir: RunDirectory, network: Any, demonstrated: np.ndarray,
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
    path = run_dir.plot_path(f"map_{index + 1}")
    figure.savefig(path, dpi=110)
    plt.close(figure)
    return path


# ------------------------------------------------------------------------ generator panel
@dataclass(frozen=True)
class RoutesPanelConfig:
    """The generator panel: how each model fares when the trips come from perturbed
    shortest paths or from the MaxEnt model, with one driver style or the mixture."""

    routes: RoutesConfig = field(default_factory=lambda: RoutesConfig(
        network="synthetic", synthetic_size=16, trips=1500, per_style=False, maps=0))
    """The route table's settings for every cell (generator and style_shares are set per
    cell; per_style is not used: each cell is one pooled table with its ceilings)."""
    single_style: tuple[float, ...] = (1.0, 0.0)
    """style_shares of the one-style cells."""


def run_panel(config: RoutesPanelConfig) -> Path:
    """``mimetic run routes-panel``: four cells, one table of % matching with the oracle and
    the best single vector per cell."""
    base = config.routes
    if base.generator != "perturbed" or base.maps or base.seeds:
        raise ValueError("routes-panel runs both generators in its cells and one fit per cell "
                         "without maps: leave --routes.generator, --routes.maps and "
                         "--routes.seeds at their defaults (use `mimetic run routes` for them)")
    run_dir = RunDirectory.create("routes-panel", base.out_root)
    run_dir.write_config(config)
    network = load_network(base.network, base.synthetic_size, base.seed)
    from mimetic.routes.trips import TripConfig

    cells: dict[str, dict[str, float]] = {}
    for generator in ("perturbed", "maxent"):
        for label, shares in (("one style", config.single_style),
                              ("mixture", base.style_shares)):
            cell = replace(base, generator=generator, style_shares=shares, per_style=False)
            trip_config = TripConfig(trips=cell.trips, min_segments=cell.min_segments,
                                     train_share=cell.train_share, style_shares=shares,
                                     noise=cell.noise, trips_per_draw=cell.trips_per_draw,
                                     seed=cell.seed, generator=generator,
                                     maxent_scale=cell.maxent_scale)
            result = _seed_tables(network, trip_config, cell, {})
            cells[f"{generator}, {label}"] = {
                _short(row["model"]): row["matching"]
                for row in result.pooled_rows + result.ceiling_rows}
    names = list(next(iter(cells.values())))
    lines = ["# routes-panel", "",
             f"% matching on {base.network} ({base.trips} trips per cell, seed {base.seed}); "
             "each cell one pooled fit per model.", "",
             "| model | " + " | ".join(cells) + " |", "|---|" + "---|" * len(cells)]
    for name in names:
        lines.append(f"| {name} | " + " | ".join(
            f"{found[name]:.2f}" if name in found else "-" for found in cells.values()) + " |")
    run_dir.write_summary({"experiment": "routes-panel", "cells": cells})
    run_dir.write_markdown("\n".join(lines) + "\n")
    print("\n".join(lines[2:]))
    return run_dir.path


def _short(model: str) -> str:
    """A ceiling row's name without the details that differ between cells."""
    return ("best single vector" if model.startswith("best single") else
            "oracle" if model.startswith("oracle") else model)
