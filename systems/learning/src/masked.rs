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
use vt_camera::{Intrinsics, raster, raster::Rows};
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
    /// 0xFF where [`Self::goal_mask`] is 0, else 0: the pixels D_I may compare.
    pub goal_keep: Vec<u8>,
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
    /// One depth buffer per rayon thread (and the gray image the rasterizer also writes, never
    /// read nor cleared), made for one camera size, and the rows the last silhouette drew
    /// into: outside them the depth buffer holds +∞ (no hand), so the next silhouette clears
    /// only those rows instead of the whole 256 KB buffer.
    static SCRATCH: RefCell<Scratch> = const { RefCell::new(Scratch { mask: Vec::new(), depth: Vec::new(), size: (0, 0), dirty: Rows::EMPTY }) };
}

struct Scratch {
    mask: Vec<u8>,
    depth: Vec<f32>,
    /// (width, height) the buffers were made for: another camera gets fresh ones.
    size: (usize, usize),
    dirty: Rows,
}

/// Draws the hand alone at `dof` (as [`draw_hand`]) into this thread's scratch buffers and calls
/// `f` with its depth buffer (`width × height`, finite exactly where the hand covers a pixel)
/// and the rows it drew (every pixel outside them is +∞). The hot path of the per-step checks
/// ([`HandMaskedGoal`], [`crate::cube_view::CubeView`]): only the rows the previous silhouette
/// drew are cleared.
pub fn with_silhouette<T>(
    cam: &Intrinsics,
    hand: &[BoxShape; HAND_BOXES],
    kin: &KinematicParams,
    dof: &[f32; N_DOF],
    f: impl FnOnce(&[f32], std::ops::Range<usize>) -> T,
) -> T {
    let (w, h) = (cam.width, cam.height);
    SCRATCH.with(|s| {
        let s = &mut *s.borrow_mut();
        if s.size != (w, h) {
            s.mask = vec![0; w * h];
            s.depth = vec![f32::INFINITY; w * h];
            s.size = (w, h);
        } else {
            let dirty = s.dirty.range(h);
            s.depth[dirty.start * w..dirty.end * w].fill(f32::INFINITY);
        }
        let mut poses = [Pose::IDENTITY; HAND_BOXES];
        hand_poses(kin, &[dof[0], dof[1], dof[2], dof[3]], &[dof[4], dof[4]], &mut poses);
        // Every row counts as drawn until the draw returns (a panic inside it leaves the next
        // silhouette clearing the whole buffer).
        s.dirty = Rows::all(h);
        s.dirty = raster::draw_boxes(cam, hand, &poses, &mut s.mask, &mut s.depth);
        f(&s.depth, s.dirty.range(h))
    })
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
            goal_keep: Vec::new(),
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
        g.goal_keep = g.goal_mask.iter().map(|&m| if m == 0 { 0xFF } else { 0 }).collect();
        g.goal_region = g.goal_image.iter().zip(background).zip(&g.goal_mask).map(|((a, b), m)| (a != b && *m == 0) as u8).collect();
        g.region_pixels = g.goal_region.iter().filter(|&&r| r == 1).count();
        g
    }

    /// Draws the hand at `dof` alone (`mask` is its gray image, `depth` its z-buffer: finite
    /// exactly where the hand covers a pixel, whatever its shade); both are `width × height`.
    pub fn silhouette(&self, dof: &[f32; N_DOF], mask: &mut [u8], depth: &mut [f32]) {
        draw_hand(&self.cam, &self.hand, &self.kin, dof, mask, depth);
    }

    /// Running totals, row by row, of the masked distance between the camera's static layer
    /// `layer` and I_G: `prefix[r]` = Σ over rows < r of Σ |layer − I_G| over the pixels the
    /// goal hand does not cover (`height + 1` entries). With them, [`Self::distance_over`] reads
    /// only a frame's drawn rows (as `reward::row_prefix` does for eq. 12's D_I).
    pub fn row_prefix(&self, layer: &[u8], prefix: &mut Vec<u64>) {
        assert_eq!(layer.len(), self.goal_image.len(), "layer and goal image sizes");
        crate::reward::row_prefix_where(layer, &self.goal_image, Some(&self.goal_keep), self.cam.width, prefix);
    }

    /// Eq. (12)'s D_I between `img` (seen with the hand at `dof`) and I_G over the pixels that
    /// neither hand covers (an exact integer sum divided once by 255 · N_pixel, as eq. (12)),
    /// and the share of [`Self::goal_region`] the hand at `dof` covers.
    pub fn distance(&self, img: &[u8], dof: &[f32; N_DOF]) -> (f32, f32) {
        assert_eq!(img.len(), self.goal_image.len(), "image size");
        let all = crate::reward::masked_sad(img, &self.goal_image, &self.goal_keep);
        self.finish(img, dof, all)
    }

    /// [`Self::distance`] of a frame `img` that equals the static layer outside `rows` (the
    /// renderer's `vt_camera::FrameBatch::rows`): those rows are compared, the others come
    /// from `prefix` ([`Self::row_prefix`] of the same layer). The same integer sums, so the
    /// same bits (tested).
    pub fn distance_over(&self, img: &[u8], dof: &[f32; N_DOF], rows: std::ops::Range<usize>, prefix: &[u64]) -> (f32, f32) {
        let free = crate::reward::band_sad(img, &self.goal_image, Some(&self.goal_keep), rows, prefix);
        self.finish(img, dof, free)
    }

    /// From Σ |img − I_G| over every pixel the goal hand leaves free (`free`): takes away the
    /// pixels the hand at `dof` covers, and counts the goal region's pixels it covers. Only
    /// the rows the silhouette drew are read.
    fn finish(&self, img: &[u8], dof: &[f32; N_DOF], free: u64) -> (f32, f32) {
        let n = self.goal_image.len();
        let w = self.cam.width;
        with_silhouette(&self.cam, &self.hand, &self.kin, dof, |depth, rows| {
            let span = rows.start * w..rows.end * w;
            let (mut covered, mut hidden) = (0u64, 0usize);
            for ((((a, g), d), k), r) in img[span.clone()]
                .iter()
                .zip(&self.goal_image[span.clone()])
                .zip(&depth[span.clone()])
                .zip(&self.goal_keep[span.clone()])
                .zip(&self.goal_region[span])
            {
                if d.is_finite() {
                    covered += (a.abs_diff(*g) & k) as u64;
                    hidden += *r as usize;
                }
            }
            // The covered pixels are a subset of the free ones (for `distance_over`, as long as
            // the frame equals the layer outside its rows, which the renderer guarantees).
            debug_assert!(covered <= free, "covered {covered} > free {free}");
            let total = free - covered;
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
        self.verdict(self.distance(img, dof))
    }

    /// [`Self::reached`] over a frame's drawn rows ([`Self::distance_over`]): the same verdict.
    pub fn reached_over(&self, img: &[u8], dof: &[f32; N_DOF], rows: std::ops::Range<usize>, prefix: &[u64]) -> bool {
        self.verdict(self.distance_over(img, dof, rows, prefix))
    }

    fn verdict(&self, (d, hidden): (f32, f32)) -> bool {
        -self.alpha_i * d >= self.r_goal && hidden <= MAX_HIDDEN
    }
}
