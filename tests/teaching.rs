//! Teaching: scripted demonstrations over the demonstration region, replay, demo files and
//! their errors.

mod common;
use common::{Scratch, ScratchFile};
use std::path::Path;

use viewteach::bench::spread_starts;
use viewteach::demo::Demo;
use viewteach::scene::Scene;
use viewteach::teach::{demo_outcome, replay, scripted_demos};
use vt_physics::CubeStart;

fn grid5(scene: &Scene) -> Vec<CubeStart> {
    scene.demo.grid(5, 5, scene.physics.cube.yaw)
}

#[test]
fn scripted_demos_succeed_from_every_start_of_a_5x5_grid_for_both_tasks() {
    for name in ["push", "pick_place"] {
        let scene = Scene::load(format!("scenes/{name}.toml")).unwrap();
        let starts = grid5(&scene);
        let demos = scripted_demos(&scene, &starts);
        let mut lens = Vec::new();
        for (d, s) in demos.iter().zip(&starts) {
            let o = demo_outcome(&scene, d);
            assert!(o.success, "{name} from ({:.3}, {:.3}, yaw {:.2}): {o:?} after {} records", s.x, s.y, s.yaw, d.len());
            lens.push(d.len());
            // Non-zero actions only on active DOFs, and the last record is the goal with Δx = 0.
            let last = d.len() - 1;
            assert!(d.action_full(last).iter().all(|a| *a == 0.0));
            for t in 0..d.len() {
                let a = d.action_full(t);
                for dof in vt_core::Dof::ALL {
                    if !scene.physics.hand.active.contains(&dof) {
                        assert_eq!(a[dof.index()], 0.0);
                    }
                }
            }
        }
        println!("{name}: records per demo {:?}", lens);
        assert!(lens.iter().all(|&l| l < viewteach::teach::MAX_DEMO_STEPS), "{name}: no demo was cut off");
        // The demonstration from the scene's own start is about 100 steps, as in the paper.
        let own = scripted_demos(&scene, &[viewteach::app::scene_start(&scene)]).remove(0);
        assert!((60..=120).contains(&own.len()), "{name}: {} steps from the scene's start", own.len());
    }
}

#[test]
fn scripted_demos_are_deterministic_and_replay_bit_for_bit() {
    for name in ["push", "pick_place"] {
        let scene = Scene::load(format!("scenes/{name}.toml")).unwrap();
        let start = spread_starts(&scene, 1)[0];
        let a = scripted_demos(&scene, &[start]).remove(0);
        let b = scripted_demos(&scene, &[start]).remove(0);
        assert_eq!(a, b, "{name}: same start, same demo");
        let r = replay(&scene, &a);
        assert!(r.identical(), "{name}: {r:?}");
        // A replay with one altered action does differ (the check can fail).
        let mut c = a.clone();
        let k = c.actions.iter().position(|v| *v != 0.0).unwrap();
        c.actions[k] = -c.actions[k];
        assert!(!replay(&scene, &c).identical(), "{name}: altered actions must not replay identically");
    }
}

fn tmp(name: &str) -> ScratchFile {
    Scratch::file("teach", name)
}

fn push_demo() -> (Scene, Demo) {
    let scene = Scene::load("scenes/push.toml").unwrap();
    let start = CubeStart { x: 0.0, y: 0.0, yaw: 0.0 };
    let d = scripted_demos(&scene, &[start]).remove(0);
    (scene, d)
}

#[test]
fn demo_files_round_trip_and_match_their_scene() {
    let (scene, d) = push_demo();
    let p = tmp("rt.demo");
    d.save(&p).unwrap();
    let back = Demo::load(&p).unwrap();
    assert_eq!(back, d);
    back.check_matches(&scene, &p).unwrap();
    assert!(!p.with_file_name(".rt.demo.tmp").exists());
}

