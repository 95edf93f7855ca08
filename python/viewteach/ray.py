"""Shards of ``evaluate`` and ``rl`` as Ray tasks, merged into what one process writes.

``python -m viewteach.ray eval MODEL --shards 8 --out DIR`` and ``python -m viewteach.ray rl
MODEL --learners 16 --shards 4 --out DIR`` start (or join) a Ray cluster, run one task per
shard (``evaluate(shard="I/N")`` / ``rl(shard="I/N")``, the CLI's ``--shard``), print each
shard as it finishes, and merge the parts with ``viewteach.merge``: the merged ``eval.csv`` and
``success-map.png`` are the bytes a single ``viewteach eval`` writes; the merged learners are
those of a single ``viewteach rl`` (see ``src/shard.rs``).

What this module owns: shipping the inputs to the tasks and the parts back, the retries, the
progress lines and the merge call. No engine logic is here.

- **No shared file system needed**: the model, a scene file and the demonstrations travel as
  bytes through Ray's object store; each task works in a temporary folder of its node and
  returns its part's files as bytes; the driver writes them under ``OUT/shards/`` and merges.
- **Retries**: a task whose worker dies (killed, out of memory, node lost) is run again by Ray,
  up to ``--retries`` times. A shard is deterministic, so a rerun gives the same part.
- **Cores**: each task asks Ray for ``--cpus-per-task`` CPUs and runs the engine on that many
  threads (``threads=``), so tasks never oversubscribe a node.
- **Where**: ``--address`` is passed to ``ray.init``: none starts a local cluster on this
  machine (a laptop), ``auto`` joins the one started with ``ray start --head`` (or ``ray up``).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import ray

import viewteach

#: Files of an RL shard folder not needed by the merge (the checkpoint is large and only
#: serves ``--resume`` on the node that ran it).
_RL_SKIP = {"checkpoint.safetensors"}


def _scene_arg(scene: str | None) -> tuple[str, bytes] | None:
    """A scene as (file name, bytes) when it is a file here, else as a bundled name."""
    if scene is None:
        return None
    p = Path(scene)
    if p.is_file():
        return (p.name, p.read_bytes())
    return (scene, b"")


def _scene_path(tmp: Path, scene: tuple[str, bytes] | None) -> str | None:
    if scene is None:
        return None
    name, data = scene
    if not data:
        return name
    p = tmp / name
    p.write_bytes(data)
    return str(p)


@ray.remote
def _eval_task(model: bytes, scene: tuple[str, bytes] | None, grid: str | None, rl_start: Any, shard: str, threads: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="viewteach-eval-") as d:
        tmp = Path(d)
        mp = tmp / "model.model"
        mp.write_bytes(model)
        t0 = time.time()
        r = viewteach.evaluate(
            str(mp), scene=_scene_path(tmp, scene), grid=grid, rl_start=rl_start, out=str(tmp / "out"), threads=threads, shard=shard
        )
        part = Path(r["part"])
        return {
            "shard": shard,
            "files": {part.name: part.read_bytes()},
            "seconds": time.time() - t0,
            "summary": f"{int(r['success'].sum())}/{len(r['success'])} succeed",
            "host": os.uname().nodename,
        }


@ray.remote
def _rl_task(model: bytes, demos: list[tuple[str, bytes]], scene: tuple[str, bytes] | None, kwargs: dict, shard: str, threads: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="viewteach-rl-") as d:
        tmp = Path(d)
        mp = tmp / "model.model"
        mp.write_bytes(model)
        paths = []
        for i, (name, data) in enumerate(demos):
            p = tmp / f"demo-{i}-{name}"
            p.write_bytes(data)
            paths.append(str(p))
        out = tmp / "out"
        t0 = time.time()
        s = viewteach.rl(str(mp), str(out), scene=_scene_path(tmp, scene), demos=paths, shard=shard, threads=threads, **kwargs)
        files = {f.name: f.read_bytes() for f in out.iterdir() if f.is_file() and f.name not in _RL_SKIP and not f.name.startswith(".")}
        return {
            "shard": shard,
            "files": files,
            "seconds": time.time() - t0,
            "summary": f"{sum(a and b for a, b in zip(s['success_from_rl_start'], s['success_from_demo_start']))}/{len(s['success_from_rl_start'])} learners succeed",
            "host": os.uname().nodename,
        }


def _init(address: str | None, num_cpus: int | None) -> None:
    if ray.is_initialized():
        return
    if address:
        ray.init(address=address)
    else:
        ray.init(num_cpus=num_cpus, include_dashboard=False)


def _gather(refs: dict, out: Path, progress: Callable[[str], None]) -> list[Path]:
    """Waits for every task, writing each finished shard's files to ``out/shards/I/`` at once."""
    t0 = time.time()
    pending = list(refs)
    dirs = []
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        r = ray.get(done[0])
        d = out / "shards" / r["shard"].split("/")[0]
        d.mkdir(parents=True, exist_ok=True)
        for name, data in r["files"].items():
            tmp = d / f".{name}.tmp"
            tmp.write_bytes(data)
            tmp.replace(d / name)
        dirs.append(d)
        progress(
            f"[{len(dirs)}/{len(refs)}] shard {r['shard']} done on {r['host']} in {r['seconds']:.1f} s: {r['summary']} ({time.time() - t0:.1f} s since the start)"
        )
    return sorted(dirs)


def _gather_and_merge(refs: dict[Any, int], outp: Path, progress: Callable[[str], None]) -> str:
    """Waits for every shard task (``_gather``), merges their folders into ``outp`` and returns
    (and reports) the merge line."""
    dirs = _gather(refs, outp, progress)
    msg = viewteach.merge([str(d) for d in dirs], str(outp))
    progress(msg)
    return msg


