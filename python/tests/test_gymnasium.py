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


def test_matches_gymnasiums_sync_vector_env(tmp_path):
    """Gymnasium's reference vector env (SyncVectorEnv, NEXT_STEP autoreset) over single
    episodes gives the same observations, rewards and flags as VectorEnv, across autoresets."""
    from conftest import scene_file, set_key

    scene = scene_file(tmp_path, "push", lambda t: set_key(t, "t_max", 4))
    starts = [(0.0, 0.0, 0.0), (0.015, -0.01, 0.2)]
    ours = viewteach.VectorEnv(scene, 2, starts=starts, seed=0, threads=1)
    ref = gym.vector.SyncVectorEnv(
        [lambda s=s: viewteach.ViewteachEnv(scene, start=s) for s in starts],
        autoreset_mode=gym.vector.AutoresetMode.NEXT_STEP,
    )
    o1, _ = ours.reset(seed=0)
    o2, _ = ref.reset(seed=0)
    assert np.array_equal(o1, o2)
    rng = np.random.default_rng(0)
    for _ in range(11):
        a = rng.uniform(-1, 1, (2, 3)).astype(np.float32)
        s1, s2 = ours.step(a), ref.step(a)
        for x, y in zip(s1[:4], s2[:4]):
            assert np.array_equal(x, y)
