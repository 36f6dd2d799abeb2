"""ProMPs: learning a distribution, conditioning on via-points and goals, sampling."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mimetic.dmp.io import load_primitive, save_primitive
from mimetic.dmp.promp import ProMP, ProMPConfig, fit_promp, promp_features


def _demos(count: int = 12, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """Reaches whose start, amplitude and end vary from demo to demo; own time grids."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        times = np.linspace(0.0, 2.0 + 0.2 * rng.normal(), 150 + int(rng.integers(0, 50)))
        u = times / times[-1]
        amplitude, end = 1.0 + 0.3 * rng.normal(), 2.0 + 0.5 * rng.normal()
        start = 0.2 * rng.normal()
        out.append((np.stack([start + (end - start) * u, amplitude * np.sin(np.pi * u)],
                             axis=1), times))
    return out


def test_the_basis_is_normalised_and_covers_the_phase() -> None:
    features = promp_features(np.linspace(0, 1, 50), ProMPConfig(num_basis=10))
    np.testing.assert_allclose(features.sum(axis=1), 1.0)
    assert features.shape == (50, 10) and features.min() >= 0


def test_the_learned_mean_and_spread_match_the_demonstrations() -> None:
    demos = _demos()
    promp = fit_promp(demos, ProMPConfig(num_basis=15))
    assert promp.dims == 2 and promp.demonstrations == 12
    mean, covariance = promp.distribution(101)
    resampled = np.stack([np.stack([np.interp(np.linspace(0, 1, 101), t / t[-1], p[:, d])
                                    for d in range(2)], axis=1) for p, t in demos])
    np.testing.assert_allclose(mean, resampled.mean(axis=0), atol=0.02)
    spread = np.sqrt(covariance[:, [0, 1], [0, 1]])
    np.testing.assert_allclose(spread[50], resampled[:, 50].std(axis=0, ddof=1), rtol=0.1)
    assert np.isclose(promp.duration, np.mean([t[-1] for _, t in demos]))


def test_conditioning_passes_through_the_via_point_and_shrinks_the_spread_there() -> None:
    promp = fit_promp(_demos(), ProMPConfig(num_basis=15))
    target = np.array([1.5, 1.6])
    conditioned = promp.condition(0.6, target, noise=1e-6)
    mean, covariance = conditioned.distribution(101)
    np.testing.assert_allclose(mean[60], target, atol=5e-3)
    assert np.sqrt(covariance[60, 1, 1]) < 0.01 < np.sqrt(promp.distribution(101)[1][60, 1, 1])
    # two via-points the demonstrations allow (x is linear in u in every one)
    two = promp.condition([0.3, 1.0], np.array([[0.75, 0.9], [2.5, 0.0]]))
    np.testing.assert_allclose(two.distribution(101)[0][[30, 100]], [[0.75, 0.9], [2.5, 0.0]],
                               atol=5e-3)
    goal = promp.condition_goal(np.array([3.0, 0.0]))  # every demonstration ends at y = 0
    np.testing.assert_allclose(goal.mean_trajectory(50)[-1], [3.0, 0.0], atol=5e-3)
    start = promp.condition_start(np.array([0.1, 0.0]))
    np.testing.assert_allclose(start.mean_trajectory(50)[0], [0.1, 0.0], atol=5e-3)


def test_samples_follow_the_distribution_and_are_seeded() -> None:
    promp = fit_promp(_demos(), ProMPConfig(num_basis=10))
    samples = promp.sample(4000, seed=3, num_steps=21)
    mean, covariance = promp.distribution(21)
    np.testing.assert_allclose(samples.mean(axis=0), mean, atol=0.02)
    np.testing.assert_allclose(samples[:, 10].std(axis=0), np.sqrt(covariance[10, [0, 1],
                                                                             [0, 1]]), rtol=0.08)
    np.testing.assert_array_equal(promp.sample(3, seed=1), promp.sample(3, seed=1))


def test_bad_input_is_named() -> None:
    demos = _demos(3)
    with pytest.raises(ValueError, match="at least 2, got 1"):
        fit_promp(demos[:1])
    bad = demos[1][0].copy()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match=r"demonstrations\[1\]: positions: sample 5, "
                                         r"dimension 1 is nan; expected finite values"):
        fit_promp([demos[0], (bad, demos[1][1])])
    with pytest.raises(ValueError, match=r"demonstrations\[1\]: 1 dimensions, the first has 2"):
        fit_promp([demos[0], (demos[1][0][:, :1], demos[1][1])])
    promp = fit_promp(demos, ProMPConfig(num_basis=8))
    with pytest.raises(ValueError, match=r"phase: expected values in \[0, 1\]"):
        promp.condition(1.5, np.zeros(2))
    with pytest.raises(ValueError, match="value: expected finite values"):
        promp.condition(0.5, np.array([np.inf, 0.0]))
    with pytest.raises(ValueError, match=r"value: expected shape \(2,\)"):
        promp.condition(0.5, np.zeros(3))
    with pytest.raises(ValueError, match="covariance: expected a symmetric matrix"):
        ProMP(mean=np.zeros(16), covariance=np.triu(np.ones((16, 16))), dims=2, duration=1.0,
              config=ProMPConfig(num_basis=8))


def test_a_saved_promp_loads_with_the_same_distribution(tmp_path: Path) -> None:
    promp = fit_promp(_demos(), ProMPConfig(num_basis=12)).condition(0.5, np.array([1.0, 1.2]))
    loaded = load_primitive(save_primitive(promp, tmp_path / "reach.safetensors"))
    assert isinstance(loaded, ProMP) and loaded.config == promp.config
    for a, b in zip(loaded.distribution(30), promp.distribution(30), strict=True):
        np.testing.assert_array_equal(a, b)
