"""HTML reports: what they hold, checked in the file and in a real headless browser."""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from mimetic.cli import main
from mimetic.evaluation.video import write_video
from mimetic.reporting.html import (
    ReportError,
    comparison_report,
    flatten,
    format_value,
    read_run,
    run_report,
    write_comparison_report,
    write_run_report,
)
from mimetic.reporting.runs import RunDirectory

sys.path.insert(0, str(Path(__file__).parent))
from report_check import report_problems

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


def _make_run(root: Path, name: str, learning_rate: float, *, video: bool = True) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    run = RunDirectory.create(name, root=root)
    run.tensorboard = False
    run.write_config({"seed": 0, "algorithm": {"learning_rate": learning_rate, "steps": 5}})
    for step in range(5):
        run.log("train", step, loss=1.0 / (step + 1) * learning_rate, accuracy=step / 5)
    run.log("eval", 4, mean_return=-3.5)
    run.close()
    figure, axis = plt.subplots()
    axis.plot([0, 1], [1, 0])
    figure.savefig(run.plot_path("loss"))
    figure.savefig(run.plot_path("extra"))
    plt.close(figure)
    if video:
        frames = np.zeros((12, 32, 32, 3), np.uint8)
        frames[:, 8:24, :, 0] = np.linspace(0, 255, 12, dtype=np.uint8)[:, None, None]
        write_video(frames, run.file("videos/rollout.mp4"), fps=10)
    summary = {"experiment": name, "num_demos": 10, "converged": False, "note": "x < y & z",
               "returns": [1.5, -2.25, 3.0], "long": list(range(40)),
               "methods": {"bc": {"mean": -3.5, "ci": [-4.0, -3.0], "episodes": 50},
                           "dagger": {"mean": -1.25 * learning_rate, "ci": [-2.0, -0.5],
                                      "episodes": 50, "significant": True}}}
    run.write_summary(summary)
    run.write_markdown(f"# {name}\n\nA test run.\n\n| method | mean |\n|---|---|\n"
                       "| bc | -3.5 |\n\n![loss](plots/loss.png)\n")
    return run.path


def test_flatten_and_format() -> None:
    leaves = dict(flatten({"a": {"b": 1, "c": [1, 2]}, "d": [{"e": 0.5}]}))
    assert leaves == {"a.b": 1, "a.c": [1, 2], "d.0.e": 0.5}
    assert format_value(0.123456789) == "0.123457" and format_value(True) == "true"
    assert format_value([1, 2.5]) == "1, 2.5"
    assert format_value(list(range(40))) == "40 values, mean 19.5, range [0, 39]"


def test_run_report_is_self_contained_and_holds_every_part(tmp_path: Path) -> None:
    path = _make_run(tmp_path, "probe", 0.1)
    page = run_report(path)
    assert "src=\"data:image/png;base64," in page and "src=\"data:video/mp4;base64," in page
    assert 'src="plots/' not in page and "http" not in page.split("<body>")[1].lower()
    assert "x &lt; y &amp; z" in page  # escaped
    assert '"learning_rate": 0.1' in page and '"mimetic":' in page  # config and provenance
    assert "<h2>probe</h2>" in page and "A test run." in page  # summary.md under the h1
    assert page.count("extra.png") == 1 and "loss.png</figcaption>" not in page  # no repeats
    assert write_run_report(path) == path / "report.html"


def test_a_failed_or_incomplete_run_still_gets_a_report(tmp_path: Path) -> None:
    folder = tmp_path / "failed"
    folder.mkdir()
    (folder / "config.json").write_text('{"seed": 1}')
    (folder / "summary.json").write_text('{"status": "failed", "error": "ValueError: bad"}')
    page = run_report(folder)
    assert 'id="status">failed</span>: ValueError: bad' in page
    (folder / "summary.json").write_text('{"status": ')  # damaged
    record = read_run(folder)
    assert record.status == "incomplete"
    assert any("summary.json is unreadable" in p for p in record.problems)
    assert "summary.json is unreadable" in run_report(folder)
    with pytest.raises(ReportError, match="not a run directory"):
        read_run(tmp_path / "missing")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ReportError, match=f"{empty}: neither summary.json nor config.json"):
        read_run(empty)


def test_videos_beyond_the_budget_are_linked_not_embedded(tmp_path: Path) -> None:
    path = _make_run(tmp_path, "probe", 0.1)
    page = run_report(path, max_embedded_bytes=10)
    assert "data:video/mp4" not in page and 'href="videos/rollout.mp4"' in page


def test_comparison_marks_differing_rows(tmp_path: Path) -> None:
    first, second = _make_run(tmp_path, "a", 0.1), _make_run(tmp_path, "b", 0.2, video=False)
    page = comparison_report([first, second])
    assert 'data-key="0:methods.dagger.mean"' in page and 'data-key="1:methods.dagger.mean"' in page
    assert "algorithm.learning_rate" in page and "<th>seed</th>" not in page  # only differing


def test_runs_with_different_keys_compare_without_a_traceback(tmp_path: Path) -> None:
    """Two runs whose summaries hold different rows (e.g. other --horizons) compare: a value
    one run lacks is an empty cell, never a JSON error."""
    first = _make_run(tmp_path, "a", 0.1, video=False)
    second = _make_run(tmp_path, "b", 0.2, video=False)
    extra = json.loads((second / "summary.json").read_text())
    extra["rows"] = [{"horizon": 400, "bc_regret": 3.0}]
    (second / "summary.json").write_text(json.dumps(extra))
    config = json.loads((second / "config.json").read_text())
    config["horizons"] = [25, 400]
    (second / "config.json").write_text(json.dumps(config))
    page = comparison_report([first, second])
    assert 'data-key="1:rows.0.horizon"' in page and 'data-key="0:rows.0.horizon"' in page
    assert "horizons" in page


