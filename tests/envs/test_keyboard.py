"""The keyboard expert: key events in a pygame window -> actions (SDL's dummy video driver)."""

from __future__ import annotations

import os
from collections.abc import Iterator

import numpy as np
import pytest

pygame = pytest.importorskip("pygame", reason="the keyboard expert needs pygame (box2d extra)")

from mimetic.envs.keyboard import KeyboardExpert, carracing_keyboard_expert  # noqa: E402


@pytest.fixture
def window(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    monkeypatch.setitem(os.environ, "SDL_VIDEODRIVER", "dummy")
    pygame.display.init()
    pygame.display.set_mode((32, 32))
    yield
    pygame.display.quit()


def press(name: str, down: bool = True) -> None:
    kind = pygame.KEYDOWN if down else pygame.KEYUP
    pygame.event.post(pygame.event.Event(kind, key=pygame.key.key_code(name)))


def test_held_keys_add_up_and_are_clipped(window: None) -> None:
    expert = carracing_keyboard_expert()
    observation = np.zeros((96, 96, 3), np.uint8)
    np.testing.assert_array_equal(expert.label(observation), [0, 0, 0])
    press("left")
    press("up")
    np.testing.assert_array_equal(expert.label(observation), [-1, 1, 0])
    press("right")  # left + right cancel
    np.testing.assert_array_equal(expert.label(observation), [0, 1, 0])
    press("left", down=False)
    press("down")
    np.testing.assert_allclose(expert.label(observation), [1, 1, 0.8])
    press("a")  # unbound keys are ignored
    np.testing.assert_allclose(expert.label(observation), [1, 1, 0.8])


def test_discrete_bindings_take_the_latest_held_key(window: None) -> None:
    expert = KeyboardExpert({"left": 0, "right": 2}, idle=1)
    assert expert.label(None) == 1
    press("left")
    press("right")
    assert expert.label(None) == 2
    press("right", down=False)
    assert expert.label(None) == 0


def test_escape_and_closing_the_window_stop_the_run(window: None) -> None:
    expert = carracing_keyboard_expert()
    press("escape")
    with pytest.raises(KeyboardInterrupt, match="quit"):
        expert.label(None)
    pygame.event.post(pygame.event.Event(pygame.QUIT))
    with pytest.raises(KeyboardInterrupt):
        expert.label(None)


def test_bad_bindings_and_a_missing_window_are_named() -> None:
    with pytest.raises(ValueError, match="unknown key name 'lft'"):
        KeyboardExpert({"lft": (1.0,)}, idle=(0.0,))
    with pytest.raises(ValueError, match=r"bindings\['up'\]: expected 2 numbers"):
        KeyboardExpert({"up": (1.0,)}, idle=(0.0, 0.0))
    with pytest.raises(ValueError, match="int action"):
        KeyboardExpert({"up": (1.0,)}, idle=0)
    with pytest.raises(ValueError, match="'a' is not bound"):
        carracing_keyboard_expert().hold("up", "a")
    pygame.display.quit()
    with pytest.raises(RuntimeError, match="render_mode='human'"):
        carracing_keyboard_expert().label(None)


def test_a_person_can_be_daggers_expert_in_carracing(monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip("Box2D", reason="CarRacing needs the box2d extra")
    from mimetic.algorithms.bc import LearnerConfig
    from mimetic.algorithms.dagger import DAggerConfig, dagger
    from mimetic.envs.carracing import make_carracing
    from mimetic.policies.bc import BCConfig
    from mimetic.training.config import TrainerConfig

    monkeypatch.setitem(os.environ, "SDL_VIDEODRIVER", "dummy")
    env = make_carracing(render_mode="human")
    # do not wait for the wall clock in the test
    monkeypatch.setitem(env.unwrapped.metadata, "render_fps", 10_000)
    expert = carracing_keyboard_expert()
    env.reset(seed=0)  # opens the window the person types into
    press("up")
    press("right")
    try:
        result = dagger(env, expert, DAggerConfig(
            iterations=2, episodes_per_iteration=1, horizon=6, validation_episodes=1,
            learner=LearnerConfig(BCConfig(head="deterministic", hidden=(8,), features=8,
                                           keypoints=2),
                                  TrainerConfig(steps=2, batch_size=4))), progress=False)
    finally:
        env.close()
    labels = np.concatenate([t.actions for t in result.dataset])
    assert labels.shape == (12, 3)
    np.testing.assert_array_equal(labels, np.tile([1.0, 1.0, 0.0], (12, 1)))
