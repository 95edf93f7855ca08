//! Where the camera shows the cube (not in the paper; `--components cubeview` of `--algo vsil`).
//!
//! Owns [`CubeView`] (the empty table as the camera draws it, and the hand's geometry) and the
//! system [`cube_view_inputs`] that writes [`vt_core::CubeViewBatch`]: per slot, the centroid
//! and the area of the pixels that differ from the empty table and that the hand, drawn from
//! its own DOFs, does not cover, and the centroid's offset from the palm's centre as the camera
//! projects it (where the cube is seen relative to the hand). A network with `cube_inputs`
//! reads them beside its factor scores (`vt_policy::Policy::input`).
//!
//! Why: pick-and-place's distilled networks fail by not stopping x above the cube (the
//! twelfth session's seed 4 pressed x− fourteen times with the cube four presses away): ten
//! to twenty principal components of the oblique view do not tell the hand's x from the
//! cube's to within a key press. The centroid of what is left of the view once the table and
//! the hand are taken out is where the camera sees the cube.
//!
//! View-based: the inputs come from the frame, the empty table (rendered once from the scene,
//! no cube) and the hand's silhouette from its own DOFs ([`crate::masked::with_silhouette`]), never
//! from the cube's pose or from which object the renderer drew at a pixel.

use bevy_ecs::prelude::*;
use rayon::prelude::*;
use vt_camera::{FrameBatch, Intrinsics};
use vt_core::{BoxShape, CUBE_VIEW_INPUTS, CubeViewBatch, N_DOF, Slot};
use vt_physics::kinematic::{HAND_BOXES, KinematicParams};
use vt_physics::{EpisodeBodies, Hand, HandState};

/// The area input's scale: the share of the image covered, times this (a 4 cm cube seen whole
/// is a few percent of the view).
pub const AREA_SCALE: f32 = 50.0;

/// What [`cube_view_inputs`] needs besides the frames (see the module docs).
#[derive(Resource, Debug, Clone)]
pub struct CubeView {
    /// The camera the frames were drawn with.
    pub cam: Intrinsics,
    /// The hand's boxes (palm, thumb 1–3, index 1–3).
    pub hand: [BoxShape; HAND_BOXES],
    /// Forward kinematics of the hand.
    pub kin: KinematicParams,
    /// The empty table as the camera draws it, 8-bit.
    pub background: Vec<u8>,
}

impl CubeView {
    /// The inputs of one view `img` seen with the hand at `dof` (module docs): centroid column
    /// and row in [−1, 1], area share × [`AREA_SCALE`], and the centroid minus the palm centre's
    /// projection (column, row, same units); zeros when no pixel is left.
    pub fn inputs(&self, img: &[u8], dof: &[f32; N_DOF]) -> [f32; CUBE_VIEW_INPUTS] {
        let (w, h) = (self.cam.width, self.cam.height);
        let n = w * h;
        assert_eq!(img.len(), n, "image size");
        assert_eq!(self.background.len(), n, "background size");
        crate::masked::with_silhouette(&self.cam, &self.hand, &self.kin, dof, |depth, _| {
            let (mut count, mut sum_c, mut sum_r) = (0u64, 0u64, 0u64);
            for (r, ((row, bg), d)) in img.chunks_exact(w).zip(self.background.chunks_exact(w)).zip(depth.chunks_exact(w)).enumerate() {
                if row == bg {
                    continue;
                }
                for (c, ((a, b), d)) in row.iter().zip(bg).zip(d).enumerate() {
                    if a != b && !d.is_finite() {
                        count += 1;
                        sum_c += c as u64;
                        sum_r += r as u64;
                    }
                }
            }
            if count == 0 {
                return [0.0; CUBE_VIEW_INPUTS];
            }
            let centre = |sum: u64, size: usize| ((sum as f64 / count as f64 + 0.5) / (size as f64 / 2.0) - 1.0) as f32;
            let (c, r) = (centre(sum_c, w), centre(sum_r, h));
            // The palm's centre (the hand's x, y, z) in the same units: clip space → x right,
            // y down, as the rasterizer maps it.
            let p = self.cam.view_proj * glam::Vec4::new(dof[0], dof[1], dof[2], 1.0);
            let (pc, pr) = (p.x / p.w, -p.y / p.w);
            [c, r, count as f32 / n as f32 * AREA_SCALE, c - pc, r - pr]
        })
    }
}

/// Writes every slot's [`CubeViewBatch`] row from its frame and its hand's DOFs when a
/// [`CubeView`] exists (a slot without an agent keeps zeros). In [`vt_core::SimSet::Project`]
/// of the tick and of the reset, after the render. Reads [`FrameBatch`], [`HandState`].
pub fn cube_view_inputs(
    view: Option<Res<CubeView>>,
    frames: Res<FrameBatch>,
    mut batch: ResMut<CubeViewBatch>,
    agents: Query<(&Slot, &EpisodeBodies)>,
    hands: Query<&HandState, With<Hand>>,
    mut dofs: Local<Vec<Option<[f32; N_DOF]>>>,
) {
    let Some(view) = view else {
        return;
    };
    let n = frames.frame_len();
    let b = frames.pixels.len() / n;
    dofs.clear();
    dofs.resize(b, None);
    for (slot, bodies) in &agents {
        if let (Some(d), Ok(h)) = (dofs.get_mut(slot.index()), hands.get(bodies.hand)) {
            *d = Some(h.dof);
        }
    }
    batch.0.resize(b, [0.0; CUBE_VIEW_INPUTS]);
    batch.0.par_iter_mut().zip(frames.pixels.par_chunks(n)).zip(dofs.par_iter()).for_each(|((out, img), dof)| {
        *out = dof.map(|d| view.inputs(img, &d)).unwrap_or([0.0; CUBE_VIEW_INPUTS]);
    });
}
