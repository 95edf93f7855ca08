//! Rasterizer tests: exact golden images, watertight shared edges, sensitivity and repeatability.
//!
//! Golden images live in `tests/golden/`. Regenerate them with `VIEWTEACH_BLESS=1 cargo test
//! --test raster`; a failing comparison writes `target/golden-diff/<name>.png` (red where the
//! pixels differ) and the rendered image beside it.

use std::path::PathBuf;

use glam::Vec3;
use viewteach::scene::Scene;
use vt_camera::raster::{self, fill_triangle};
use vt_core::{BoxShape, Pose};
use vt_physics::world::{build_episode_world, scene_shapes, write_poses};
use vt_physics::{CubeStart, SHAPES_PER_EPISODE};

fn push() -> Scene {
    Scene::load("scenes/push.toml").unwrap()
}

/// Renders selected shapes of the push scene with the hand at `hand` and the cube at `cube`.
fn render(scene: &Scene, cube: CubeStart, hand: [f32; 5], keep: &[usize]) -> Vec<u8> {
    let cfg = &scene.physics;
    let ep = build_episode_world(cfg, cube, hand);
    let mut poses = [Pose::IDENTITY; SHAPES_PER_EPISODE];
    write_poses(&ep, &mut poses);
    let all = scene_shapes(cfg).shapes;
    let shapes: Vec<BoxShape> = keep.iter().map(|&i| all[i]).collect();
    let sel: Vec<Pose> = keep.iter().map(|&i| poses[i]).collect();
    let cam = scene.camera.intrinsics();
    let mut image = vec![0u8; cam.width * cam.height];
    let mut depth = vec![0f32; cam.width * cam.height];
    raster::clear(&cam, &mut image, &mut depth);
    raster::draw_boxes(&cam, &shapes, &sel, &mut image, &mut depth);
    image
}

fn golden(name: &str, image: &[u8], w: u32, h: u32) {
    let path = PathBuf::from(format!("tests/golden/{name}.png"));
    if std::env::var_os("VIEWTEACH_BLESS").is_some() {
        viewteach::io::write_gray_png(&path, w, h, image).unwrap();
        return;
    }
    let want = image::open(&path).unwrap_or_else(|e| panic!("{}: {e} (bless with VIEWTEACH_BLESS=1)", path.display())).to_luma8();
    assert_eq!((want.width(), want.height()), (w, h), "{name}: golden size");
    let differing = want.as_raw().iter().zip(image).filter(|(a, b)| a != b).count();
    if differing > 0 {
        let dir = PathBuf::from("target/golden-diff");
        std::fs::create_dir_all(&dir).unwrap();
        let mut diff = image::RgbImage::new(w, h);
        for (i, (a, b)) in want.as_raw().iter().zip(image).enumerate() {
            let px = if a != b { [255, 0, 0] } else { [*b / 2, *b / 2, *b / 2] };
            diff.put_pixel(i as u32 % w, i as u32 / w, image::Rgb(px));
        }
        diff.save(dir.join(format!("{name}.png"))).unwrap();
        viewteach::io::write_gray_png(&dir.join(format!("{name}.actual.png")), w, h, image).unwrap();
        panic!("{name}: {differing} pixels differ from {}; diff in target/golden-diff/", path.display());
    }
}

#[test]
fn golden_cube_alone() {
    let s = push();
    let img = render(&s, CubeStart { x: 0.02, y: 0.01, yaw: 0.3 }, s.physics.hand.initial, &[1]);
    assert!(img.iter().any(|&p| p > 200), "cube is drawn bright");
    golden("cube_alone", &img, s.camera.width, s.camera.height);
}

#[test]
fn golden_hand_alone() {
    let s = push();
    let hand = [0.0, 0.02, 0.08, 0.4, 0.25];
    let img = render(&s, CubeStart { x: 0.0, y: 0.0, yaw: 0.0 }, hand, &[2, 3, 4, 5, 6, 7, 8]);
    golden("hand_alone", &img, s.camera.width, s.camera.height);
}

#[test]
fn golden_occlusion_hand_in_front_of_cube() {
    let s = push();
    // The hand is between the camera (at −y) and the cube.
    let hand = [0.03, -0.06, 0.1, 0.0, 0.0];
    let all: Vec<usize> = (0..SHAPES_PER_EPISODE).collect();
    let img = render(&s, CubeStart { x: 0.03, y: 0.03, yaw: 0.0 }, hand, &all);
    golden("occlusion", &img, s.camera.width, s.camera.height);
    // Occlusion is real: the hand hides part of the cube that is visible without it.
    let cube_only = render(&s, CubeStart { x: 0.03, y: 0.03, yaw: 0.0 }, hand, &[0, 1]);
    let hidden = img.iter().zip(&cube_only).filter(|(a, b)| **b > 200 && **a < 100).count();
    assert!(hidden > 20, "hand hides {hidden} cube pixels");
}

