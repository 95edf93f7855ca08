"""Gymnasium conformance: the registered single environments pass check_env."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import viewteach


@pytest.mark.parametrize("env_id", sorted(viewteach.ENV_IDS))
def test_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_make_and_episode():
    env = viewteach.make("push")
    obs, info = env.reset(seed=0, options={"start": (0.0, 0.0, 0.0)})
    assert obs.shape == (256, 256) and obs.dtype == np.uint8
    assert info["start"].tolist() == [0.0, 0.0, 0.0] and info["t"] == 0
    obs, r, term, trunc, info = env.step(np.zeros(3, np.float32))
    assert isinstance(r, float) and isinstance(term, bool) and isinstance(trunc, bool)
    assert info["cube_pose"].shape == (7,) and isinstance(info["success"], bool)
    assert env.render().shape == (256, 256, 3)
