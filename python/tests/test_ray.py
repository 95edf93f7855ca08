"""The Ray driver (issue 19) on a local 2-CPU Ray cluster started here: a 4-shard eval and a
4-shard RL run, each with one task's worker killed mid-run (found by Ray's process title
``ray::_eval_task`` / ``ray::_rl_task``): Ray reruns the task and the merged result is the
single-process one, byte for byte (eval CSV and PNG; RL learner models and CSVs without
their wall-time column, learning curve)."""

import os
import signal
import threading
import time

import pytest

if os.environ.get("CI"):
    import ray  # CI installs it (.ci/run): a missing Ray must fail there, not skip
else:
    ray = pytest.importorskip("ray")

import viewteach
import viewteach.ray as vray


@pytest.fixture(scope="module")
def cluster():
    ray.init(num_cpus=2, include_dashboard=False)
    yield
    ray.shutdown()


@pytest.fixture(scope="module")
def trained(push_demo, tmp_path_factory):
    d = tmp_path_factory.mktemp("ray")
    demo = d / "push.demo"
    push_demo.save(str(demo))
    model = d / "push.model"
    viewteach.train("push", [str(demo)], out=str(model), seed=1, epochs=30, threads=2)
    return d, demo, model


class Killer(threading.Thread):
    """Kills (SIGKILL) the first process titled ``ray::NAME`` it sees, once."""

    def __init__(self, name):
        super().__init__(daemon=True)
        self.title = f"ray::{name}".encode()
        self.killed = None
        self.stop = False

    def run(self):
        while not self.stop and self.killed is None:
            for pid in os.listdir("/proc"):
                if not pid.isdigit():
                    continue
                try:
                    with open(f"/proc/{pid}/cmdline", "rb") as f:
                        cmd = f.read().split(b"\0")[0].strip()
                except OSError:
                    continue
                if cmd == self.title:
                    time.sleep(0.3)  # let it get into the engine's work
                    try:
                        os.kill(int(pid), signal.SIGKILL)
                        self.killed = int(pid)
                    except ProcessLookupError:
                        continue
                    return
            time.sleep(0.02)


def without_wall_time(path):
    lines = path.read_text().splitlines()
    wall = lines[0].split(",").index("wall_s")
    return [",".join(c for i, c in enumerate(l.split(",")) if i != wall) for l in lines]


def test_eval_shards_on_ray_with_a_killed_worker_merge_to_one_eval(cluster, trained, tmp_path):
    _, _, model = trained
    grid = "-0.06:0.06:6,-0.04:0.04:6"
    single = tmp_path / "single"
    viewteach.evaluate(str(model), grid=grid, rl_start=(0.0, 0.04), out=str(single), threads=2)
    k = Killer("_eval_task")
    k.start()
    lines = []
    msg = vray.run_eval(str(model), str(tmp_path / "ray"), 4, grid=grid, rl_start=(0.0, 0.04), progress=lines.append)
    k.stop = True
    assert k.killed is not None, "no eval task was seen running to kill"
    assert "merged 4 eval shards of 36 poses" in msg
    assert sum("done on" in l for l in lines) == 4, lines
    for f in ["eval.csv", "success-map.png"]:
        assert (single / f).read_bytes() == (tmp_path / "ray" / f).read_bytes(), f


def test_rl_shards_on_ray_with_a_killed_worker_merge_to_one_run(cluster, trained, tmp_path):
    _, demo, model = trained
    kw = dict(episodes=6, seed=3, start=(0.0, 0.04))
    single = tmp_path / "single"
    viewteach.rl(str(model), str(single), learners=4, demos=[str(demo)], threads=2, **kw)
    k = Killer("_rl_task")
    k.start()
    msg = vray.run_rl(str(model), str(tmp_path / "ray"), 4, learners=4, demos=[str(demo)], progress=lambda _: None, **kw)
    k.stop = True
    assert k.killed is not None, "no RL task was seen running to kill"
    assert "merged 4 RL shards: 4 learners" in msg
    merged = tmp_path / "ray"
    for i in range(4):
        assert (single / f"learner-{i}.model").read_bytes() == (merged / f"learner-{i}.model").read_bytes(), i
        assert without_wall_time(single / f"learner-{i}.csv") == without_wall_time(merged / f"learner-{i}.csv"), i
    assert (single / "learning-curve.png").read_bytes() == (merged / "learning-curve.png").read_bytes()
    assert sorted(p.name for p in (merged / "shards").iterdir()) == ["0", "1", "2", "3"]


def test_ray_driver_refuses_a_bad_model_with_its_message(cluster, tmp_path):
    bad = tmp_path / "bad.model"
    bad.write_bytes(b"not a model")
    with pytest.raises(ValueError, match="bad.model"):
        vray.run_eval(str(bad), str(tmp_path / "out"), 2, grid="0:0.01:2,0:0.01:1", progress=lambda _: None)


def test_ray_cli_passes_demo_share_to_the_engine(cluster, trained, tmp_path, capsys):
    # An out-of-range share reaches the engine's own check through the Ray task: the flag is
    # parsed and forwarded (a share the engine accepts would only change the fit's rows).
    _, demo, model = trained
    argv = ["rl", str(model), "--shards", "1", "--out", str(tmp_path / "o"), "--learners", "1", "--episodes", "1"]
    argv += ["--algo", "vsil", "--demos", str(demo), "--demo-share", "11"]
    assert vray.main(argv) == 1
    assert "--demo-share 11: must be 0 to 10" in capsys.readouterr().err
