"""No leak: resident memory stays bounded over 10^5 environment steps (64 x 1,563 batch steps)."""

import os

import numpy as np

import viewteach


def rss_mb():
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


def test_rss_bounded_over_1e5_steps():
    n = 64
    env = viewteach.VectorEnv("push", n, seed=0)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    actions = rng.uniform(-1, 1, (50, n, 3)).astype(np.float32)
    steps = int(os.environ.get("VIEWTEACH_RSS_STEPS", "100000"))
    warm = 200
    for k in range(warm):
        env.step(actions[k % 50])
    before = rss_mb()
    done = 0
    for k in range((steps + n - 1) // n):
        _, _, term, trunc, _ = env.step(actions[k % 50])
        done += int(term.sum() + trunc.sum())
    after = rss_mb()
    assert done > 0, "episodes ended and autoreset along the way"
    assert after - before < 32, f"RSS grew {after - before:.1f} MB over {steps} steps ({before:.0f} -> {after:.0f} MB)"
