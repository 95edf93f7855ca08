//! The ECS world of episodes: smoke test of every bundled scene, determinism, independence of
//! episodes within a batch, and malformed scene files.

mod common;
use common::Scratch;
use std::path::Path;

use viewteach::app::{build_app, frame, set_commands, snapshot};
use viewteach::bench::{spread_starts, sweep_action};
use viewteach::scene::Scene;

fn bundled_scenes() -> Vec<Scene> {
    let mut v: Vec<_> =
        std::fs::read_dir("scenes").unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|x| x == "toml")).collect();
    v.sort();
    assert!(v.len() >= 2, "bundled scenes exist");
    v.iter().map(|p| Scene::load(p).unwrap_or_else(|e| panic!("{e}"))).collect()
}

/// Runs `ticks` control steps of the sweep action; returns every frame and snapshot at the end.
fn run(scene: &Scene, starts: &[vt_physics::CubeStart], ticks: usize) -> (Vec<Vec<u8>>, Vec<viewteach::app::EpisodeSnapshot>) {
    let mut app = build_app(scene, starts);
    for t in 0..ticks {
        let a = sweep_action(scene, t);
        set_commands(&mut app, &vec![a; starts.len()]);
        app.update();
    }
    let frames = (0..starts.len()).map(|k| frame(&app, k).to_vec()).collect();
    (frames, snapshot(&mut app))
}

#[test]
fn every_bundled_scene_loads_spawns_steps_and_renders_without_nan() {
    for scene in bundled_scenes() {
        let starts = spread_starts(&scene, 4);
        let mut app = build_app(&scene, &starts);
        for t in 0..100 {
            let a = sweep_action(&scene, t);
            set_commands(&mut app, &vec![a; starts.len()]);
            app.update();
        }
        for (k, s) in snapshot(&mut app).iter().enumerate() {
            assert!(s.hand.dof.iter().all(|v| v.is_finite()), "{}: NaN hand", scene.meta.name);
            assert!(s.cube.pose.is_finite(), "{}: NaN cube", scene.meta.name);
            let img = frame(&app, k);
            assert_eq!(img.len(), (scene.camera.width * scene.camera.height) as usize);
            assert!(img.iter().any(|&p| p != img[0]), "{}: blank image", scene.meta.name);
        }
    }
}

#[test]
fn same_scene_and_actions_give_bit_identical_images_and_poses() {
    let scene = Scene::load("scenes/pick_place.toml").unwrap();
    let starts = spread_starts(&scene, 3);
    let a = run(&scene, &starts, 60);
    let b = run(&scene, &starts, 60);
    assert_eq!(a.0, b.0, "images");
    assert_eq!(a.1, b.1, "poses");
}

#[test]
fn an_episode_in_a_batch_of_64_matches_the_same_episode_run_alone() {
    let scene = Scene::load("scenes/push.toml").unwrap();
    let starts = spread_starts(&scene, 64);
    let batch = run(&scene, &starts, 60);
    for k in [0usize, 17, 63] {
        let alone = run(&scene, &starts[k..k + 1], 60);
        assert_eq!(batch.0[k], alone.0[0], "episode {k} image");
        assert_eq!(batch.1[k], alone.1[0], "episode {k} state");
    }
    // The batch really is varied: different starts give different images.
    assert_ne!(batch.0[0], batch.0[63]);
}

fn parse_err(text: &str) -> viewteach::scene::SceneError {
    Scene::parse(Path::new("bad.toml"), text).expect_err("must be rejected")
}

fn push_text() -> String {
    std::fs::read_to_string("scenes/push.toml").unwrap()
}