def run_eval(
    model: str,
    out: str,
    shards: int,
    *,
    scene: str | None = None,
    grid: str | None = None,
    rl_start: tuple[float, float] | None = None,
    cpus_per_task: int = 1,
    retries: int = 3,
    address: str | None = None,
    num_cpus: int | None = None,
    progress: Callable[[str], None] = print,
) -> str:
    """``viewteach eval`` over ``shards`` Ray tasks, merged into ``out``; returns the merge line."""
    viewteach.Model.load(model)  # a bad file is refused here, by name, before any task starts
    _init(address, num_cpus)
    outp = Path(out)
    m = ray.put(Path(model).read_bytes())
    sc = _scene_arg(scene)
    task = _eval_task.options(num_cpus=cpus_per_task, max_retries=retries)
    refs = {task.remote(m, sc, grid, rl_start, f"{i}/{shards}", cpus_per_task): i for i in range(shards)}
    progress(f"{shards} eval shards submitted, {cpus_per_task} CPU(s) each, to a cluster of {ray.cluster_resources().get('CPU', 0):.0f} CPUs")
    return _gather_and_merge(refs, outp, progress)


def run_rl(
    model: str,
    out: str,
    shards: int,
    *,
    learners: int = 16,
    scene: str | None = None,
    demos: list[str] | None = None,
    cpus_per_task: int = 1,
    retries: int = 3,
    address: str | None = None,
    num_cpus: int | None = None,
    progress: Callable[[str], None] = print,
    **rl_kwargs: Any,
) -> str:
    """``viewteach rl --learners K`` as ``shards`` Ray tasks of K/shards learners each, merged
    into ``out``; ``rl_kwargs`` are ``viewteach.rl``'s (episodes, seed, start, algo, ...).
    The demonstrations default to those the model was trained on, read here."""
    recorded = viewteach.Model.load(model).demos  # a bad file is refused here, by name
    _init(address, num_cpus)
    outp = Path(out)
    demo_paths = demos if demos else recorded
    for p in demo_paths:
        if not Path(p).is_file():
            raise ValueError(f"demos: {p} (recorded in {model}) is not a file here; pass demos=[...] (the RL retraining needs them)")
    m = ray.put(Path(model).read_bytes())
    ds = ray.put([(Path(p).name, Path(p).read_bytes()) for p in demo_paths])
    sc = _scene_arg(scene)
    kwargs = dict(rl_kwargs, learners=learners)
    task = _rl_task.options(num_cpus=cpus_per_task, max_retries=retries)
    refs = {task.remote(m, ds, sc, kwargs, f"{i}/{shards}", cpus_per_task): i for i in range(shards)}
    progress(f"{shards} RL shards of {learners} learners submitted, {cpus_per_task} CPU(s) each")
    return _gather_and_merge(refs, outp, progress)


def _floats2(s: str) -> tuple[float, float]:
    v = [float(x) for x in s.split(",")]
    if len(v) != 2:
        raise argparse.ArgumentTypeError(f"`{s}`: expected x,y")
    return (v[0], v[1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m viewteach.ray", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    for name in ("eval", "rl"):
        p = sub.add_parser(name, help=f"viewteach {name} in shards on Ray")
        p.add_argument("model")
        p.add_argument("--scene")
        p.add_argument("--shards", type=int, required=True)
        p.add_argument("--out", required=True)
        p.add_argument("--cpus-per-task", type=int, default=1)
        p.add_argument("--retries", type=int, default=3, help="reruns of a task whose worker died (default 3)")
        p.add_argument("--address", help="ray.init address: none starts a local cluster, `auto` joins a running one")
        p.add_argument("--num-cpus", type=int, help="CPUs of a local cluster (default: all)")
        if name == "eval":
            p.add_argument("--grid", help="X0:X1:NX,S0:S1:NS (default: the scene's)")
            p.add_argument("--rl-start", type=_floats2)
        else:
            p.add_argument("--learners", type=int, default=16)
            p.add_argument("--episodes", type=int)
            p.add_argument("--seed", type=int, default=1)
            p.add_argument("--start", type=_floats2)
            p.add_argument("--algo", default="paper", choices=["paper", "vsil"])
            p.add_argument("--components")
            p.add_argument("--per-round", type=int, default=8)
            p.add_argument("--demo-share", type=float, help="vsil's demonstration share in distill's fit (default: the scene's)")
            p.add_argument("--schedule", default="normalised", choices=["normalised", "printed"])
            p.add_argument("--demos", nargs="+")
    a = ap.parse_args(argv)
    if a.shards < 1 or a.cpus_per_task < 1 or a.retries < 0:
        ap.error("--shards and --cpus-per-task must be at least 1, --retries at least 0")
    common = dict(scene=a.scene, cpus_per_task=a.cpus_per_task, retries=a.retries, address=a.address, num_cpus=a.num_cpus)
    try:
        if a.cmd == "eval":
            run_eval(a.model, a.out, a.shards, grid=a.grid, rl_start=a.rl_start, **common)
        else:
            run_rl(
                a.model,
                a.out,
                a.shards,
                learners=a.learners,
                demos=a.demos,
                episodes=a.episodes,
                seed=a.seed,
                start=a.start,
                algo=a.algo,
                components=a.components,
                per_round=a.per_round,
                demo_share=a.demo_share,
                schedule=a.schedule,
                **common,
            )
    except (ValueError, OSError, ray.exceptions.RayError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
