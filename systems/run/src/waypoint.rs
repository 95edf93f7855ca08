//! The view-based carry waypoint of pick-and-place ([`vt_learning::Waypoint`], not in the
//! paper), built from the demonstrations' own images and hand DOFs — never from the cube's pose
//! they recorded.
//!
//! Eq. (14)'s goal image shows the cube at the goal with the hand open above it; a cube slid
//! along the table to the goal matches it as well as a placed one, and measured (2026-12-16) the
//! RL learners' view-based goals on pick-and-place were slides. The waypoint asks that, before
//! the goal counts, some view taken with the hand lifted looked like the demonstration carrying
//! the cube.
//!
//! Which of a demonstration's views are "carrying" is read from its hand DOFs alone: after the
//! lowest point of the hand (the grasp), the views with the hand at least [`LIFT`] above it and
//! the fingers bent at least half as far as the demonstration ever bent them. The threshold on
//! D_I is [`DISTANCE_FRACTION`] of the D_I between the demonstration's first carrying view and
//! its view at the grasp (0.0051 for the bundled demonstration). Measured 2026-12-16
//! (`cargo run --release --example waypoint -- scenes/pick_place.toml [learner.model]`): the SL
//! policy's five picks on the 45-pose grid come within 0.0000–0.0032 of a carrying view, its ten
//! slides never lift the hand; with the fraction at 0.5 (D_I ≤ 0.0127) vsil learners learned
//! to pass it without carrying — the cube raised 0–2 cm and dropped, or left beside the lifted
//! hand, at 0.0091–0.0123 — in 25 of their 45 × 4 grid episodes; at 0.2 none did.

use crate::demo::Demo;
use crate::scene::{Scene, Task};
use vt_learning::Waypoint;
use vt_learning::reward::image_distance;

/// How far above its grasp height the hand is lifted in the views compared (m).
pub const LIFT: f32 = 0.03;
/// The D_I threshold as a fraction of the D_I between the grasp view and the first lifted one.
pub const DISTANCE_FRACTION: f32 = 0.2;

/// The waypoint of `scene`'s task from its demonstrations: `None` for pushing (nothing to
/// carry) or without a demonstration that lifts.
pub fn from_demos(scene: &Scene, demos: &[Demo]) -> Option<Waypoint> {
    if scene.meta.task != Task::PickPlace {
        return None;
    }
    let (mut images, mut hand) = (Vec::new(), Vec::new());
    let (mut min_z, mut min_alpha, mut scale) = (f32::INFINITY, f32::INFINITY, f32::INFINITY);
    for d in demos {
        let t = d.len();
        let z = |i: usize| d.dof_at(i)[2];
        let alpha = |i: usize| d.dof_at(i)[4];
        let bend = (0..t).map(alpha).fold(0.0, f32::max);
        let a0 = 0.5 * bend;
        let Some(grasp) = (0..t).find(|&i| bend > 0.0 && alpha(i) >= a0) else { continue };
        let z0 = z(grasp) + LIFT;
        let carry: Vec<usize> = (grasp..t).filter(|&i| z(i) >= z0 && alpha(i) >= a0).collect();
        let Some(&first) = carry.first() else { continue };
        scale = scale.min(image_distance(d.frame(first), d.frame(grasp)));
        for &i in &carry {
            images.extend_from_slice(d.frame(i));
            hand.push([d.dof_at(i)[0], z(i)]);
        }
        min_z = min_z.min(z0);
        min_alpha = min_alpha.min(a0);
    }
    (!images.is_empty()).then(|| Waypoint { images, hand, min_z, min_alpha, max_distance: DISTANCE_FRACTION * scale })
}