#[test]
fn malformed_scene_files_name_file_line_and_key() {
    let good = push_text();
    let line_of = |needle: &str, text: &str| text.lines().position(|l| l.starts_with(needle)).unwrap() + 1;

    // Unknown key.
    let t = good.replace("mass = 0.1", "mass = 0.1\nmas = 0.2");
    let e = parse_err(&t);
    assert_eq!(e.key.as_deref(), Some("cube.mas"), "{e}");
    assert_eq!(e.line, Some(line_of("mas =", &t)), "{e}");

    // Missing field.
    let t = good.replace("mass = 0.1              # kg\n", "");
    let e = parse_err(&t);
    assert_eq!(e.key.as_deref(), Some("cube.mass"), "{e}");
    assert!(e.line.is_some(), "{e}");

    // Wrong type.
    let t = good.replace("mass = 0.1", "mass = \"heavy\"");
    let e = parse_err(&t);
    assert_eq!(e.key.as_deref(), Some("cube.mass"), "{e}");
    assert_eq!(e.line, Some(line_of("mass =", &t)), "{e}");

    // Out of range.
    let t = good.replace("mass = 0.1", "mass = -0.1");
    let e = parse_err(&t);
    assert_eq!(e.key.as_deref(), Some("cube.mass"), "{e}");
    assert_eq!(e.line, Some(line_of("mass =", &t)), "{e}");
    let shown = e.to_string();
    assert!(shown.starts_with("bad.toml:") && shown.contains("cube.mass"), "{shown}");

    // A learner setting out of range names its key.
    let t = good.replace("vsil_components = ", "vsil_demo_share = -0.5\nvsil_components = ");
    let e = parse_err(&t);
    assert_eq!(e.key.as_deref(), Some("learning.vsil_demo_share"), "{e}");
    for key in ["vsil_refit_every", "vsil_refit_epochs", "vsil_fit_epochs", "vsil_pca_images", "adam_batch"] {
        let t = good.replace("vsil_components = ", &format!("{key} = 0\nvsil_components = "));
        let e = parse_err(&t);
        assert_eq!(e.key.as_deref(), Some(format!("learning.{key}").as_str()), "{e}");
    }
    let t = good.replace("vsil_components = ", "vsil_refit_warm = 3\nvsil_components = ");
    assert_eq!(parse_err(&t).key.as_deref(), Some("learning.vsil_refit_warm"));
    // An optimiser that does not exist, and Adam's rate out of range (checked whether or not
    // a fit uses Adam, as every key is).
    let t = good.replace("vsil_components = ", "vsil_fit = \"lbfgs\"\nvsil_components = ");
    let e = parse_err(&t);
    assert!(e.to_string().contains("lbfgs") && e.line == Some(line_of("vsil_fit =", &t)), "{e}");
    let t = good.replace("vsil_components = ", "adam_rate = 2.0\nvsil_components = ");
    assert_eq!(parse_err(&t).key.as_deref(), Some("learning.adam_rate"));

    // An unknown DOF name and a truncated file are errors too, not panics.
    let e = parse_err(&good.replace("active = [\"x\", \"y\", \"theta\"]", "active = [\"x\", \"w\"]"));
    assert_eq!(e.key.as_deref(), Some("hand.active"), "{e}");
    parse_err(&good[..good.len() / 2]);
    parse_err("");
}

#[test]
fn check_command_reports_bad_files_and_exits_non_zero() {
    let dir = Scratch::new("check");
    let bad = dir.join("neg.toml");
    std::fs::write(&bad, push_text().replace("mass = 0.1", "mass = -1.0")).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_viewteach")).args(["check", "scenes/push.toml"]).arg(&bad).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(!out.status.success());
    assert!(stdout.contains("ok   scenes/push.toml"), "{stdout}");
    assert!(stdout.contains("neg.toml:") && stdout.contains("cube.mass"), "{stdout}");
}

#[test]
fn render_command_writes_a_png_of_the_scene_size() {
    let out = Scratch::file("render", "view.png");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_viewteach"))
        .args(["render", "--cube", "0.02,-0.01", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let img = image::open(&out).unwrap().to_luma8();
    assert_eq!((img.width(), img.height()), (256, 256));
}

#[test]
fn requests_beyond_the_machine_s_memory_are_refused_up_front_with_the_estimate() {
    // 10 million episodes in one benchmark world: refused before anything is built.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_viewteach")).args(["bench", "--episodes", "10000000"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("would need about") && err.contains("GiB") && err.contains("available"), "{err}");
}
