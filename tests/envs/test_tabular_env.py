import importlib
import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import mimetic.envs
from mimetic.envs.tabular import TabularMDPEnv, grid_image, make_objectworld_env
from mimetic.tabular.gridworld import gridworld
from mimetic.tabular.mdp import TabularMDP
from mimetic.tabular.planning import policy_evaluation, policy_value, value_iteration

ENV_IDS = ["mimetic/GridWorld-v0", "mimetic/ObjectWorld-v0"]
ADVANCE, STAY = 0, 1


def chain(horizon: int, initial: tuple[float, float, float] = (1.0, 0.0, 0.0),
          reward: tuple[float, float, float] | None = (1.0, 10.0, 100.0)) -> TabularMDP:
    """0 -> 1 -> 2 (terminal) under ADVANCE; STAY stays. Rewards 1, 10, 100."""
    dense = np.zeros((3, 2, 3))
    dense[0, ADVANCE, 1] = dense[1, ADVANCE, 2] = dense[2, ADVANCE, 2] = 1.0
    dense[np.arange(3), STAY, np.arange(3)] = 1.0
    return TabularMDP.from_dense(dense, initial_distribution=np.array(initial),
                                 features=np.eye(3), terminal=np.array([False, False, True]),
                                 horizon=horizon,
                                 reward=None if reward is None else np.array(reward), name="chain")


