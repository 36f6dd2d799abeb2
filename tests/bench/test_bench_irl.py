"""The IRL benchmark runs, and the dense reference computes the same gradient as ours."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from mimetic.bench.dense_reference import dense_maxent_gradient, dense_transitions
from mimetic.bench.irl import IrlBenchConfig, run
from mimetic.irl.maxent import demonstration_statistics, maxent_step
from mimetic.peers import PeerUnavailable
from mimetic.tabular.gridworld import gridworld
from mimetic.tabular.sampling import demonstrations


@pytest.mark.parametrize("slip", [0.0, 0.3])
@pytest.mark.parametrize("variant", ["trajectory", "causal"])
def test_dense_reference_gradient_equals_sparse_gradient(slip: float, variant: str) -> None:
    mdp = gridworld(size=5, slip=slip, macrocells=5, horizon=12, discount=0.95)
    statistics = demonstration_statistics(mdp, demonstrations(mdp, 6, seed=1))
    theta = np.random.default_rng(0).normal(size=mdp.num_features)
    ours = maxent_step(mdp, theta, statistics, variant).gradient  # type: ignore[arg-type]
    dense = dense_maxent_gradient(mdp, dense_transitions(mdp), theta, statistics,
                                  variant)  # type: ignore[arg-type]
    np.testing.assert_allclose(ours, dense, atol=1e-10)


def test_bench_prints_and_saves_every_case(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    path = run(IrlBenchConfig(sizes=(4, 8), horizon=10, repeats=1, num_demos=3,
                              out_root=str(tmp_path)))
    rows = json.loads((path / "summary.json").read_text())["rows"]
    assert len(rows) == 2 * 2 * 2  # sizes x slips x variants
    for row in rows:
        assert row["sparse_seconds"] > 0 and row["dense_seconds"] > 0
        assert row["max_gradient_difference"] < 1e-9
    out = capsys.readouterr().out
    assert "sparse s/it" in out and "dense s/it" in out
    assert (path / "plots" / "seconds_per_iteration.png").is_file()


def test_ours_is_timed_with_one_blas_thread_as_the_reference_is(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """CPU time with two OpenBLAS threads counts their spinning; each library gets one."""
    from threadpoolctl import threadpool_info

    import mimetic.bench.irl as bench

    seen: list[int] = []
    timed = bench._sparse_gradient

    def spy(*args: object) -> np.ndarray:
        seen.extend(pool["num_threads"] for pool in threadpool_info())
        return timed(*args)  # type: ignore[arg-type]

    monkeypatch.setattr(bench, "_sparse_gradient", spy)
    run(IrlBenchConfig(sizes=(4,), slips=(0.3,), horizon=5, repeats=1, num_demos=2,
                       variants=("causal",), dense_max_gb=0.0, out_root=str(tmp_path)))
    assert seen and set(seen) == {1}


def test_bench_skips_the_dense_reference_when_it_would_not_fit(tmp_path: Path) -> None:
    path = run(IrlBenchConfig(sizes=(6,), slips=(0.0,), variants=("causal",), horizon=5,
                              repeats=1, num_demos=2, dense_max_gb=1e-9,
                              out_root=str(tmp_path)))
    (row,) = json.loads((path / "summary.json").read_text())["rows"]
    assert row["dense_seconds"] is None and row["sparse_seconds"] > 0


def test_the_imitation_reference_runs_on_the_same_mdps_and_is_compared(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A stand-in interpreter answers for imitation (not installed here): it checks that it
    was handed the MDP files and reports fixed timings, which the table must divide."""
    import stat
    import sys

    fake = tmp_path / "fake-python"
    fake.write_text(f"""#!/bin/sh
if [ "$1" = "-c" ]; then exit 0; fi  # mimetic.peers asks which modules are missing: none
exec {sys.executable} - "$@" <<'PY'
import json, sys
import numpy as np
files = sys.argv[2:]  # argv[1] is the reference script
cases = []
for name in files:
    with np.load(name) as data:
        states = int(data["shape"][1])
        assert data["reward"].shape == (states,) and int(data["horizon"]) == 5
    cases.append({{"file": name, "states": states, "seconds": 2.0,
                  "full_iteration_seconds": 3.0}})
print(json.dumps({{"imitation": "fake", "cases": cases}}))
PY
""")
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    path = run(IrlBenchConfig(sizes=(4, 6), slips=(0.3,), horizon=5, repeats=1, num_demos=2,
                              reference_python=str(fake), reference_sizes=(6,),
                              out_root=str(tmp_path)))
    summary = json.loads((path / "summary.json").read_text())
    (case,) = summary["imitation"]["cases"]
    assert case["states"] == 36
    causal = next(r for r in summary["rows"] if r["states"] == 36 and r["variant"] == "causal")
    assert case["speedup_train_causal"] == pytest.approx(3.0 / causal["sparse_seconds"])
    assert "beside imitation fake's MCE IRL" in capsys.readouterr().out
    with pytest.raises(PeerUnavailable, match="cannot import imitation"):  # not here
        run(IrlBenchConfig(sizes=(4,), slips=(0.0,), horizon=5, repeats=1, num_demos=2,
                           reference_python=sys.executable, reference_sizes=(4,),
                           out_root=str(tmp_path / "b")))
    assert not (tmp_path / "b").exists()  # refused before anything was timed or written
    crashing = tmp_path / "crashing-python"  # passes the check, then fails mid-run
    crashing.write_text('#!/bin/sh\nif [ "$1" = "-c" ]; then exit 0; fi\n'
                        'echo "imitation blew up" >&2; exit 3\n')
    crashing.chmod(crashing.stat().st_mode | stat.S_IEXEC)
    broken = run(IrlBenchConfig(sizes=(4,), slips=(0.0,), horizon=5, repeats=1, num_demos=2,
                                reference_python=str(crashing), reference_sizes=(4,),
                                out_root=str(tmp_path / "c")))
    error = json.loads((broken / "summary.json").read_text())["imitation"]["error"]
    assert "exit 3" in error and "imitation blew up" in error
