#!/usr/bin/env python3
"""The learning curve from the RL start over several `viewteach rl` runs (standard library only).

Usage: python3 scripts/rl_start_curve.py RUN_DIR [RUN_DIR ...] [--per-round 8] [--block 25]

Reads every RUN_DIR/learner-K.csv. With `--algo vsil` slot 0 of each round starts from the RL
start, so every `--per-round`-th row is an exploring episode from there. Prints, per block of
`--block` such episodes, the mean return over learners (with min, quartiles and max of the
learners' block means) and how many of those episodes reached the view-based goal (`end` =
goal). Only the logged returns and ends are read: nothing of the cube's true pose.
"""
import csv
import glob
import os
import statistics
import sys


def main(argv):
    per_round, block, dirs = 8, 25, []
    it = iter(argv)
    for a in it:
        if a == "--per-round":
            per_round = int(next(it))
        elif a == "--block":
            block = int(next(it))
        else:
            dirs.append(a)
    if not dirs:
        sys.exit(__doc__)
    curves = []
    for d in dirs:
        files = sorted(glob.glob(os.path.join(d, "learner-*.csv")), key=lambda f: int(f.rsplit("-", 1)[1].split(".")[0]))
        if not files:
            sys.exit(f"{d}: no learner-K.csv files")
        for f in files:
            with open(f, newline="") as fh:
                rows = list(csv.DictReader(fh))[::per_round]
            curves.append(([float(r["return"]) for r in rows], [r["end"] == "goal" for r in rows]))
    n = min(len(r) for r, _ in curves)
    print(f"{len(curves)} learners; episodes from the RL start | mean return | min | q25 | median | q75 | max | goals")
    for b in range(0, n, block):
        means = [statistics.mean(r[b : b + block]) for r, _ in curves]
        q = statistics.quantiles(means, n=4) if len(means) > 1 else [means[0]] * 3
        goals = sum(sum(g[b : b + block]) for _, g in curves)
        size = min(b + block, n) - b
        print(f"{b + 1}-{b + size} | {statistics.mean(means):.2f} | {min(means):.2f} | {q[0]:.2f} | {q[1]:.2f} | {q[2]:.2f} | {max(means):.2f} | {goals}/{size * len(curves)}")


if __name__ == "__main__":
    main(sys.argv[1:])
