"""Throughput of VectorEnv(scene, B).step from Python against the CLI's `viewteach bench`.

    python python/examples/benchmark.py [--episodes 64] [--threads 2] [--seconds 5] [--cli target/release/viewteach]

The CLI's `physics+render` stage is the work one VectorEnv step does in the engine (apply the
action, physics, render; the env adds eq. 14's image distance, the copy of the frames to numpy
and the info arrays); its `full step` adds the PCA projection, the actor with exploration and
the recorder. Both are printed with the ratio of the Python figure to each. Run it on an idle
machine: on a shared one, trust the ratio of two runs made back to back more than either.
"""

import argparse
import os
import re
import subprocess
import sys
import time

import numpy as np

import viewteach


def python_steps_per_second(scene, n, threads, seconds, kind):
    env = viewteach.VectorEnv(scene, n, seed=0, threads=threads)
    env.reset(seed=0)
    a = len(env.active_dofs)
    if kind == "sweep":
        # The CLI bench's motion (viewteach::bench::sweep_action): every active DOF one key
        # press up for 30 steps, then down for 30. Physics cost depends on the motion, so the
        # comparison uses the same one.
        actions = np.stack([np.full((n, a), 1.0 if (k // 30) % 2 == 0 else -1.0, np.float32) for k in range(60)])
    else:
        actions = np.random.default_rng(0).uniform(-1, 1, (60, n, a)).astype(np.float32)
    for k in range(3):
        env.step(actions[k % 60])
    ticks, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or ticks < 10:
        env.step(actions[(ticks + 3) % 60])
        ticks += 1
    return ticks * n / (time.perf_counter() - t0)


def cli_steps_per_second(cli, scene, n, threads, seconds):
    out = subprocess.run(
        [cli, "bench", "--episodes", str(n), "--threads", str(threads), "--seconds", str(seconds),
         "--stages", "physics-render,full"],
        check=True, capture_output=True, text=True,
    ).stdout
    header = next(l for l in out.splitlines() if l.strip().startswith("batch"))
    row = next(l for l in out.splitlines() if re.match(rf"^\s*{n}\s", l))
    cols = re.split(r"\s{2,}", header.strip())
    vals = row.split()
    table = dict(zip(cols, vals))
    return float(table["physics+render"]), float(table["full step"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="push")
    ap.add_argument("--episodes", type=int, default=64)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--actions", choices=["sweep", "random"], default="sweep")
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--cli", default=os.path.join(here, "..", "..", "target", "release", "viewteach"))
    a = ap.parse_args()
    py = python_steps_per_second(a.scene, a.episodes, a.threads, a.seconds, a.actions)
    print(f"python VectorEnv({a.scene!r}, {a.episodes}, threads={a.threads}).step ({a.actions} actions): {py:8.0f} env-steps/s")
    if not os.path.exists(a.cli):
        print(f"(no CLI binary at {a.cli}: build it with `cargo build --release` to compare)")
        return 0
    if a.scene != "push":
        print("(the CLI comparison uses the CLI's default scene, push)")
    pr, full = cli_steps_per_second(a.cli, a.scene, a.episodes, a.threads, max(1, round(a.seconds)))
    print(f"CLI  viewteach bench physics+render:             {pr:8.0f} env-steps/s  (python = {py / pr:5.1%})")
    print(f"CLI  viewteach bench full step:                  {full:8.0f} env-steps/s  (python = {py / full:5.1%})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