#[test]
fn bad_demo_files_give_clear_errors_naming_the_file() {
    let (scene, d) = push_demo();
    let good = d.to_bytes().unwrap();
    let check = |name: &str, bytes: &[u8], needle: &str| {
        let p = tmp(name);
        std::fs::write(&p, bytes).unwrap();
        let e = Demo::load(&p).expect_err(name);
        let s = e.to_string();
        assert!(s.starts_with(&p.display().to_string()), "{s}");
        assert!(s.contains(needle), "{name}: `{s}` should mention `{needle}`");
    };
    check("truncated.demo", &good[..good.len() / 3], "truncated or corrupt");
    check("empty.demo", &[], "truncated or corrupt");
    check("garbage.demo", b"this is not a demo file at all, just text", "truncated or corrupt");

    // Wrong shapes: `actions` claims [A, T] instead of [T, A] (same byte count).
    let t = d.len();
    let shape = replace_once(&good, format!("[{t},3]").as_bytes(), format!("[3,{t}]").as_bytes());
    check("shape.demo", &shape, "tensor `actions` has shape");

    let mut nan = d.clone();
    nan.dof[7] = f32::NAN;
    check("nan.demo", &nan.to_bytes().unwrap(), "non-finite");

    let v2 = replace_once(&good, b"\"format_version\":\"1\"", b"\"format_version\":\"9\"");
    check("version.demo", &v2, "format_version 9");

    // Another scene / other DOFs / other image size.
    let pick = Scene::load("scenes/pick_place.toml").unwrap();
    let p = tmp("mismatch.demo");
    d.save(&p).unwrap();
    let e = d.check_matches(&pick, &p).unwrap_err().to_string();
    assert!(e.contains("active DOFs"), "{e}");
    let mut small = scene.clone();
    small.camera.width = 128;
    assert!(d.check_matches(&small, &p).unwrap_err().to_string().contains("128"));
    let mut edited = scene.clone();
    edited.text = edited.text.replace("friction = 0.6", "friction = 0.7");
    assert!(d.check_matches(&edited, &p).unwrap_err().to_string().contains("hash"));
    let _ = Path::new("");
}

/// Replaces the first occurrence of `from` by `to` (same length) in `bytes`.
fn replace_once(bytes: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
    assert_eq!(from.len(), to.len());
    let i = bytes.windows(from.len()).position(|w| w == from).expect("pattern in header");
    let mut v = bytes.to_vec();
    v[i..i + to.len()].copy_from_slice(to);
    v
}

#[test]
fn human_style_demos_hesitate_like_a_person_yet_succeed_and_are_seeded() {
    use viewteach::demo::Maker;
    use viewteach::teach::human_demos;
    for name in ["push", "pick_place"] {
        let scene = Scene::load(format!("scenes/{name}.toml")).unwrap();
        // The corners and centre of the demo region, each with its own seed.
        let all = scene.demo.grid(3, 3, scene.physics.cube.yaw);
        let starts: Vec<CubeStart> = [0, 2, 4, 6, 8].iter().map(|&i| all[i]).collect();
        let seeds: Vec<u64> = (1..=starts.len() as u64).collect();
        let demos = human_demos(&scene, &starts, &seeds);
        let scripted = scripted_demos(&scene, &starts);
        for ((d, s), (seed, sd)) in demos.iter().zip(&starts).zip(seeds.iter().zip(&scripted)) {
            let o = demo_outcome(&scene, d);
            assert!(o.success, "{name} seed {seed} from ({:.3}, {:.3}, yaw {:.2}): {o:?}", s.x, s.y, s.yaw);
            assert_eq!(d.maker, Maker::ScriptHuman(*seed));
            let idle = |t: usize| d.action_full(t).iter().all(|a| *a == 0.0);
            // Idle frames at the start and at the end, pauses in between, and more records
            // than the steady script needs.
            assert!((0..5).all(idle), "{name} seed {seed}: no idle start");
            assert!((d.len() - 6..d.len()).all(idle), "{name} seed {seed}: no idle end");
            let first = (0..d.len()).position(|t| !idle(t)).unwrap();
            let last = (0..d.len()).rposition(|t| !idle(t)).unwrap();
            let pauses = (first..last).filter(|&t| idle(t)).count();
            assert!(pauses >= 3, "{name} seed {seed}: {pauses} idle frames between the first and last press");
            assert!(d.len() > sd.len(), "{name} seed {seed}: {} records vs the script's {}", d.len(), sd.len());
            println!(
                "{name} seed {seed}: {} records (script {}), {pauses} pause frames, final distance {:.4}",
                d.len(),
                sd.len(),
                o.final_distance
            );
        }
        // Seeded: the same seed gives the same demonstration, another seed another one, and the
        // file round-trips with its maker and seed.
        assert_eq!(human_demos(&scene, &starts[..1], &[1]).remove(0), demos[0]);
        assert_ne!(human_demos(&scene, &starts[..1], &[99]).remove(0).actions, demos[0].actions);
        let p = tmp(&format!("{name}-human.demo"));
        demos[0].save(&p).unwrap();
        assert_eq!(Demo::load(&p).unwrap(), demos[0]);
        assert!(replay(&scene, &demos[0]).identical());
    }
}
