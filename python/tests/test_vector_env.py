"""The vector environment against Gymnasium's conventions: shapes, seeding, autoreset, starts."""

import numpy as np
import pytest

import viewteach
from conftest import scene_file, set_key


def test_shapes_dtypes_and_spaces():
    env = viewteach.VectorEnv("push", 3, seed=0, threads=2)
    assert env.single_observation_space.shape == (256, 256)
    assert env.single_action_space.shape == (3,) and env.active_dofs == ["x", "y", "theta"]
    assert env.observation_space.shape == (3, 256, 256) and env.action_space.shape == (3, 3)
    assert env.metadata["autoreset_mode"].value == "NextStep"
    obs, info = env.reset(seed=0)
    assert obs.dtype == np.uint8 and obs.shape == (3, 256, 256) and obs in env.observation_space
    assert info["cube_pose"].shape == (3, 7) and info["_cube_pose"].all()
    assert info["t"].tolist() == [0, 0, 0]
    obs, rew, term, trunc, info = env.step(env.action_space.sample())
    assert obs.dtype == np.uint8 and obs.shape == (3, 256, 256)
    assert rew.dtype == np.float32 and rew.shape == (3,) and (rew <= 0).all()
    assert term.dtype == np.bool_ and trunc.dtype == np.bool_ and term.shape == trunc.shape == (3,)
    assert info["t"].tolist() == [1, 1, 1]
    for k in ["cube_pose", "hand_dof", "success", "cube_distance", "d_image", "d_hand", "aborted", "start"]:
        assert k in info and f"_{k}" in info
    # The returned arrays are the caller's: the next step does not overwrite them.
    kept = obs.copy()
    env.step(np.ones((3, 3), np.float32))
    assert np.array_equal(obs, kept)


def test_pick_place_spaces():
    env = viewteach.VectorEnv("pick_place", 2, seed=0)
    assert env.active_dofs == ["x", "z", "alpha"] and env.task == "pick_place"
    obs, _ = env.reset()
    assert obs.shape == (2, 256, 256)


def rollout(threads, seed, steps=25, n=4):
    env = viewteach.VectorEnv("push", n, seed=seed, threads=threads)
    rng = np.random.default_rng(123)
    obs, info = env.reset(seed=seed)
    frames, rewards = [obs], []
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(rng.uniform(-1, 1, (n, 3)).astype(np.float32))
        frames.append(obs)
        rewards.append(r)
    return np.stack(frames), np.stack(rewards), info["cube_pose"]


def test_same_seed_same_bits_across_thread_counts():
    f1, r1, c1 = rollout(1, 7)
    f2, r2, c2 = rollout(2, 7)
    assert np.array_equal(f1, f2) and np.array_equal(r1, r2) and np.array_equal(c1, c2)
    f3, _, _ = rollout(2, 7)
    assert np.array_equal(f1, f3)
    f4, _, _ = rollout(2, 8)
    assert not np.array_equal(f1[0], f4[0]), "another seed draws other starts"


def test_reset_seed_restarts_the_start_stream():
    env = viewteach.VectorEnv("push", 2, seed=1)
    a, ia = env.reset(seed=5)
    b, ib = env.reset()
    c, ic = env.reset(seed=5)
    assert np.array_equal(a, c) and np.array_equal(ia["start"], ic["start"])
    assert not np.array_equal(ia["start"], ib["start"])


def test_autoreset_next_step(tmp_path):
    scene = scene_file(tmp_path, "push", lambda t: set_key(t, "t_max", 5))
    start = (0.01, 0.0, 0.0)
    env = viewteach.VectorEnv(scene, 2, starts=start, seed=0)
    obs0, _ = env.reset()
    act = np.full((2, 3), 0.5, np.float32)
    for t in range(1, 6):
        obs, r, term, trunc, info = env.step(act)
        assert info["t"].tolist() == [t, t]
        assert not term.any()
        assert trunc.all() == (t == 5)
    # The step after the end: the action is ignored, the first observation of a new episode.
    obs, r, term, trunc, info = env.step(act)
    assert np.array_equal(obs, obs0)
    assert r.tolist() == [0.0, 0.0] and not term.any() and not trunc.any()
    assert info["t"].tolist() == [0, 0]
    obs, r, term, trunc, info = env.step(act)
    assert info["t"].tolist() == [1, 1]


def test_reset_mask_resets_only_those():
    env = viewteach.VectorEnv("push", 2, starts=[(0.0, 0.0, 0.0), (0.01, 0.01, 0.0)], seed=0)
    obs0, _ = env.reset()
    for _ in range(3):
        obs, *_, info = env.step(np.ones((2, 3), np.float32))
    obs_r, info_r = env.reset(options={"reset_mask": np.array([True, False])})
    assert np.array_equal(obs_r[0], obs0[0]) and np.array_equal(obs_r[1], obs[1])
    assert info_r["t"].tolist() == [0, 3]


def test_starts_via_options():
    env = viewteach.VectorEnv("push", 3, seed=0)
    starts = np.array([[0.0, 0.0, 0.0], [0.02, -0.01, 0.0], [-0.01, 0.02, 0.3]], np.float32)
    _, info = env.reset(options={"starts": starts})
    assert np.allclose(info["start"], starts)
    assert np.allclose(info["cube_pose"][:, :2], starts[:, :2], atol=1e-4)
    # They stay in force for the autoresets that follow, until {"starts": None}.
    _, info = env.reset()
    assert np.allclose(info["start"], starts)
    _, info = env.reset(options={"starts": None})
    assert not np.allclose(info["start"], starts)


def test_scripted_actions_reach_the_goal_bit_for_bit(push_demo):
    d = push_demo
    env = viewteach.VectorEnv("push", 1, starts=d.cube_start, seed=0)
    assert np.array_equal(env.goal_image, d.images[-1])
    env.reset()
    # The engine's episodes begin with a zero-action tick (module docs of viewteach::env).
    obs, r, term, trunc, _ = env.step(np.zeros((1, 3), np.float32))
    assert np.array_equal(obs[0], d.images[0])
    presses = d.actions / env.increment
    for t in range(len(d) - 1):
        obs, r, term, trunc, info = env.step(presses[t][None, :].astype(np.float32))
        assert np.array_equal(obs[0], d.images[t + 1]), f"frame {t + 1}"
        assert not trunc[0]
        if term[0]:
            break
    assert term[0] and r[0] >= env.r_goal
    assert info["success"][0], "the scripted demonstrator succeeds by the true state"


def test_gymnasium_make_vec():
    import gymnasium as gym

    envs = gym.make_vec("viewteach/Push-v0", num_envs=2, vectorization_mode="vector_entry_point", seed=3)
    obs, _ = envs.reset(seed=3)
    assert obs.shape == (2, 256, 256)


def test_the_gil_is_released_while_stepping():
    import threading
    import time

    env = viewteach.VectorEnv("push", 32, seed=0, threads=1)
    env.reset()
    stamps, stop = [], threading.Event()

    def spin():
        while not stop.is_set():
            stamps.append(time.perf_counter())

    th = threading.Thread(target=spin)
    th.start()
    try:
        windows = []
        for _ in range(5):
            t0 = time.perf_counter()
            env._env.step(np.zeros((32, 3), np.float32))  # the native call alone
            windows.append((t0, time.perf_counter()))
    finally:
        stop.set()
        th.join()
    # Held, the GIL would stop the other thread for the whole native call; released, it runs.
    inside = sum(1 for t in stamps for a, b in windows if a < t < b)
    assert inside > 0, f"no other Python thread ran during {len(windows)} native steps"
