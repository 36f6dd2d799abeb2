"""The dmp-lasa experiment end to end on two shapes."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from mimetic.experiments.dmp_lasa import QUICK_SHAPES, DmpLasaStudyConfig, run
from mimetic.reporting.study import RunOptions


def test_run_reports_per_shape_errors_and_draws_the_gallery(tmp_path: Path) -> None:
    path = run(DmpLasaStudyConfig(shapes=("Angle", "Line"),
                             run=RunOptions(out_root=str(tmp_path), progress=False)))
    summary = json.loads((path / "summary.json").read_text())
    assert set(summary["shapes"]) == {"Angle", "Line"}
    assert summary["demonstrations"] == 14
    for metrics in summary["shapes"].values():
        assert 0 < metrics["rmse"] < 0.5 and 0 < metrics["dtw"] < 0.5  # LASA spans ~50 units
    for plot in summary["plots"]:
        assert (path / plot).stat().st_size > 5000
    assert "| Angle |" in (path / "summary.md").read_text()
    assert "plots/promp.png" in summary["plots"]
    promp = summary["promp"]
    assert promp["promp_mean_error"] < 0.5 and promp["promp_start_error"] < 0.05
    assert 0.5 < promp["promp_coverage_95"] <= 1.0  # held out: below the nominal 95%
    arm = summary["arm_tracking"]
    assert arm["shape"] == "Angle" and 0 < arm["max_error_m"] < 5e-3


def test_unknown_shapes_are_rejected_with_the_list(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="unknown LASA shape 'Circle'"):
        run(DmpLasaStudyConfig(shapes=("Circle",),
                          run=RunOptions(out_root=str(tmp_path), progress=False)))


def test_the_arm_needs_mujoco_and_says_so_before_anything_is_written(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "mujoco" else real(name, *a))
    with pytest.raises(ModuleNotFoundError, match=r"extra 'mujoco'.*--no-arm"):
        run(DmpLasaStudyConfig(shapes=("Angle",),
                          run=RunOptions(out_root=str(tmp_path), progress=False)))
    assert list(tmp_path.iterdir()) == []


def test_the_cli_names_the_missing_extra_in_two_lines(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    import importlib.util

    from mimetic.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "mujoco" else real(name, *a))
    monkeypatch.delenv("MIMETIC_DEBUG", raising=False)
    assert main(["run", "dmp-lasa", "--shapes", "Angle", "--out-root", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    assert "pip install 'mimetic[mujoco]', or pass --no-arm" in error
    assert "Traceback" not in error and len(error.strip().splitlines()) == 2


def test_a_resumed_run_fits_only_the_missing_shape(tmp_path: Path) -> None:
    config = DmpLasaStudyConfig(shapes=("Angle", "Multi_Models_1"), dtw_points=20, arm=False,
                           run=RunOptions(workers=2, out_root=str(tmp_path), progress=False))
    path = run(config)
    first = json.loads((path / "summary.json").read_text())
    assert first["cells"] == {"loaded": 0, "computed": 2}
    (path / "summary.json").unlink()
    (path / "cells" / "shape-Multi-Models-1.pkl").unlink()
    assert run(replace(config, run=RunOptions(resume=str(path), progress=False))) == path
    second = json.loads((path / "summary.json").read_text())
    assert second["cells"] == {"loaded": 1, "computed": 1}
    assert second["shapes"] == first["shapes"]
    assert second["mean_rmse"] == first["mean_rmse"]


def test_quick_fits_three_shapes_once() -> None:
    quick = DmpLasaStudyConfig(run=RunOptions(quick=True)).effective()
    assert quick.shapes == QUICK_SHAPES and quick.effective() == quick
    named = DmpLasaStudyConfig(shapes=("Line", "Angle", "Sine", "Worm"),
                          run=RunOptions(quick=True)).effective()
    assert named.shapes == ("Line", "Angle", "Sine")