def always(mdp: TabularMDP, action: int) -> np.ndarray:
    policy = np.zeros((mdp.num_states, mdp.num_actions))
    policy[:, action] = 1.0
    return policy


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_registered_envs_pass_the_gymnasium_checker_without_warnings(
        env_id: str, render_mode: str | None) -> None:
    env = gymnasium.make(env_id, size=6, render_mode=render_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def test_make_passes_builder_keyword_arguments() -> None:
    env = gymnasium.make("mimetic/ObjectWorld-v0", size=5, num_objects=3, horizon=7)
    mdp = env.unwrapped.mdp  # type: ignore[attr-defined]
    assert (mdp.num_states, mdp.horizon) == (25, 7)
    assert env.observation_space == gymnasium.spaces.Discrete(25)
    assert env.action_space == gymnasium.spaces.Discrete(5)


def test_importing_the_package_builds_and_imports_no_environment() -> None:
    code = ("import sys, mimetic.envs; "
            "assert 'mimetic.envs.tabular' not in sys.modules; "
            "assert 'mimetic.tabular.mdp' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_reimporting_the_package_does_not_register_again() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        importlib.reload(mimetic.envs)
    assert all(env_id in gymnasium.registry for env_id in ENV_IDS)


def test_reset_is_seeded_and_draws_from_the_initial_distribution() -> None:
    env = make_objectworld_env(size=6, num_objects=4)
    first = [env.reset(seed=seed)[0] for seed in range(20)]
    again = [env.reset(seed=seed)[0] for seed in range(20)]
    assert first == again and len(set(first)) > 1
    corner = TabularMDPEnv(gridworld(size=4, initial="corner"))
    assert {int(corner.reset(seed=seed)[0]) for seed in range(5)} == {0}


def test_episodes_truncate_at_the_horizon() -> None:
    env = make_objectworld_env(size=5, num_objects=3, horizon=6)
    env.reset(seed=0)
    for step in range(1, 7):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        assert truncated == (step == 6)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)


def test_returns_of_deterministic_rollouts_equal_the_policy_values() -> None:
    mdp = gridworld(size=5, slip=0.0, horizon=8)
    assert mdp.reward is not None
    policy = value_iteration(mdp, mdp.reward).policy  # (T, S, A), deterministic
    values = policy_evaluation(mdp, mdp.reward, policy)
    env = TabularMDPEnv(mdp)
    for seed in range(5):
        state, _ = env.reset(seed=seed)
        start, total, done, t = int(state), 0.0, False, 0
        while not done:
            state, reward, terminated, truncated, _ = env.step(int(np.argmax(policy[t, state])))
            total, done, t = total + reward, terminated or truncated, t + 1
        assert t == 8
        assert total == pytest.approx(values[0, start])


def test_mean_return_of_random_rollouts_matches_the_policy_value() -> None:
    env = make_objectworld_env(size=6, num_objects=8, slip=0.3, horizon=10, seed=1)
    mdp = env.mdp
    assert mdp.reward is not None and set(mdp.reward) == {-1.0, 0.0, 1.0}
    uniform = np.full((mdp.num_states, mdp.num_actions), 1.0 / mdp.num_actions)
    env.reset(seed=0)
    env.action_space.seed(0)
    returns = []
    for _ in range(400):
        env.reset()
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
            total, done = total + reward, terminated or truncated
        returns.append(total)
    error = np.std(returns) / np.sqrt(len(returns))
    assert abs(np.mean(returns) - policy_value(mdp, mdp.reward, uniform)) < 4 * error


def test_entering_a_terminal_state_collects_its_reward_once_and_terminates() -> None:
    mdp = chain(horizon=5)
    env = TabularMDPEnv(mdp)
    env.reset(seed=0)
    assert env.step(ADVANCE) == (1, 1.0, False, False, {})
    assert env.step(ADVANCE) == (2, 10.0 + 100.0, True, False, {})
    assert policy_value(mdp, mdp.reward, always(mdp, ADVANCE)) == 111.0  # type: ignore[arg-type]
    with pytest.raises(RuntimeError, match="reset"):
        env.step(ADVANCE)


def test_terminal_state_entered_on_the_last_step_earns_nothing_like_the_planners() -> None:
    mdp = chain(horizon=2)
    env = TabularMDPEnv(mdp)
    env.reset(seed=0)
    env.step(ADVANCE)
    state, reward, terminated, truncated, _ = env.step(ADVANCE)
    assert (state, reward, terminated, truncated) == (2, 10.0, True, False)
    assert policy_value(mdp, mdp.reward, always(mdp, ADVANCE)) == 11.0  # type: ignore[arg-type]


@pytest.mark.parametrize("action", [5, -1, 1.5, "up", np.array([0]), None])
def test_step_with_an_invalid_action_raises(action: object) -> None:
    env = make_objectworld_env(size=4, num_objects=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)  # type: ignore[arg-type]


def test_step_before_reset_raises() -> None:
    with pytest.raises(RuntimeError, match="reset"):
        make_objectworld_env(size=4, num_objects=2).step(0)


def test_construction_rejects_mdps_the_env_cannot_serve() -> None:
    mdp = chain(horizon=3)
    with pytest.raises(ValueError, match=r"mdp\.reward"):
        TabularMDPEnv(chain(horizon=3, reward=None))
    with pytest.raises(ValueError, match="layout"):
        TabularMDPEnv(mdp, render_mode="rgb_array")
    with pytest.raises(ValueError, match="render_mode"):
        TabularMDPEnv(mdp, render_mode="human")
    with pytest.raises(ValueError, match="terminal state 2"):
        TabularMDPEnv(chain(horizon=3, initial=(0.5, 0.0, 0.5)))


def test_rgb_array_frame_shows_the_agent_in_red_on_grey_reward_shading() -> None:
    env = gymnasium.make("mimetic/GridWorld-v0", size=8, render_mode="rgb_array").unwrapped
    state, _ = env.reset(seed=1)
    frame = env.render()
    assert isinstance(frame, np.ndarray)
    assert frame.shape == (8 * 16, 8 * 16, 3) and frame.dtype == np.uint8
    row, col = divmod(int(state), 8)
    assert tuple(frame[row * 16 + 8, col * 16 + 8]) == (220, 30, 30)
    other = (int(state) + 1) % 64
    pixel = frame[(other // 8) * 16 + 8, (other % 8) * 16 + 8]
    assert pixel[0] == pixel[1] == pixel[2]


def test_grid_image_keeps_large_grids_near_512_pixels() -> None:
    assert grid_image(np.zeros(200 * 100), (200, 100), agent=None).shape == (400, 200, 3)
    assert grid_image(np.arange(4.0), (2, 2), agent=3).shape == (32, 32, 3)
