"""The Gymnasium environment: the checker passes, episodes are deterministic, it vectorises, and a
bundled controller driving it reproduces the closed-loop run."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gymnasium = pytest.importorskip("gymnasium")

import loadersim.envs  # noqa: E402,F401  (registers the environment)
from loadersim.envs import ENV_ID  # noqa: E402
from loadersim.scenario import load_scenario  # noqa: E402
from loadersim.simulation import build_controller, run_controller  # noqa: E402


def test_check_env_passes_on_the_kinematic_and_the_hydraulic_digging_plant():
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # unbounded observations are meant
        check_env(gymnasium.make(ENV_ID, scenario="group2").unwrapped)
        env = gymnasium.make(ENV_ID, scenario="dig_gravel")
        check_env(env.unwrapped)
    obs, _ = env.reset(seed=1)
    assert obs.shape == env.observation_space.shape == (7 + 15 + 4 + 1,)  # pressures and payload too


def test_same_seed_same_episode():
    actions = np.random.default_rng(0).uniform(0, 0.2, (30, 3))
    runs = []
    for _ in range(2):
        env = gymnasium.make(ENV_ID, scenario="group2", overrides={"plant.measurement_noise": [0.001] * 6})
        obs, _ = env.reset(seed=5)
        trace = [obs]
        for a in actions:
            trace.append(env.step(a)[0])
        runs.append(np.array(trace))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_a_vector_env_of_two_steps():
    envs = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make(ENV_ID, scenario="group2")] * 2)
    obs, _ = envs.reset(seed=[0, 1])
    for _ in range(2):
        obs, reward, term, trunc, info = envs.step(envs.action_space.sample())
    assert obs.shape == (2, 22) and reward.shape == (2,) and not term.any() and not trunc.any()
    envs.close()


@pytest.mark.parametrize("scenario", ["group2", "dig_gravel"])
def test_pid_driving_the_env_is_the_closed_loop_run(scenario):
    env = gymnasium.make(ENV_ID, scenario=scenario)
    u = env.unwrapped
    controller = build_controller(u.scenario, "pid", u.plant)
    controller.reset()
    env.reset(seed=0)
    tips, done = [], False
    while not done:
        command = controller.compute(u.measurement, u.reference, u.previous)
        _, _, terminated, truncated, info = env.step(command.u)
        tips.append(u.measurement.xi[:2].copy())
        done = terminated or truncated
    assert terminated
    run = run_controller(load_scenario(scenario), "pid")
    # the env ends at position 5, the run settles one more second; the path up to there is the same
    np.testing.assert_allclose(np.array(tips[:-1]), run.xi[1:len(tips), :2], atol=1e-9)
    assert info["t"] == pytest.approx(run.metrics.time_to_position_5)


def test_a_bad_preview_is_refused():
    with pytest.raises(ValueError, match="preview"):
        gymnasium.make(ENV_ID, scenario="group2", preview=-1)