#[test]
fn shared_edges_leave_no_gap_and_draw_no_pixel_twice() {
    // A jittered 9 × 9 vertex grid over a rectangle with non-integer corners, split into
    // triangles along alternating diagonals: every pixel centre inside the rectangle must be
    // covered exactly once, every pixel outside never.
    let (w, h) = (64usize, 48usize);
    let (x0, y0, x1, y1) = (3.3f32, 2.7f32, 60.6f32, 45.2f32);
    let n = 8;
    let mut v = vec![Vec3::ZERO; (n + 1) * (n + 1)];
    let mut seed = 12345u32;
    let mut jitter = || {
        seed = seed.wrapping_mul(1664525).wrapping_add(1013904223);
        (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
    };
    for j in 0..=n {
        for i in 0..=n {
            let mut x = x0 + (x1 - x0) * i as f32 / n as f32;
            let mut y = y0 + (y1 - y0) * j as f32 / n as f32;
            if i > 0 && i < n {
                x += jitter() * 4.0;
            }
            if j > 0 && j < n {
                y += jitter() * 4.0;
            }
            v[j * (n + 1) + i] = Vec3::new(x, y, 0.5);
        }
    }
    let mut count = vec![0u8; w * h];
    for j in 0..n {
        for i in 0..n {
            let a = v[j * (n + 1) + i];
            let b = v[j * (n + 1) + i + 1];
            let c = v[(j + 1) * (n + 1) + i];
            let d = v[(j + 1) * (n + 1) + i + 1];
            let tris = if (i + j) % 2 == 0 { [[a, b, d], [a, d, c]] } else { [[a, b, c], [b, d, c]] };
            for t in tris {
                fill_triangle(t, w, h, |row, xa, xb, _, _| {
                    for x in xa..xb {
                        count[row * w + x] += 1;
                    }
                });
            }
        }
    }
    for y in 0..h {
        for x in 0..w {
            let (cx, cy) = (x as f32 + 0.5, y as f32 + 0.5);
            let inside = cx >= x0 && cx < x1 && cy >= y0 && cy < y1;
            assert_eq!(count[y * w + x], inside as u8, "pixel ({x}, {y}) covered {} times", count[y * w + x]);
        }
    }
}

#[test]
fn moving_the_cube_one_centimetre_changes_the_image_and_rendering_repeats_exactly() {
    let s = push();
    let all: Vec<usize> = (0..SHAPES_PER_EPISODE).collect();
    let a = render(&s, CubeStart { x: 0.0, y: 0.0, yaw: 0.0 }, s.physics.hand.initial, &all);
    let b = render(&s, CubeStart { x: 0.01, y: 0.0, yaw: 0.0 }, s.physics.hand.initial, &all);
    let again = render(&s, CubeStart { x: 0.0, y: 0.0, yaw: 0.0 }, s.physics.hand.initial, &all);
    let mad: f64 = a.iter().zip(&b).map(|(p, q)| (*p as f64 - *q as f64).abs()).sum::<f64>() / a.len() as f64;
    println!("mean absolute pixel difference for 1 cm: {mad:.4}");
    assert!(mad > 0.0);
    assert_eq!(a, again, "the same state renders the same bytes");
    // Table, cube and hand are distinct gray levels.
    let shapes = scene_shapes(&s.physics).shapes;
    let (t, c, hnd) = (shapes[0].albedo, shapes[1].albedo, shapes[2].albedo);
    assert!((t - c).abs() > 0.2 && (t - hnd).abs() > 0.2 && (c - hnd).abs() > 0.2);
}

#[test]
fn frames_over_the_static_layer_equal_full_renders_bit_for_bit() {
    // The camera renders the table once and draws only the moving boxes over it, restoring only
    // the rows the frame's previous draw touched (image) and the rows this draw touched (the
    // thread's depth buffer); that must give exactly the pixels of drawing everything, whatever
    // the hand and cube do, frame after frame, with two layers taking turns on one thread, and
    // the returned rows must hold every row that differs from the layer.
    let scene = push();
    let cam = scene.camera.intrinsics();
    let shapes = scene_shapes(&scene.physics);
    let n = cam.width * cam.height;
    let starts = [(0.0f32, 0.0f32), (0.03, -0.02), (-0.05, 0.04), (0.08, 0.08), (0.30, 0.30)];
    let poses_of = |i: usize, j: usize| {
        let (cx, cy) = starts[(i + j) % starts.len()];
        let mut hand = scene.physics.hand.initial;
        hand[0] += 0.01 * i as f32 - 0.02 * j as f32;
        hand[2] = 0.01 + 0.02 * i as f32 + 0.03 * j as f32;
        hand[4] = 0.1 * i as f32;
        let ep = build_episode_world(&scene.physics, CubeStart { x: cx, y: cy, yaw: 0.2 * i as f32 }, hand);
        let mut poses = [Pose::IDENTITY; SHAPES_PER_EPISODE];
        write_poses(&ep, &mut poses);
        poses
    };
    let layers = [vt_camera::StaticLayer::new(&cam, &shapes, &poses_of(0, 0)), vt_camera::StaticLayer::new(&cam, &shapes, &poses_of(0, 0))];
    assert_ne!(layers[0].id, layers[1].id);
    // Two frames, one per layer, each carried from draw to draw with its rows.
    let mut over = [vec![1u8; n], vec![7u8; n]];
    let mut rows = [vt_camera::Rows::all(cam.height); 2];
    let mut checked = 0;
    for i in 0..starts.len() {
        for j in 0..3 {
            let poses = poses_of(i, j);
            let mut full = vec![0u8; n];
            vt_camera::render_frame(&cam, &shapes, &poses, &mut full);
            for k in [0, 1, 1, 0] {
                rows[k] = vt_camera::render_frame_over(&cam, &layers[k], &shapes, &poses, &mut over[k], rows[k]);
                assert_eq!(full, over[k], "pose {i}.{j}, layer {k}: layered render differs");
                let w = cam.width;
                for r in (0..cam.height).filter(|r| !rows[k].range(cam.height).contains(r)) {
                    assert_eq!(full[r * w..(r + 1) * w], layers[k].image[r * w..(r + 1) * w], "row {r} outside the returned rows");
                }
            }
            assert!(full.iter().any(|&p| p != layers[0].image[0]), "pose {i}: the frame shows something");
            checked += 1;
        }
    }
    assert_eq!(checked, 15);
}
