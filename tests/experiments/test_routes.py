"""The routes experiment end to end on a small synthetic city."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mimetic.experiments.routes import MODELS, RoutesStudyConfig, RouteTableConfig, run
from mimetic.reporting.study import RunOptions
from mimetic.routes.action import ActionRouteConfig
from mimetic.routes.max_margin import MaxMarginConfig
from mimetic.routes.maxent import MaxEntRouteConfig


def _city(iterations: int = 10, batch: int = 30, **changes: object) -> dict[str, object]:
    """The 8 x 8 synthetic city with short fits (Action runs half the iterations)."""
    settings: dict[str, object] = dict(
        network="synthetic", synthetic_size=8, trips=120, min_segments=5,
        maxent=MaxEntRouteConfig(iterations=iterations, batch_trips=batch),
        action=ActionRouteConfig(iterations=iterations // 2, batch_trips=batch),
        max_margin=MaxMarginConfig(iterations=iterations, batch_trips=batch), maps=0)
    settings.update(changes)
    return settings


def _small_city(tmp_path: Path, iterations: int = 10, batch: int = 30, workers: int = 1,
                **changes: object) -> RoutesStudyConfig:
    """The small city's route table, run in ``tmp_path``."""
    return RoutesStudyConfig(**_city(iterations, batch, **changes),  # type: ignore[arg-type]
                        run=RunOptions(out_root=str(tmp_path), progress=False,
                                       workers=workers))


def test_the_table_has_every_model_weights_and_maps(tmp_path: Path) -> None:
    config = _small_city(tmp_path, trips=150, maps=2)
    path = run(config)
    summary = json.loads((path / "summary.json").read_text())
    assert [row["model"] for row in summary["table"]] == list(MODELS)
    assert summary["train_trips"] == 30 and summary["test_trips"] == 120
    for row in summary["table"]:
        assert 0 <= row["matching"] <= 100 and 0 <= row["above_90"] <= 100
        assert (row["log_prob"] is not None) == (row["model"] in ("Action", "MaxEnt"))
    learned = set(summary["weights"]["learned"])
    assert {"Max Margin (pooled)", "Action (pooled)", "MaxEnt (pooled)",
            "MaxEnt (hurried)", "MaxEnt (local)"} <= learned
    # the headline table is per style; the pooled one and the ceilings come with it
    assert summary["table_kind"] == "per style"
    assert [row["model"] for row in summary["pooled_table"]] == list(MODELS)
    ceilings = [row["model"] for row in summary["ceilings"]]
    assert ceilings[0] == "oracle: each trip's true style, no noise"
    assert ceilings[1].startswith("best single cost vector between the styles (a = ")
    assert set(summary["mixture_matching"]) == {"0", "0.25", "0.5", "0.75", "1"}
    best = max(summary["mixture_matching"].values())
    assert summary["ceilings"][1]["matching"] == pytest.approx(best)
    for row in summary["table"] + summary["ceilings"]:
        assert set(row["matching_by_style"]) == {"0", "1"}
    for row in summary["table"] + summary["pooled_table"]:  # the paper's training log probs
        assert (row["log_prob_train"] is not None) == (row["model"] in ("Action", "MaxEnt"))
        if row["log_prob_train"] is not None:
            assert row["log_prob_train"] < 0
    assert len(summary["weights"]["features"]) == 22
    trip_config = summary["trip_config"]
    assert trip_config["trips"] == 150 and trip_config["seed"] == 0
    assert [style["name"] for style in trip_config["styles"]] == ["hurried", "local"]
    assert len(trip_config["styles"][0]["costs"]) == 22
    assert len(summary["plots"]) == 3
    for relative in summary["plots"]:
        assert (path / relative).stat().st_size > 0
    assert "| MaxEnt |" in (path / "summary.md").read_text()
    assert summary["cells"] == {"loaded": 0, "computed": 1}
    with pytest.raises(ValueError, match="network"):
        RoutesStudyConfig(network="pittsburgh")  # type: ignore[arg-type]


def test_worker_processes_give_the_same_tables(tmp_path: Path) -> None:
    """Scoring on 2 worker processes (trips split by destination and in pieces) must give the
    table one process gives, figure for figure."""
    tables = []
    for workers in (1, 2):
        config = _small_city(tmp_path / str(workers), iterations=5, workers=workers)
        summary = json.loads((run(config) / "summary.json").read_text())
        tables.append([summary[name] for name in ("table", "pooled_table", "ceilings")])
    assert tables[0] == tables[1]
    with pytest.raises(ValueError, match="workers: expected >= 0"):
        RoutesStudyConfig(run=RunOptions(workers=-1))


def test_one_style_gives_one_table_and_the_oracle_ceiling(tmp_path: Path) -> None:
    config = _small_city(tmp_path, style_shares=(1.0, 0.0), ceiling_mixtures=0)
    summary = json.loads((run(config) / "summary.json").read_text())
    assert [row["model"] for row in summary["ceilings"]] == [
        "oracle: each trip's true style, no noise"]
    assert "mixture_matching" not in summary
    for row in summary["table"]:
        assert set(row["matching_by_style"]) == {"0"}


