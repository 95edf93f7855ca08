//! Physics soak: many episodes of random actions, counting every physics fault (non-finite
//! state, exploding velocity, the cube below the table top, i.e. tunnelling) and every
//! non-finite pixel-producing pose, and recording the deepest box penetrations after every step. `viewteach soak` runs 10,000 episodes per scene; the test
//! suite runs a smaller one. Random draws come from a per-episode RNG derived from the seed.

use std::collections::BTreeMap;

use rand::{RngExt, SeedableRng};
use vt_core::{N_DOF, derive_seed};
use vt_physics::world::{Penetrations, penetrations};
use vt_physics::{CubeStart, PhysicsHealth, PhysicsWorlds};

use crate::app::{build_app, set_commands, snapshot};
use crate::scene::Scene;

/// What a soak found.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SoakReport {
    /// Episodes run.
    pub episodes: usize,
    /// Control steps run (episodes × steps).
    pub steps: usize,
    /// Episodes that ended with a physics fault, by reason.
    pub faults: BTreeMap<String, usize>,
    /// Hand or cube states with a NaN or infinity seen at the end of an episode.
    pub non_finite: usize,
    /// Lowest cube-centre height seen at the end of any episode, m.
    pub min_cube_z: f32,
    /// Highest cube-centre height seen at the end of any episode, m (lifted by the fingers).
    pub max_cube_z: f32,
    /// Deepest penetrations seen after any control step of any episode (m), in particular the
    /// cube pressed into the table while the hand touches it.
    pub deepest: Penetrations,
}

impl SoakReport {
    /// No fault of any kind.
    pub fn clean(&self) -> bool {
        self.faults.is_empty() && self.non_finite == 0
    }
}

/// Runs `episodes` episodes of `steps` random actions each (every active DOF uniform in ±2 key
/// increments per step, so the hand also slams into the table and the cube), cube starts
/// uniform over three times the scene's demonstration region, in worlds of `chunk` episodes.
pub fn soak(scene: &Scene, episodes: usize, steps: usize, seed: u64, chunk: usize, mut progress: impl FnMut(usize)) -> SoakReport {
    let mut rep = SoakReport { min_cube_z: f32::INFINITY, max_cube_z: f32::NEG_INFINITY, ..Default::default() };
    let d = &scene.demo;
    let widen = |r: [f32; 2]| {
        let (c, h) = ((r[0] + r[1]) / 2.0, (r[1] - r[0]).abs().max(0.02) * 1.5);
        (c - h, c + h)
    };
    let (xr, yr) = (widen(d.x_range), widen(d.y_range));
    let inc = scene.physics.hand.increment;
    let active = scene.physics.hand.active.clone();
    let mut e0 = 0;
    while e0 < episodes {
        if crate::app::stop_requested() {
            break;
        }
        let n = chunk.min(episodes - e0);
        let mut rngs: Vec<rand::rngs::Xoshiro256PlusPlus> =
            (e0..e0 + n).map(|e| rand::rngs::Xoshiro256PlusPlus::seed_from_u64(derive_seed(seed, e as u64))).collect();
        let starts: Vec<CubeStart> = rngs
            .iter_mut()
            .map(|r| CubeStart { x: r.random_range(xr.0..=xr.1), y: r.random_range(yr.0..=yr.1), yaw: r.random_range(-0.5f32..=0.5) })
            .collect();
        let mut app = build_app(scene, &starts);
        let mut deltas = vec![[0f32; N_DOF]; n];
        for _ in 0..steps {
            for (dl, r) in deltas.iter_mut().zip(rngs.iter_mut()) {
                for dof in &active {
                    dl[dof.index()] = r.random_range(-2.0f32..=2.0) * inc[dof.index()];
                }
            }
            set_commands(&mut app, &deltas);
            app.update();
            for ep in &app.world().resource::<PhysicsWorlds>().0 {
                rep.deepest = rep.deepest.max(penetrations(ep, &scene.physics));
            }
        }
        let world = app.world_mut();
        let mut q = world.query::<&PhysicsHealth>();
        for h in q.iter(world) {
            if let Some(why) = h.fault {
                *rep.faults.entry(why.to_string()).or_default() += 1;
            }
        }
        for s in snapshot(&mut app) {
            let t = s.cube.pose.translation;
            if !(t.is_finite() && s.hand.dof.iter().all(|v| v.is_finite())) {
                rep.non_finite += 1;
                continue;
            }
            rep.min_cube_z = rep.min_cube_z.min(t.z);
            rep.max_cube_z = rep.max_cube_z.max(t.z);
        }
        rep.episodes += n;
        rep.steps += n * steps;
        e0 += n;
        progress(e0);
    }
    rep
}
