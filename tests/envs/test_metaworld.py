"""Meta-World wrapper: observations of each kind, seeding, the scripted expert (needs the
metaworld extra)."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest

pytest.importorskip("metaworld")

import mimetic.envs  # noqa: F401
from mimetic.collection.rollouts import rollout
from mimetic.envs.metaworld import MetaWorldEnv, MetaWorldExpert, scripted_policy


def test_state_and_pixel_observations() -> None:
    env = MetaWorldEnv("reach-v3", observation="all", image_size=32, max_episode_steps=5)
    observation, _ = env.reset(seed=1)
    assert set(observation) == {"corner", "gripperPOV", "proprio", "state"}
    assert observation["corner"].shape == (32, 32, 3) and observation["corner"].dtype == np.uint8
    assert observation["corner"].std() > 0  # an actual image, not a blank frame
    assert observation["proprio"].shape == (4,)
    np.testing.assert_allclose(observation["proprio"], observation["state"][:4], rtol=1e-6)
    assert env.observation_space.contains(observation)
    env.close()


def test_reset_seed_sets_the_placement() -> None:
    env = MetaWorldEnv("push-v3")
    first = env.reset(seed=5)[0]
    other = env.reset(seed=6)[0]
    again = env.reset(seed=5)[0]
    np.testing.assert_array_equal(first, again)
    assert not np.allclose(first[4:7], other[4:7])  # the object moved
    env.close()


def test_scripted_expert_succeeds_and_episodes_truncate() -> None:
    env = gymnasium.make("mimetic/MetaWorld-v0", task="drawer-open-v3", max_episode_steps=120)
    expert = MetaWorldExpert("drawer-open-v3")
    episode = rollout(env, lambda o: expert.label(o), 200, seed=0)
    assert episode.success
    assert len(episode.trajectory) == 120  # truncated by max_episode_steps
    env.close()


def test_expert_reads_the_state_behind_pixel_observations() -> None:
    env = gymnasium.make("mimetic/MetaWorld-v0", task="reach-v3", observation="pixels",
                         image_size=16)
    observation, _ = env.reset(seed=0)
    expert = MetaWorldExpert("reach-v3")
    from_env = expert.label(observation, env)
    from_state = expert.label(env.get_wrapper_attr("state"))
    np.testing.assert_array_equal(from_env, from_state)
    with pytest.raises(ValueError, match="39-D state"):
        expert.label(observation)
    env.close()


def test_bad_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="unknown Meta-World task 'pick-plaice-v3'"):
        MetaWorldEnv("pick-plaice-v3")
    with pytest.raises(ValueError, match="unknown camera 'wrist'"):
        MetaWorldEnv(observation="pixels", cameras=("wrist",))
    with pytest.raises(ValueError, match="observation: expected"):
        MetaWorldEnv(observation="depth")
    with pytest.raises(ValueError, match="no scripted policy"):
        scripted_policy("not-a-task-v3")
    env = MetaWorldEnv("reach-v3")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action: expected 4 finite values"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0]))
    env.close()
