"""Config helpers: typed rebuilding from JSON (no hard-coded field lists) and leaf names."""

from __future__ import annotations

import json

import pytest

from mimetic.algorithms.dagger import DAggerConfig
from mimetic.core.configs import from_dict, leaf_fields
from mimetic.policies.bc import BCConfig
from mimetic.reporting.runs import to_jsonable
from mimetic.training.config import OptimizerConfig, TrainerConfig


def test_nested_configs_round_trip_through_json_with_their_tuples() -> None:
    config = DAggerConfig(iterations=2)
    config = DAggerConfig(learner=type(config.learner)(
        BCConfig(hidden=(4, 5), conv_strides=(2, 2, 1)),
        TrainerConfig(optim=OptimizerConfig(betas=(0.8, 0.9)))))
    rebuilt = from_dict(DAggerConfig, json.loads(json.dumps(to_jsonable(config))))
    assert rebuilt == config
    assert rebuilt.learner.policy.hidden == (4, 5)
    assert isinstance(rebuilt.learner.trainer.optim.betas, tuple)


def test_unknown_fields_are_named() -> None:
    with pytest.raises(ValueError, match=r"BCConfig: unknown field\(s\) \['widths'\]"):
        from_dict(BCConfig, {"widths": [3]})


def test_leaf_fields_walk_nested_configs() -> None:
    names = leaf_fields(DAggerConfig())
    assert "learner.trainer.optim.learning_rate" in names
    assert "learner.policy.head" in names and "iterations" in names
    assert "learner" not in names


def test_check_ranges_names_the_first_field_out_of_range() -> None:
    from dataclasses import dataclass

    from mimetic.core.configs import check_ranges

    @dataclass(frozen=True)
    class Settings:
        repeats: int = 3
        sizes: tuple[int, ...] = (4, 8)
        noise: float = 0.0
        scale: float | None = 1.0
        share: float = 0.5

    def check(**values: object) -> None:
        check_ranges(Settings(**values), counts=("repeats", "sizes"), non_negative=("noise",),
                     positive=("scale",), fractions=("share",))  # type: ignore[arg-type]

    check()
    check(scale=None)  # unset options pass
    for values, message in [({"repeats": 0}, r"repeats: expected >= 1, got 0"),
                            ({"sizes": (4, -1)}, r"sizes: expected each entry >= 1"),
                            ({"noise": -0.1}, r"noise: expected >= 0"),
                            ({"scale": float("inf")}, r"scale: expected a finite value > 0"),
                            ({"share": 1.5}, r"share: expected a value in \[0, 1\]")]:
        with pytest.raises(ValueError, match=message):
            check(**values)
