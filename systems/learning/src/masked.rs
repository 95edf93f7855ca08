//! The hand-masked goal check (not in the paper; `--components cubegoal` of `--algo vsil`).
//!
//! Owns [`HandMaskedGoal`]: eq. (12)'s image distance taken only over the pixels that the
//! hand covers neither in the current view nor in the goal image I_G, and the threshold it is
//! compared with. Eq. (14)'s reward r_t is unchanged; only the check that ends an episode at
//! the goal uses this distance when the resource is present.
//!
//! Why: under eq. (14) the goal check r_t ≥ r_goal asks that the *hand* also look and stand
//! where the demonstration's hand ended (its pixels in D_I, and D_H). A push that brings the
//! cube within the tolerance by turning the hand, or that ends with the hand a little short,
//! is then no goal, so exploration's corrections of a lateral offset were never kept
//! (docs/experiments.md, 2026-12-17: from y = −1 cm, 6 of 243 constant exploration drifts
//! brought the cube within the tolerance by the true state, none reached r_goal).
//!
//! View-based: the hand's silhouette comes from the hand's own DOFs alone (forward kinematics
//! of [`vt_physics::kinematic::hand_poses`], the geometry both hand models share, drawn by the
//! camera's rasterizer without the cube), never from the cube's pose or from which object the
//! renderer drew at a pixel.

use std::cell::RefCell;

use bevy_ecs::prelude::Resource;
use vt_camera::{Intrinsics, raster};
use vt_core::{BoxShape, N_DOF, Pose};
use vt_physics::kinematic::{HAND_BOXES, KinematicParams, hand_poses};

/// The hand-masked goal check of one world (see the module docs).
#[derive(Resource, Debug, Clone)]
pub struct HandMaskedGoal {
    /// The camera the frames were drawn with.
    pub cam: Intrinsics,
    /// The hand's boxes (palm, thumb 1–3, index 1–3), albedo 1 so every drawn pixel is > 0.
    pub hand: [BoxShape; HAND_BOXES],
    /// Forward kinematics of the hand.
    pub kin: KinematicParams,
    /// I_G, 8-bit.
    pub goal_image: Vec<u8>,
    /// 1 where the hand at the goal DOFs covers I_G, else 0.
    pub goal_mask: Vec<u8>,
    /// α_I of eq. (14).
    pub alpha_i: f32,
    /// The episode ends at the goal when −α_I · D_I over the unmasked pixels ≥ this.
    pub r_goal: f32,
}

thread_local! {
    /// One silhouette image and depth buffer per rayon thread, grown once.
    static SCRATCH: RefCell<(Vec<u8>, Vec<f32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

impl HandMaskedGoal {
    /// The check for goal image `goal_image` seen with the hand at `goal_dof`; `hand` are the
    /// scene's render boxes of the palm and links (pose order of `hand_poses`). `r_goal` is set
    /// to 0 here: calibrate it (e.g. the cube a tolerance off, as `viewteach::calibrate`).
    pub fn new(
        cam: Intrinsics,
        hand: [BoxShape; HAND_BOXES],
        kin: KinematicParams,
        goal_image: Vec<u8>,
        goal_dof: &[f32; N_DOF],
        alpha_i: f32,
    ) -> Result<Self, String> {
        if cam.ambient <= 1.0 / 255.0 {
            return Err(format!("camera ambient {} too dark to draw the hand's silhouette (needs > 1/255)", cam.ambient));
        }
        let hand = hand.map(|b| BoxShape { albedo: 1.0, ..b });
        let mut g = HandMaskedGoal { cam, hand, kin, goal_mask: Vec::new(), goal_image, alpha_i, r_goal: 0.0 };
        let mut mask = vec![0u8; g.goal_image.len()];
        let mut depth = vec![0f32; g.goal_image.len()];
        g.silhouette(goal_dof, &mut mask, &mut depth);
        g.goal_mask = mask.iter().map(|&m| (m > 0) as u8).collect();
        Ok(g)
    }

    /// Draws the hand at `dof` alone into `mask` (> 0 where it covers a pixel), with `depth`
    /// as the z-buffer; both are `width × height`.
    pub fn silhouette(&self, dof: &[f32; N_DOF], mask: &mut [u8], depth: &mut [f32]) {
        let mut poses = [Pose::IDENTITY; HAND_BOXES];
        hand_poses(&self.kin, &[dof[0], dof[1], dof[2], dof[3]], &[dof[4], dof[4]], &mut poses);
        mask.fill(0);
        depth.fill(f32::INFINITY);
        raster::draw_boxes(&self.cam, &self.hand, &poses, mask, depth);
    }

    /// Eq. (12)'s D_I between `img` (seen with the hand at `dof`) and I_G over the pixels that
    /// neither hand covers: an exact integer sum divided once by 255 · N_pixel, as eq. (12).
    pub fn distance(&self, img: &[u8], dof: &[f32; N_DOF]) -> f32 {
        let n = self.goal_image.len();
        assert_eq!(img.len(), n, "image size");
        SCRATCH.with(|s| {
            let (mask, depth) = &mut *s.borrow_mut();
            if mask.len() != n {
                mask.resize(n, 0);
                depth.resize(n, f32::INFINITY);
            }
            self.silhouette(dof, mask, depth);
            let mut total = 0u64;
            for (((a, g), m), gm) in img.iter().zip(&self.goal_image).zip(mask.iter()).zip(&self.goal_mask) {
                if *m == 0 && *gm == 0 {
                    total += a.abs_diff(*g) as u64;
                }
            }
            (total as f64 / (255.0 * n as f64)) as f32
        })
    }

    /// −α_I · [`Self::distance`]: what [`Self::r_goal`] is compared with.
    pub fn score(&self, img: &[u8], dof: &[f32; N_DOF]) -> f32 {
        -self.alpha_i * self.distance(img, dof)
    }

    /// Whether the view `img`, seen with the hand at `dof`, counts as the goal.
    pub fn reached(&self, img: &[u8], dof: &[f32; N_DOF]) -> bool {
        self.score(img, dof) >= self.r_goal
    }
}
