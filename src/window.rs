//! The teaching window (minifb): the live camera view scaled up, a status bar with the active
//! DOFs, the step count and the keys, and the keyboard driving the hand in real time at the
//! scene's control rate.
//!
//! Keys (only the scene's active DOFs respond):
//!
//! | key | DOF |
//! |---|---|
//! | ← / → | x − / + |
//! | ↓ / ↑ | y − / + |
//! | S / W | z − / + |
//! | D / A | θ − / + (A turns counter-clockwise seen from above) |
//! | Q / E | α − / + (E closes the fingers) |
//! | Enter | goal reached: save the demonstration and quit |
//! | Backspace | restart from the initial state |
//! | Esc | quit without saving |

use std::path::Path;

use minifb::{Key, KeyRepeat, Window, WindowOptions};
use vt_core::{Dof, N_DOF};
use vt_physics::{CubeStart, Hand, HandState};
use vt_teaching::{KeyboardKeys, Teacher};

use crate::app::frame;
use crate::demo::{Demo, Maker};
use crate::scene::Scene;
use crate::teach::{all_finished, build_teach_app, take_tracks};

/// Key pairs (minus, plus) per DOF in storage order.
pub const BINDINGS: [(Key, Key, &str); N_DOF] = [
    (Key::Left, Key::Right, "Left/Right"),
    (Key::Down, Key::Up, "Down/Up"),
    (Key::S, Key::W, "S/W"),
    (Key::D, Key::A, "D/A"),
    (Key::Q, Key::E, "Q/E"),
];

const STATUS_H: usize = 58;

/// Runs the teaching window until Enter (saves `out`) or Esc / closing (saves nothing).
pub fn teach(scene: &Scene, start: CubeStart, out: &Path, scale: usize) -> Result<(), String> {
    let (w, h) = (scene.camera.width as usize, scene.camera.height as usize);
    let scale = scale.clamp(1, 4);
    let (ww, wh) = (w * scale, h * scale + STATUS_H);
    let mut window = Window::new("viewteach — teach", ww, wh, WindowOptions::default())
        .map_err(|e| format!("cannot open the teaching window ({e}); is a display (X server) available?"))?;
    window.set_target_fps((1.0 / scene.physics.control_dt()).round() as usize);
    let mut buf = vec![0u32; ww * wh];
    let mut app = build_teach_app(scene, &[start], Teacher::Keyboard);
    let mut steps = 0usize;
    let active = scene.physics.active_mask();
    while window.is_open() {
        if window.is_key_down(Key::Escape) {
            println!("quit without saving");
            return Ok(());
        }
        if window.is_key_pressed(Key::Backspace, KeyRepeat::No) {
            app = build_teach_app(scene, &[start], Teacher::Keyboard);
            steps = 0;
        }
        let mut keys = KeyboardKeys::default();
        for (i, (minus, plus, _)) in BINDINGS.iter().enumerate() {
            if active[i] {
                keys.held[i] = window.is_key_down(*plus) as i8 - window.is_key_down(*minus) as i8;
            }
        }
        keys.finish = window.is_key_pressed(Key::Enter, KeyRepeat::No) || window.is_key_pressed(Key::NumPadEnter, KeyRepeat::No);
        app.world_mut().insert_resource(keys);
        app.update();
        steps += 1;
        if all_finished(&mut app) {
            let track = take_tracks(&mut app).remove(0);
            let demo = Demo::from_track(scene, &track, Maker::Person, start);
            demo.save(out).map_err(|e| e.to_string())?;
            println!("wrote {}: {} records", out.display(), demo.len());
            return Ok(());
        }
        let dof = {
            let world = app.world_mut();
            world.query_filtered::<&HandState, bevy_ecs::query::With<Hand>>().iter(world).next().map(|s| s.dof).unwrap_or([0.0; N_DOF])
        };
        draw(&mut buf, ww, wh, frame(&app, 0), w, h, scale);
        let mut line1 = format!("step {steps:4} ");
        let mut line2 = String::new();
        for d in Dof::ALL {
            if active[d.index()] {
                let v = dof[d.index()];
                line1.push_str(&if d.is_angle() { format!(" {}={:+.2}rad", d.name(), v) } else { format!(" {}={:+.3}m", d.name(), v) });
                line2.push_str(&format!("{} {}  ", d.name(), BINDINGS[d.index()].2));
            }
        }
        line2.push_str("Enter save  Bksp restart  Esc quit");
        let y0 = (h * scale) as f32;
        crate::text::draw_text_u32(&mut buf, ww, wh, 6.0, y0 + 6.0, 17.0, &line1, [255, 255, 255]);
        crate::text::draw_text_u32(&mut buf, ww, wh, 6.0, y0 + 31.0, 15.0, &line2, [170, 210, 255]);
        window.update_with_buffer(&buf, ww, wh).map_err(|e| format!("window update failed: {e}"))?;
    }
    println!("window closed without saving");
    Ok(())
}

fn draw(buf: &mut [u32], ww: usize, wh: usize, img: &[u8], w: usize, h: usize, scale: usize) {
    buf.fill(0x0020_2020);
    for y in 0..h * scale {
        let src = &img[(y / scale) * w..(y / scale + 1) * w];
        let row = &mut buf[y * ww..y * ww + w * scale];
        for (x, px) in row.iter_mut().enumerate() {
            let g = src[x / scale] as u32;
            *px = (g << 16) | (g << 8) | g;
        }
    }
    let _ = wh;
}
