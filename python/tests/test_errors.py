"""Engine errors cross as ValueError with the CLI's messages."""

import re

import numpy as np
import pytest

import viewteach
from conftest import scene_file, set_key


def test_bad_scene_names_file_line_and_key(tmp_path):
    path = scene_file(tmp_path, "push", lambda t: set_key(t, "mass", -1.0))
    line = next(i for i, l in enumerate(open(path).read().splitlines(), 1) if l.startswith("mass ="))
    with pytest.raises(ValueError, match=re.escape(f"{path}:{line}: key `cube.mass`")):
        viewteach.VectorEnv(path, 2)
    with pytest.raises(ValueError, match=re.escape(f"{path}:{line}")):
        viewteach.check_scene(path)


def test_unknown_key_and_missing_file(tmp_path):
    path = scene_file(tmp_path, "push", lambda t: t.replace("[cube]\n", "[cube]\nmas = 1\n", 1))
    with pytest.raises(ValueError, match=re.escape(path) + r":\d+"):
        viewteach.VectorEnv(path, 1)
    with pytest.raises(ValueError, match="cannot read"):
        viewteach.VectorEnv(str(tmp_path / "nope.toml"), 1)


def test_bad_action_shapes():
    env = viewteach.VectorEnv("push", 2, seed=0)
    env.reset()
    for bad in [np.zeros((2, 2)), np.zeros((3, 3)), np.zeros(6), np.zeros((2, 3, 1))]:
        with pytest.raises(ValueError, match="shape"):
            env.step(bad)
    # The native layer checks too (for callers that bypass the wrapper).
    with pytest.raises(ValueError, match="expected \\(num_envs, active DOFs\\) = \\(2, 3\\)"):
        env._env.step(np.zeros((2, 2), np.float32))
    single = viewteach.make("push")
    single.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        single.step(np.zeros(2, np.float32))


def test_bad_arguments():
    with pytest.raises(ValueError, match="num_envs"):
        viewteach.VectorEnv("push", 0)
    with pytest.raises(ValueError, match="threads"):
        viewteach.VectorEnv("push", 1, threads=0)
    with pytest.raises(ValueError, match="starts"):
        viewteach.VectorEnv("push", 3, starts=[(0, 0, 0), (0, 0, 0)])
    env = viewteach.VectorEnv("push", 2, seed=0)
    with pytest.raises(ValueError, match="reset_mask"):
        env.reset(options={"reset_mask": np.array([True])})
    with pytest.raises(ValueError, match="unknown options"):
        env.reset(options={"bogus": 1})


def test_bad_demo_and_model_files(tmp_path):
    p = tmp_path / "x.demo"
    p.write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match=re.escape(str(p)) + ": not a readable safetensors file"):
        viewteach.Demo.load(str(p))
    with pytest.raises(ValueError, match=re.escape(str(p))):
        viewteach.Model.load(str(p))
