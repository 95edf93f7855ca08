//! The hand-masked goal check (not in the paper; `--components handmask` of `--algo vsil`).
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
    /// The hand's boxes (palm, thumb 1–3, index 1–3).
    pub hand: [BoxShape; HAND_BOXES],
    /// Forward kinematics of the hand.
    pub kin: KinematicParams,
    /// I_G, 8-bit.
    pub goal_image: Vec<u8>,
    /// 1 where the hand at the goal DOFs covers I_G, else 0.
    pub goal_mask: Vec<u8>,
    /// 1 where I_G shows something other than the empty table and the goal hand: the cube at
    /// the goal, as the camera saw it.
    pub goal_region: Vec<u8>,
    /// Pixels of [`Self::goal_region`].
    pub region_pixels: usize,
    /// α_I of eq. (14).
    pub alpha_i: f32,
    /// The episode ends at the goal when −α_I · D_I over the unmasked pixels ≥ this.
    pub r_goal: f32,
}

/// Draws the hand alone at `dof` (forward kinematics of `kin`, boxes `hand`) in camera `cam`:
/// `mask` its gray image, `depth` its z-buffer, finite exactly where the hand covers a pixel.
pub fn draw_hand(
    cam: &Intrinsics,
    hand: &[BoxShape; HAND_BOXES],
    kin: &KinematicParams,
    dof: &[f32; N_DOF],
    mask: &mut [u8],
    depth: &mut [f32],
) {
    let mut poses = [Pose::IDENTITY; HAND_BOXES];
    hand_poses(kin, &[dof[0], dof[1], dof[2], dof[3]], &[dof[4], dof[4]], &mut poses);
    mask.fill(0);
    depth.fill(f32::INFINITY);
    raster::draw_boxes(cam, hand, &poses, mask, depth);
}

/// The largest share of I_G's cube pixels the current hand may cover for a view to count as
/// the goal. Chosen, not tuned: a tenth lets a hand that turned while pushing touch the cube's
/// outline; the first version had no such bound and counted views in which the hand stood in
/// front of the goal and hid the cube (drift probe from y = +3 cm: 20 such "goals", none true).
pub const MAX_HIDDEN: f32 = 0.1;

thread_local! {
    /// One silhouette image and depth buffer per rayon thread, grown once.
    static SCRATCH: RefCell<(Vec<u8>, Vec<f32>)> = const { RefCell::new((Vec::new(), Vec::new())) };
}

impl HandMaskedGoal {
    /// The check for goal image `goal_image` seen with the hand at `goal_dof`; `background`
    /// is the empty table as the camera draws it, `hand` the scene's render boxes of the palm
    /// and links (pose order of `hand_poses`). `r_goal` is set to 0 here: calibrate it (e.g.
    /// the cube a tolerance off, as `viewteach::calibrate`).
    pub fn new(
        cam: Intrinsics,
        hand: [BoxShape; HAND_BOXES],
        kin: KinematicParams,
        goal_image: Vec<u8>,
        background: &[u8],
        goal_dof: &[f32; N_DOF],
        alpha_i: f32,
    ) -> Self {
        assert_eq!(background.len(), goal_image.len(), "background and goal image sizes");
        assert_eq!(goal_image.len(), cam.width * cam.height, "goal image and camera sizes");
        let mut g = HandMaskedGoal {
            cam,
            hand,
            kin,
            goal_mask: Vec::new(),
            goal_region: Vec::new(),
            region_pixels: 0,
            goal_image,
            alpha_i,
            r_goal: 0.0,
        };
        let mut mask = vec![0u8; g.goal_image.len()];
        let mut depth = vec![0f32; g.goal_image.len()];
        g.silhouette(goal_dof, &mut mask, &mut depth);
        g.goal_mask = depth.iter().map(|d| d.is_finite() as u8).collect();
        g.goal_region = g.goal_image.iter().zip(background).zip(&g.goal_mask).map(|((a, b), m)| (a != b && *m == 0) as u8).collect();
        g.region_pixels = g.goal_region.iter().filter(|&&r| r == 1).count();
        g
    }

    /// Draws the hand at `dof` alone (`mask` is its gray image, `depth` its z-buffer: finite
    /// exactly where the hand covers a pixel, whatever its shade); both are `width × height`.
    pub fn silhouette(&self, dof: &[f32; N_DOF], mask: &mut [u8], depth: &mut [f32]) {
        draw_hand(&self.cam, &self.hand, &self.kin, dof, mask, depth);
    }

    /// Eq. (12)'s D_I between `img` (seen with the hand at `dof`) and I_G over the pixels that
    /// neither hand covers (an exact integer sum divided once by 255 · N_pixel, as eq. (12)),
    /// and the share of [`Self::goal_region`] the hand at `dof` covers.
    pub fn distance(&self, img: &[u8], dof: &[f32; N_DOF]) -> (f32, f32) {
        let n = self.goal_image.len();
        assert_eq!(img.len(), n, "image size");
        SCRATCH.with(|s| {
            let (mask, depth) = &mut *s.borrow_mut();
            if mask.len() != n {
                mask.resize(n, 0);
                depth.resize(n, f32::INFINITY);
            }
            self.silhouette(dof, mask, depth);
            let (mut total, mut hidden) = (0u64, 0usize);
            for ((((a, g), d), gm), r) in img.iter().zip(&self.goal_image).zip(depth.iter()).zip(&self.goal_mask).zip(&self.goal_region) {
                let covered = d.is_finite();
                if !covered && *gm == 0 {
                    total += a.abs_diff(*g) as u64;
                } else if covered && *r == 1 {
                    hidden += 1;
                }
            }
            let hidden = if self.region_pixels == 0 { 0.0 } else { hidden as f32 / self.region_pixels as f32 };
            ((total as f64 / (255.0 * n as f64)) as f32, hidden)
        })
    }

    /// −α_I · D_I of [`Self::distance`]: what [`Self::r_goal`] is compared with.
    pub fn score(&self, img: &[u8], dof: &[f32; N_DOF]) -> f32 {
        -self.alpha_i * self.distance(img, dof).0
    }

    /// Whether the view `img`, seen with the hand at `dof`, counts as the goal: the score
    /// reaches [`Self::r_goal`] and the hand hides at most [`MAX_HIDDEN`] of where I_G shows
    /// the cube (a hand in front of the goal would otherwise hide the very pixels to compare).
    pub fn reached(&self, img: &[u8], dof: &[f32; N_DOF]) -> bool {
        let (d, hidden) = self.distance(img, dof);
        -self.alpha_i * d >= self.r_goal && hidden <= MAX_HIDDEN
    }
}
