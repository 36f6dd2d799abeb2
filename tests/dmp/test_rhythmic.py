"""Rhythmic DMPs: a periodic demonstration reproduced as a limit cycle; amplitude, anchor and
period changed without refitting; bad input named."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mimetic.dmp.io import load_primitive, save_primitive
from mimetic.dmp.rhythmic import RhythmicDMPConfig, fit_rhythmic

PERIOD, STEPS = 2.0, 200
TIMES = np.arange(STEPS) * PERIOD / STEPS
PHASE = 2 * np.pi * TIMES / PERIOD
DEMO = np.stack([np.sin(PHASE) + 0.3 * np.sin(3 * PHASE), 0.5 * np.cos(PHASE) + 1.0], axis=1)


def test_the_oscillation_is_reproduced_from_rest_after_a_transient() -> None:
    dmp = fit_rhythmic(DEMO, TIMES)
    assert np.isclose(dmp.period, PERIOD)
    np.testing.assert_allclose(dmp.anchor, DEMO.mean(axis=0))
    rollout = dmp.rollout(periods=4, steps_per_period=STEPS)  # starts at the anchor, at rest
    last = rollout.positions[3 * STEPS:4 * STEPS]
    np.testing.assert_allclose(last, DEMO, atol=2e-3)
    assert np.abs(rollout.positions[:STEPS // 20] - DEMO[:STEPS // 20]).max() > 0.05  # transient


def test_amplitude_anchor_and_period_change_without_refitting() -> None:
    dmp = fit_rhythmic(DEMO, TIMES)
    base = dmp.rollout(periods=4, steps_per_period=STEPS).positions[3 * STEPS:]
    moved = dmp.anchor + np.array([1.0, -1.0])
    scaled = dmp.rollout(periods=4, steps_per_period=STEPS, amplitude=2.0,
                         anchor=moved).positions[3 * STEPS:]
    np.testing.assert_allclose(scaled - moved,
                               2.0 * (base - dmp.anchor), atol=5e-3)
    fast = dmp.rollout(periods=4, steps_per_period=STEPS, period=1.0)
    assert np.isclose(fast.times[STEPS], 1.0)
    np.testing.assert_allclose(fast.positions[3 * STEPS:], base, atol=2e-3)  # same shape


def test_bad_input_is_named() -> None:
    with pytest.raises(ValueError, match="times: expected at least 4 evenly spaced"):
        fit_rhythmic(DEMO, TIMES ** 2)
    bad = DEMO.copy()
    bad[7, 0] = np.inf
    with pytest.raises(ValueError, match=r"positions: sample 7, dimension 0 is inf; expected "
                                         r"finite values"):
        fit_rhythmic(bad, TIMES)
    dmp = fit_rhythmic(DEMO, TIMES, RhythmicDMPConfig(num_basis=20))
    with pytest.raises(ValueError, match="amplitude: expected finite values"):
        dmp.rollout(amplitude=float("nan"))
    with pytest.raises(ValueError, match=r"anchor: expected shape \(2,\)"):
        dmp.rollout(anchor=np.zeros(3))
    with pytest.raises(ValueError, match="period: expected > 0"):
        dmp.rollout(period=-1.0)


def test_a_saved_rhythmic_dmp_rolls_out_identically(tmp_path: Path) -> None:
    dmp = fit_rhythmic(DEMO, TIMES, RhythmicDMPConfig(num_basis=30))
    loaded = load_primitive(save_primitive(dmp, tmp_path / "wave.safetensors"))
    np.testing.assert_array_equal(loaded.rollout(periods=2).positions,
                                  dmp.rollout(periods=2).positions)