def test_paired_differences_over_generator_seeds_claim_an_order_only_when_significant(
        tmp_path: Path) -> None:
    config = _small_city(tmp_path, iterations=8, batch=24, seeds=(1, 2), ceiling_mixtures=0)
    path = run(config)
    summary = json.loads((path / "summary.json").read_text())
    assert summary["generator_seeds"] == [0, 1, 2]
    paired = summary["paired_maxent_minus"]
    assert set(paired) == {"per_style", "pooled"}
    for table in paired.values():
        assert set(table) == set(MODELS) - {"MaxEnt"}
        for model, row in table.items():
            low, high = row["ci95"]
            assert set(row["per_seed"]) == {"0", "1", "2"}
            assert low <= row["mean"] <= high
            assert row["mean"] == pytest.approx(sum(row["per_seed"].values()) / 3)
            # Holm over the table's four pairs: an order only where the adjusted p < 0.05
            assert row["family"] == 4 and row["seeds"] == 3
            assert row["p_holm"] >= row["p_value"]
            assert row["significant"] == (row["p_holm"] < 0.05)
            expected = (("MaxEnt better" if row["mean"] > 0 else f"{model} better")
                        if row["significant"] else "no order (not significant)")
            assert row["verdict"] == expected
    assert "paired on the same test trips" in (path / "summary.md").read_text()


def test_two_generator_seeds_give_intervals_but_claim_no_order(tmp_path: Path) -> None:
    config = _small_city(tmp_path, iterations=4, batch=24, seeds=(1,), ceiling_mixtures=0,
                         per_style=False)
    path = run(config)
    summary = json.loads((path / "summary.json").read_text())
    assert summary["cells"] == {"loaded": 0, "computed": 2}
    for row in summary["paired_maxent_minus"]["pooled"].values():
        assert row["verdict"] == "no order claimed (fewer than 3 seeds)"
        assert not row["significant"]
    # a resumed run recomputes only the generator seed whose cell is missing
    (path / "summary.json").unlink()
    (path / "cells" / "generator-seed-1.pkl").unlink()
    resumed = json.loads((run(RoutesStudyConfig(**_city(  # type: ignore[arg-type]
        4, 24, seeds=(1,), ceiling_mixtures=0, per_style=False), run=RunOptions(
        resume=str(path), progress=False))) / "summary.json").read_text())
    assert resumed["cells"] == {"loaded": 1, "computed": 1}
    assert resumed["paired_maxent_minus"] == summary["paired_maxent_minus"]
    assert resumed["table"] == summary["table"]


def test_quick_shrinks_the_table() -> None:
    quick = RoutesStudyConfig(run=RunOptions(quick=True)).effective()
    assert quick.trips == 1500 and quick.test_trips == 300 and quick.maps == 1
    assert quick.maxent.iterations == quick.action.iterations == 10
    assert quick.run.quick and quick.effective() == quick


def test_a_maxent_fit_to_maxent_drawn_routes_of_one_style_matches_the_oracle(
        tmp_path: Path) -> None:
    """Fit correctness: when the drivers choose as the MaxEnt model of one cost does, the
    learned MaxEnt predicts as well as the true cost (within 0.5 points), and the paper's
    ordering of the models appears."""
    config = RoutesStudyConfig(network="synthetic", synthetic_size=16, trips=1500, min_segments=5,
                          style_shares=(1.0, 0.0), generator="maxent", ceiling_mixtures=0,
                          per_style=False, maps=0,
                          run=RunOptions(out_root=str(tmp_path), progress=False),
                          action=ActionRouteConfig(iterations=5, batch_trips=30),
                          max_margin=MaxMarginConfig(iterations=5, batch_trips=30))
    summary = json.loads((run(config) / "summary.json").read_text())
    matching = {row["model"]: row["matching"] for row in summary["table"]}
    oracle = summary["ceilings"][0]["matching"]
    assert abs(matching["MaxEnt"] - oracle) < 0.5
    assert matching["MaxEnt"] > matching["Time-based"] + 10


def test_the_generator_panel_has_four_cells_with_their_oracles(tmp_path: Path) -> None:
    from mimetic.experiments.routes import RoutesPanelStudyConfig, run_panel

    routes = RouteTableConfig(**_city(6, 24, per_style=False))  # type: ignore[arg-type]
    path = run_panel(RoutesPanelStudyConfig(routes=routes, run=RunOptions(
        out_root=str(tmp_path), progress=False, workers=1)))
    summary = json.loads((path / "summary.json").read_text())
    assert summary["cells"] == {"loaded": 0, "computed": 4}
    assert list(summary["panel"]) == ["perturbed, one style", "perturbed, mixture",
                                      "maxent, one style", "maxent, mixture"]
    assert "| oracle |" in (path / "summary.md").read_text()
    with pytest.raises(TypeError, match="routes: expected the table's settings"):
        RoutesPanelStudyConfig(routes=_small_city(tmp_path))
    for cell in summary["panel"].values():
        assert set(MODELS) | {"oracle", "best single vector"} == set(cell)
        assert all(0 <= value <= 100 for value in cell.values())


def test_a_style_without_training_trips_is_refused_not_scored_as_empty(tmp_path: Path) -> None:
    """3% local drivers in 120 trips: generator seed 0 puts both local trips in the test set;
    the per-style table cannot fit their models and says so."""
    with pytest.raises(ValueError, match="style 'local' has 2 test trips but no training trips"):
        run(_small_city(tmp_path, iterations=4, style_shares=(0.97, 0.03), ceiling_mixtures=0))