def test_a_figure_outside_plots_is_embedded_too(tmp_path: Path) -> None:
    run = _make_run(tmp_path, "figures", 0.1, video=False)
    shutil.copy(run / "plots" / "loss.png", run / "root_figure.png")
    assert report_problems(run) == []
    assert "root_figure.png" in run_report(run)


def test_the_check_catches_markdown_that_does_not_render_as_written(tmp_path: Path) -> None:
    from mimetic.reporting.tables import escape, markdown_table

    run = _make_run(tmp_path, "text", 0.1, video=False)
    raw = "fitted where epsilon*T <= 1 ... epsilon*T is small"
    (run / "summary.md").write_text(f"# text\n\n{raw}\n")
    assert any("epsilon*T <= 1" in p for p in report_problems(run))  # italics ate the stars
    table = markdown_table(["eps*T", "a|b"], [["x_1 * y", "<b>bold?</b>"]])
    (run / "summary.md").write_text("\n".join(["# text", "", escape(raw), "", *table]) + "\n")
    assert report_problems(run) == []


def test_report_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    first, second = _make_run(tmp_path, "a", 0.1), _make_run(tmp_path, "b", 0.2)
    assert main(["report", str(first)]) == 0
    assert (first / "report.html").is_file()
    out = tmp_path / "cmp" / "both.html"
    assert main(["report", str(first), str(second), "--out", str(out)]) == 0
    assert out.is_file() and f"report: {out}" in capsys.readouterr().out
    assert main(["report", str(tmp_path / "nope")]) == 2
    assert "not a run directory" in capsys.readouterr().err
    assert main(["report", "--out", str(out)]) == 2
    assert main(["report", str(first), "--bogus"]) == 2


# ----------------------------------------------------------------- in a real browser
def _browser() -> Any:
    if not Path(CHROMIUM).exists():
        if os.environ.get("MIMETIC_REQUIRE_BROWSER"):
            pytest.fail(f"{CHROMIUM} is missing; CI installs Debian's chromium package")
        pytest.skip("no chromium here (apt install chromium); CI installs it and runs this")
    from playwright.sync_api import sync_playwright

    return sync_playwright()


def _open(pw: Any, page_path: Path) -> tuple[Any, Any, list[str]]:
    browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox",
                                                                  "--disable-gpu"])
    page = browser.new_page()
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("requestfailed", lambda r: errors.append(f"failed to load {r.url[:80]}"))
    page.goto(page_path.as_uri())
    page.wait_for_load_state("load")
    return browser, page, errors


def _expect(cell: str, value: Any, where: str) -> None:
    if isinstance(value, bool) or value is None:
        assert cell == json.dumps(value), where
    elif isinstance(value, (int, float)):
        assert math.isclose(float(cell), value, rel_tol=1e-5, abs_tol=1e-12), where
    elif isinstance(value, list) and len(value) <= 12:
        assert [c.strip() for c in cell.split(",")] == [format_value(v) for v in value], where
    elif isinstance(value, list):
        assert cell.startswith(f"{len(value)} values"), where
    else:
        assert cell == str(value), where


def _media_loaded(page: Any) -> None:
    images = page.evaluate("[...document.images].map(i => [i.alt, i.complete, i.naturalWidth])")
    assert images and all(done and width > 0 for _, done, width in images), images
    page.wait_for_function("[...document.querySelectorAll('video')].every("
                           "v => v.readyState >= 2 || v.error)", timeout=20_000)
    videos = page.evaluate("[...document.querySelectorAll('video')].map("
                           "v => [v.readyState, v.error && v.error.code, v.videoWidth])")
    assert all(ready >= 2 and error is None and width == 32 for ready, error, width in videos), \
        videos
    return None


def test_report_in_a_real_browser(tmp_path: Path) -> None:
    path = _make_run(tmp_path, "probe", 0.1)
    report = write_run_report(path)
    summary = json.loads((path / "summary.json").read_text())
    with _browser() as pw:
        browser, page, errors = _open(pw, report)
        try:
            cells = dict(page.evaluate(
                "[...document.querySelectorAll('td[data-key]')].map("
                "c => [c.dataset.key, c.textContent])"))
            leaves = dict(flatten(summary))
            assert set(leaves) <= set(cells), sorted(set(leaves) - set(cells))
            for key, value in leaves.items():
                _expect(cells[key], value, key)
            assert page.text_content("#status") == "ok"
            _media_loaded(page)
            assert page.evaluate("document.querySelectorAll('video').length") == 1
            assert errors == []
        finally:
            browser.close()


def test_comparison_in_a_real_browser(tmp_path: Path) -> None:
    runs = [_make_run(tmp_path, "a", 0.1), _make_run(tmp_path, "b", 0.2)]
    report = write_comparison_report(runs, tmp_path / "compare.html")
    with _browser() as pw:
        browser, page, errors = _open(pw, report)
        try:
            cells = dict(page.evaluate(
                "[...document.querySelectorAll('td[data-key]')].map("
                "c => [c.dataset.key, c.textContent])"))
            for index, run in enumerate(runs):
                summary = json.loads((run / "summary.json").read_text())
                for key, value in flatten(summary):
                    _expect(cells[f"{index}:{key}"], value, f"run {index}: {key}")
            differing = page.evaluate("[...document.querySelectorAll('tr.differs th')]"
                                      ".map(t => t.textContent)")
            assert "methods.dagger.mean" in differing and "num_demos" not in differing
            _media_loaded(page)
            assert errors == []
        finally:
            browser.close()
