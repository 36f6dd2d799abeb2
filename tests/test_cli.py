"""The `mimetic` command: help, listings, errors, and options generated from configs."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from mimetic.cli import TABLES, main
from mimetic.registry import BENCHMARKS, EXPERIMENTS, TRAINERS


def test_help_lists_every_command_and_registered_name(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for word in ("run EXPERIMENT", "train ALGO", "bench NAME"):
        assert word in out
    for name in (*EXPERIMENTS, *TRAINERS, *BENCHMARKS):
        assert name in out


def test_run_list_names_the_experiments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--list"]) == 0
    out = capsys.readouterr().out
    assert "quickstart" in out and "irl-gridworld" in out


def test_unknown_experiment_is_an_error_that_names_the_choices(
        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "no-such-thing"]) == 2
    err = capsys.readouterr().err
    assert "no-such-thing" in err and "quickstart" in err


def test_unknown_command_is_an_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fly"]) == 2
    assert "fly" in capsys.readouterr().err


def test_experiment_help_shows_options_from_the_config_dataclass(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["run", "irl-gridworld", "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    for flag in ("--size", "--slip", "--num-demos", "--seed", "--maxent.variant"):
        assert flag in out
    assert "Cells per side" in out  # the field's docstring became its help


def test_every_registered_entry_loads_its_config_and_run_function() -> None:
    for table in (EXPERIMENTS, TRAINERS, BENCHMARKS):
        for name, entry in table.items():
            config = entry.load_config()
            assert callable(entry.load_run()), name
            assert hasattr(config, "__dataclass_fields__"), name


def test_train_maxent_writes_a_run_directory(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "maxent-irl", "--size", "6", "--macrocells", "3", "--horizon", "8",
                 "--num-demos", "10", "--algorithm.max-iterations", "20", "--out-root",
                 str(tmp_path), "--no-progress"]) == 0
    (run,) = tmp_path.iterdir()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["num_demos"] == 10
    assert summary["metrics"]["iterations"] <= 20
    config = json.loads((run / "config.json").read_text())
    assert config["world"]["size"] == 6
    for name in ("metrics.csv", "summary.md", "plots/rewards.png", "plots/log_likelihood.png",
                 "artifacts/reward.npz", "report.html"):
        assert (run / name).is_file(), name
    out = capsys.readouterr().out
    assert "run directory:" in out and f"report: {run / 'report.html'}" in out
    assert 'data-key="metrics.iterations"' in (run / "report.html").read_text()


def test_train_apprenticeship_from_a_saved_demonstration_file(tmp_path: Path) -> None:
    from mimetic.tabular.gridworld import gridworld
    from mimetic.tabular.sampling import demonstrations

    mdp = gridworld(size=6, macrocells=3, horizon=8)
    path = demonstrations(mdp, 7, seed=3).save(tmp_path / "demos.npz")
    assert main(["train", "apprenticeship", "--size", "6", "--macrocells", "3", "--horizon",
                 "8", "--demos", str(path), "--out-root", str(tmp_path / "runs"),
                 "--no-progress"]) == 0
    (run,) = (tmp_path / "runs").iterdir()
    summary = json.loads((run / "summary.json").read_text())
    assert summary["num_demos"] == 7
    assert summary["metrics"]["final_margin"] >= 0


def test_console_script_is_installed() -> None:
    result = subprocess.run([sys.executable, "-m", "mimetic.cli", "--version"],
                            capture_output=True, text=True, check=True)
    assert result.stdout.startswith("mimetic ")


@dataclass(frozen=True)
class _ProbeConfig:
    """A run that fails after its directory exists."""

    out_root: str = "runs"
    """Folder of the run directory."""
    fail: bool = True
    """Raise a ValueError after writing config.json."""


class _ProbeEntry:
    summary = "probe"

    def load_config(self) -> _ProbeConfig:
        return _ProbeConfig()

    def load_run(self) -> Any:
        def run(config: _ProbeConfig) -> Path:
            from mimetic.reporting.runs import RunDirectory

            run_dir = RunDirectory.create("probe", config.out_root)
            run_dir.write_config(config)
            if config.fail:
                raise ValueError("horizon: expected >= 1, got 0")
            run_dir.write_summary({"value": 1})
            return run_dir.path
        return run


def test_a_failed_run_is_marked_failed_and_reported_in_two_lines(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setitem(EXPERIMENTS, "probe", _ProbeEntry())  # type: ignore[arg-type]
    monkeypatch.delenv("MIMETIC_DEBUG", raising=False)
    assert main(["run", "probe", "--out-root", str(tmp_path)]) == 2
    error = capsys.readouterr().err
    (folder,) = tmp_path.iterdir()
    assert json.loads((folder / "summary.json").read_text()) == {
        "status": "failed", "error": "ValueError: horizon: expected >= 1, got 0"}
    assert "horizon: expected >= 1, got 0" in error and f"{folder} marked failed" in error
    assert "Traceback" not in error and "--debug shows the traceback" in error
    assert main(["run", "probe", "--out-root", str(tmp_path / "ok"), "--no-fail"]) == 0
    (done,) = (tmp_path / "ok").iterdir()
    assert json.loads((done / "summary.json").read_text()) == {"value": 1}


def test_debug_shows_the_traceback(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(EXPERIMENTS, "probe", _ProbeEntry())  # type: ignore[arg-type]
    monkeypatch.delenv("MIMETIC_DEBUG", raising=False)
    with pytest.raises(ValueError, match="horizon: expected >= 1"):
        main(["run", "probe", "--debug", "--out-root", str(tmp_path)])
    (folder,) = tmp_path.iterdir()
    assert json.loads((folder / "summary.json").read_text())["status"] == "failed"


@pytest.mark.parametrize("args, problem, fix", [
    (["--algorithm.max-iterations", "0"], "--algorithm.max-iterations: expected >= 1, got 0",
     None),
    (["--iterations", "3"], "unrecognized options: --iterations, 3",
     "did you mean --algorithm.max-iterations INT?"),
    (["--algorithm.max-iterations", "abc"], "invalid literal for int()",
     "expected --algorithm.max-iterations INT"),
])
def test_option_errors_are_two_lines_naming_the_problem_and_the_fix(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], problem: str,
        fix: str | None) -> None:
    assert main(["train", "maxent-irl", "--out-root", str(tmp_path), *args]) == 2
    error = capsys.readouterr().err
    first, second = error.strip().splitlines()
    assert first.startswith("mimetic train maxent-irl: ") and problem in first
    assert "mimetic train maxent-irl --help lists every option" in second
    if fix is not None:
        assert second.startswith(fix)
    assert not any(c in error for c in "\u256d\u2502\u2500")  # no box drawn
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize("command, name", [(c, n) for c, (_, table) in TABLES.items()
                                           for n in table])
def test_help_texts_show_no_rst_markup(command: str, name: str,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main([command, name, "--help"])
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert "--help" in text
    for markup in ("``", ":class:", ":func:", ":meth:", ":data:", ":attr:", ":mod:"):
        assert markup not in text, (command, name, markup)
