"""A random policy on the vector environment, printing throughput and episode outcomes.

    python python/examples/random_policy.py [--scene push] [--envs 64] [--steps 500] [--threads 2]
"""

import argparse
import time

import numpy as np

import viewteach

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--scene", default="push")
ap.add_argument("--envs", type=int, default=64)
ap.add_argument("--steps", type=int, default=500)
ap.add_argument("--threads", type=int, default=None)
ap.add_argument("--seed", type=int, default=0)
a = ap.parse_args()

envs = viewteach.VectorEnv(a.scene, a.envs, seed=a.seed, threads=a.threads)
envs.action_space.seed(a.seed)
obs, info = envs.reset(seed=a.seed)
ended = {"goal": 0, "t_max": 0, "true success": 0}
t0 = time.perf_counter()
for _ in range(a.steps):
    obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
    ended["goal"] += int(terminated.sum())
    ended["t_max"] += int(truncated.sum())
    ended["true success"] += int((info["success"] & (terminated | truncated)).sum())
secs = time.perf_counter() - t0
print(f"{a.scene}: {a.envs} envs x {a.steps} steps in {secs:.2f} s = {a.envs * a.steps / secs:.0f} env-steps/s "
      f"on {envs.threads} thread(s); obs {obs.shape} {obs.dtype}")
print(f"episodes ended: {ended['goal']} at the view-based goal, {ended['t_max']} at t_max = {envs.t_max}; "
      f"{ended['true success']} of them a true-state success")
