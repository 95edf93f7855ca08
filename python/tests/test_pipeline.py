"""The CLI's pipeline from Python: demo files, training, playback and grid evaluation."""

import numpy as np
import pytest

import viewteach


@pytest.fixture(scope="module")
def trained(push_demo, tmp_path_factory):
    d = tmp_path_factory.mktemp("pipeline")
    demo_path = d / "push.demo"
    push_demo.save(str(demo_path))
    model_path = d / "push.model"
    m = viewteach.train("push", [str(demo_path)], out=str(model_path), seed=1, epochs=30, threads=2)
    return d, demo_path, model_path, m


def test_demo_round_trip(push_demo, tmp_path):
    p = tmp_path / "a.demo"
    push_demo.save(str(p))
    back = viewteach.Demo.load(str(p))
    assert len(back) == len(push_demo) and back.maker == "script" and back.active == ["x", "y", "theta"]
    assert back.images.shape == (len(back), 256, 256) and back.images.dtype == np.uint8
    assert back.actions.shape == (len(back), 3) and back.dof.shape == (len(back), 5) and back.cube.shape == (len(back), 7)
    assert np.array_equal(back.images, push_demo.images) and np.array_equal(back.actions, push_demo.actions)


def test_train_writes_the_cli_files_and_loads_back(trained):
    d, _, model_path, m = trained
    assert model_path.exists() and (d / "push-loss.png").exists() and (d / "push-eigen.png").exists()
    back = viewteach.Model.load(str(model_path))
    assert back.stage == "supervised" and back.seed == 1 and len(back.loss_curve) == 30
    assert np.array_equal(back.goal_image, m.goal_image)
    w = back.weights
    assert w["w1"].shape[1] == back.pca_basis.shape[1] + 3 and w["w2"].shape[0] == 4
    assert back.pca_basis.shape[0] == 256 * 256


def test_train_from_demo_objects_matches_train_from_files(push_demo, trained):
    _, _, _, m = trained
    m2 = viewteach.train("push", [push_demo], seed=1, epochs=30, threads=1)
    assert np.array_equal(m2.weights["w1"], m.weights["w1"]), "same demos and seed, any thread count: same weights"


def test_play_and_goal_from_model(trained, tmp_path):
    _, _, model_path, m = trained
    r = viewteach.play(str(model_path), csv=str(tmp_path / "steps.csv"), threads=2)
    assert r["status"] in ("goal", "time_limit", "aborted")
    assert r["frames"].shape[1:] == (256, 256) and r["dof"].shape == (r["frames"].shape[0], 5)
    assert (tmp_path / "steps.csv").read_text().startswith("t,x,y,z,theta,alpha")
    env = viewteach.VectorEnv("push", 1, model=m, seed=0)
    assert np.array_equal(env.goal_image, m.goal_image)


def test_evaluate_grid_writes_csv_and_png(trained, tmp_path):
    _, _, model_path, _ = trained
    r = viewteach.evaluate(str(model_path), grid="-0.01:0.01:2,-0.01:0.01:2", out=str(tmp_path), threads=2)
    assert r["start"].shape == (4, 3) and r["success"].dtype == np.bool_ and r["shape"] == (2, 2)
    csv = (tmp_path / "eval.csv").read_text().splitlines()
    assert csv[0].startswith("x,y,yaw,view_goal_reached,true_success") and len(csv) == 5
    assert (tmp_path / "success-map.png").exists()
    with pytest.raises(ValueError, match="--grid"):
        viewteach.evaluate(str(model_path), grid="nonsense")


def test_scene_mismatch_is_refused(trained):
    _, demo_path, _, _ = trained
    with pytest.raises(ValueError, match="recorded with active DOFs"):
        viewteach.train("pick_place", [str(demo_path)], epochs=1)


def test_rl_runs_the_cli_command(trained, tmp_path):
    _, _, model_path, _ = trained
    s = viewteach.rl(str(model_path), str(tmp_path / "run"), episodes=2, learners=2, threads=2)
    assert len(s["success_from_rl_start"]) == 2 and s["episodes_run"] == 2 and 0.0 <= s["p"] <= 1.0
    assert any((tmp_path / "run").iterdir())


def test_pca_scores_observation(trained):
    _, _, model_path, m = trained
    env = viewteach.VectorEnv("push", 3, model=str(model_path), observation="image+scores", seed=0)
    obs, _ = env.reset(seed=0)
    k = m.pca_basis.shape[1]
    assert obs["image"].shape == (3, 256, 256) and obs["scores"].shape == (3, k) and obs["scores"].dtype == np.float32
    assert obs in env.observation_space
    # Eq. 1 by numpy (f32 reference; the model projects in int8 by default, so compare loosely).
    ref = (obs["image"].reshape(3, -1).astype(np.float32) / 255.0 - m.pca_mean) @ m.pca_basis
    assert np.allclose(obs["scores"], ref, rtol=0.05, atol=0.05 * np.abs(ref).max())
    only = viewteach.VectorEnv("push", 2, model=m, observation="scores", seed=0)
    s, _ = only.reset()
    assert s.shape == (2, k)
    s2, *_ = only.step(np.zeros((2, 3), np.float32))
    assert s2.shape == (2, k)
    with pytest.raises(ValueError, match="need a model"):
        viewteach.VectorEnv("push", 1, observation="scores")
