//! Camera plugin: our own software rasterizer turning every episode's body poses into a
//! 256 × 256 8-bit grayscale view (paper §IV), written into one contiguous [`FrameBatch`].
//!
//! Owns: [`FrameBatch`] (all episodes' images, row `slot`, and per slot the rows its last draw
//! touched: outside them a frame is the [`StaticLayer`]), the camera entities, the camera
//! intrinsics; draws every tick ([`render_views`]) and the first view of a reset episode
//! ([`render_reset_views`] in [`vt_core::Reset`]). Reads: [`vt_core::PoseBatch`] and
//! [`vt_core::SceneShapes`]. Must not touch the physics. The batch is contiguous because the PCA projection (eq. 1) consumes it as one
//! `[B × N_pixel]` matrix; rendering runs in parallel over its rows with rayon, each thread
//! reusing one depth buffer, so a frame allocates nothing after warm-up.

pub mod raster;

use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use glam::Vec3;
use rayon::prelude::*;
use serde::Deserialize;
use vt_core::{BatchSize, PoseBatch, SceneShapes, SimSet, Slot};

pub use raster::{Intrinsics, Rows};

/// The `[camera]` table of a scene file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraConfig {
    /// Eye position, metres, world frame (z up).
    pub eye: [f32; 3],
    /// Point the camera looks at, metres.
    pub look_at: [f32; 3],
    /// Up direction (need not be unit).
    #[serde(default = "default_up")]
    pub up: [f32; 3],
    /// Vertical field of view, degrees.
    pub fov_y_deg: f32,
    /// Image width, pixels. Default 256 (the paper's N_pixel = 256 × 256).
    #[serde(default = "default_res")]
    pub width: u32,
    /// Image height, pixels.
    #[serde(default = "default_res")]
    pub height: u32,
    /// Near clipping distance, metres.
    #[serde(default = "default_near")]
    pub near: f32,
    /// Far clipping distance, metres.
    #[serde(default = "default_far")]
    pub far: f32,
    /// Direction toward the light (need not be unit).
    #[serde(default = "default_light")]
    pub light_dir: [f32; 3],
    /// Ambient fraction of the shade, 0–1. Default 0.35 so faces turned from the light stay
    /// distinguishable from the black background.
    #[serde(default = "default_ambient")]
    pub ambient: f32,
    /// Gray level (0–1) where nothing is drawn.
    #[serde(default)]
    pub background: f32,
}

fn default_up() -> [f32; 3] {
    [0.0, 0.0, 1.0]
}
fn default_res() -> u32 {
    256
}
fn default_near() -> f32 {
    0.05
}
fn default_far() -> f32 {
    5.0
}
fn default_light() -> [f32; 3] {
    [0.4, -0.6, 1.0]
}
fn default_ambient() -> f32 {
    0.35
}

/// A range violation in [`CameraConfig`]: dotted key and message.
pub type CameraConfigError = (String, String);

impl CameraConfig {
    /// Checks the ranges the rasterizer relies on.
    pub fn validate(&self) -> Result<(), CameraConfigError> {
        let err = |k: &str, m: &str| Err((format!("camera.{k}"), m.to_string()));
        let finite = |v: &[f32; 3]| v.iter().all(|x| x.is_finite());
        if !finite(&self.eye) {
            return err("eye", "must be finite");
        }
        if !finite(&self.look_at) || Vec3::from(self.eye).distance(Vec3::from(self.look_at)) < 1e-4 {
            return err("look_at", "must be finite and differ from eye");
        }
        let fwd = (Vec3::from(self.look_at) - Vec3::from(self.eye)).normalize();
        if !finite(&self.up) || fwd.cross(Vec3::from(self.up)).length() < 1e-4 {
            return err("up", "must be finite and not parallel to the view direction");
        }
        if !(self.fov_y_deg > 1.0 && self.fov_y_deg < 170.0) {
            return err("fov_y_deg", "must be in (1, 170) degrees");
        }
        if !(8..=2048).contains(&self.width) {
            return err("width", "must be in 8..=2048 pixels");
        }
        if !(8..=2048).contains(&self.height) {
            return err("height", "must be in 8..=2048 pixels");
        }
        if !(self.near > 0.0 && self.near < self.far && self.far.is_finite()) {
            return err("near", "must satisfy 0 < near < far");
        }
        if !finite(&self.light_dir) || Vec3::from(self.light_dir).length() < 1e-6 {
            return err("light_dir", "must be a finite non-zero vector");
        }
        if !(0.0..=1.0).contains(&self.ambient) {
            return err("ambient", "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.background) {
            return err("background", "must be in [0, 1]");
        }
        Ok(())
    }

    /// Number of pixels of one image.
    pub fn pixels(&self) -> usize {
        self.width as usize * self.height as usize
    }

    /// The rasterizer's precomputed camera.
    pub fn intrinsics(&self) -> Intrinsics {
        let eye = Vec3::from(self.eye);
        let view = glam::camera::rh::view::look_at_mat4(eye, Vec3::from(self.look_at), Vec3::from(self.up));
        let aspect = self.width as f32 / self.height as f32;
        let proj = glam::camera::rh::proj::opengl::perspective(self.fov_y_deg.to_radians(), aspect, self.near, self.far);
        Intrinsics {
            width: self.width as usize,
            height: self.height as usize,
            view_proj: proj * view,
            eye,
            light_dir: Vec3::from(self.light_dir).normalize(),
            ambient: self.ambient,
            background: (self.background * 255.0).round() as u8,
        }
    }
}

/// The camera model shared by all episodes.
#[derive(Resource, Debug, Clone)]
pub struct CameraModel {
    /// Scene-file configuration.
    pub config: CameraConfig,
    /// Precomputed intrinsics.
    pub intrinsics: Intrinsics,
}

/// Every episode's current image: row `slot` is `width × height` bytes, top row first.
#[derive(Resource, Debug, Clone)]
pub struct FrameBatch {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// `batch × width × height` gray levels.
    pub pixels: Vec<u8>,
    /// Per slot, rows outside which the frame equals the [`StaticLayer`]'s image (the rows the
    /// last draw touched; all rows before the first draw and when the camera has no layer). A
    /// superset of the rows that differ from the layer, so a consumer may skip the others
    /// (the PCA band projection, eq. 12's D_I) and get the same sums.
    pub rows: Vec<Rows>,
    /// The [`StaticLayer::id`] that [`Self::rows`] refer to (0: no layer; then a consumer must
    /// read every row).
    pub layer: u64,
}

impl FrameBatch {
    /// Pixels per image.
    pub fn frame_len(&self) -> usize {
        self.width * self.height
    }
    /// The image of one episode.
    pub fn frame(&self, slot: usize) -> &[u8] {
        let n = self.frame_len();
        &self.pixels[slot * n..(slot + 1) * n]
    }
}

/// Marker of a camera entity (one per episode, with its [`Slot`]).
#[derive(Component, Debug, Clone, Copy)]
pub struct Camera;

/// Adds [`render_views`] in [`SimSet::Render`], the camera entities and the frame batch, and
/// renders the initial views so frame 0 exists before the first tick.
pub struct CameraPlugin {
    /// Validated configuration.
    pub config: CameraConfig,
}

impl Plugin for CameraPlugin {
    fn build(&self, app: &mut App) {
        let n = app.world().resource::<BatchSize>().0;
        let intrinsics = self.config.intrinsics();
        let frames = FrameBatch {
            width: intrinsics.width,
            height: intrinsics.height,
            pixels: vec![0; n * intrinsics.width * intrinsics.height],
            rows: vec![Rows::all(intrinsics.height); n],
            layer: 0,
        };
        for k in 0..n {
            app.world_mut().spawn((Camera, Slot(k as u32)));
        }
        if n > 0 {
            let world = app.world();
            if let (Some(shapes), Some(poses)) = (world.get_resource::<SceneShapes>(), world.get_resource::<PoseBatch>()) {
                let layer = StaticLayer::new(&intrinsics, shapes, poses.row(0));
                app.insert_resource(layer);
            }
        }
        app.insert_resource(CameraModel { config: self.config.clone(), intrinsics })
            .insert_resource(frames)
            .add_systems(Update, render_views.in_set(SimSet::Render))
            .add_systems(vt_core::Reset, render_reset_views.in_set(SimSet::Render));
        let world = app.world_mut();
        let _ = world.run_system_cached(render_views);
    }
}

/// The fixed boxes (the table) rendered once: every frame starts as a copy of this image and
/// depth buffer and draws only the moving boxes over it. Bit-identical to drawing everything,
/// because the fixed boxes come first in draw order (tested in tests/raster.rs).
#[derive(Resource, Debug, Clone)]
pub struct StaticLayer {
    /// Gray levels of the background and the fixed boxes.
    pub image: Vec<u8>,
    /// Their depth buffer.
    pub depth: Vec<f32>,
    /// Boxes drawn into the layer (the first ones of [`SceneShapes`]).
    pub fixed: usize,
    /// Tells layers apart (one number per [`StaticLayer::new`]; a clone keeps it): a thread's
    /// depth buffer that holds this layer's depth is restored row by row instead of copied.
    /// The fields are not changed after `new`.
    pub id: u64,
}

/// Source of [`StaticLayer::id`] (0 is never used: "no layer").
static NEXT_LAYER: AtomicU64 = AtomicU64::new(1);

impl StaticLayer {
    /// Renders `shapes[..fixed]` at `poses[..fixed]`.
    pub fn new(cam: &Intrinsics, shapes: &SceneShapes, poses: &[vt_core::Pose]) -> Self {
        let n = cam.width * cam.height;
        let (mut image, mut depth) = (vec![0u8; n], vec![0f32; n]);
        let fixed = shapes.fixed.min(shapes.shapes.len());
        raster::clear(cam, &mut image, &mut depth);
        raster::draw_boxes(cam, &shapes.shapes[..fixed], &poses[..fixed], &mut image, &mut depth);
        StaticLayer { image, depth, fixed, id: NEXT_LAYER.fetch_add(1, Ordering::Relaxed) }
    }
}

/// A rayon thread's depth buffer, grown once, and the [`StaticLayer::id`] whose depth it holds
/// between draws (0: anything).
struct Depth {
    buf: Vec<f32>,
    layer: u64,
}

thread_local! {
    /// One depth buffer per rayon thread.
    static DEPTH: RefCell<Depth> = const { RefCell::new(Depth { buf: Vec::new(), layer: 0 }) };
}

/// Renders one episode's boxes into `image`, using this thread's depth buffer. Returns the rows
/// it drew (the whole image: it clears everything).
pub fn render_frame(cam: &Intrinsics, shapes: &SceneShapes, poses: &[vt_core::Pose], image: &mut [u8]) -> Rows {
    DEPTH.with(|d| {
        let d = &mut *d.borrow_mut();
        let n = cam.width * cam.height;
        if d.buf.len() != n {
            d.buf.resize(n, f32::INFINITY);
        }
        d.layer = 0;
        raster::clear(cam, image, &mut d.buf);
        raster::draw_boxes(cam, &shapes.shapes, poses, image, &mut d.buf);
        Rows::all(cam.height)
    })
}

/// Renders one episode's view over the [`StaticLayer`]: `image` must equal the layer outside
/// rows `prev` (what this function returned for it last time; [`Rows::all`] for an image of
/// unknown content). Restores those rows from the layer, draws the moving boxes, and returns the
/// rows they touched. The pixels are those of copying the whole layer and drawing (tested): a
/// frame touches only the rows of the hand and the cube, and the depth buffer (4 bytes a pixel)
/// was the larger copy.
pub fn render_frame_over(
    cam: &Intrinsics,
    layer: &StaticLayer,
    shapes: &SceneShapes,
    poses: &[vt_core::Pose],
    image: &mut [u8],
    prev: Rows,
) -> Rows {
    let w = cam.width;
    DEPTH.with(|d| {
        let d = &mut *d.borrow_mut();
        if d.buf.len() != layer.depth.len() || d.layer != layer.id {
            d.buf.resize(layer.depth.len(), f32::INFINITY);
            d.buf.copy_from_slice(&layer.depth);
        }
        // Marked "anything" while drawing, so a draw that does not return leaves no false claim.
        d.layer = 0;
        let r = prev.range(cam.height);
        image[r.start * w..r.end * w].copy_from_slice(&layer.image[r.start * w..r.end * w]);
        let f = layer.fixed;
        let drawn = raster::draw_boxes(cam, &shapes.shapes[f..], &poses[f..], image, &mut d.buf);
        let r = drawn.range(cam.height);
        d.buf[r.start * w..r.end * w].copy_from_slice(&layer.depth[r.start * w..r.end * w]);
        d.layer = layer.id;
        drawn
    })
}

/// Rasterizes every episode's view. Reads [`PoseBatch`] and [`SceneShapes`]; writes
/// [`FrameBatch`]. After the physics stage; in parallel across episodes.
pub fn render_views(
    model: Res<CameraModel>,
    shapes: Res<SceneShapes>,
    poses: Res<PoseBatch>,
    layer: Option<Res<StaticLayer>>,
    mut frames: ResMut<FrameBatch>,
    clock: Option<ResMut<vt_core::StageClock>>,
) {
    let t0 = std::time::Instant::now();
    let cam = model.intrinsics;
    let n = frames.frame_len();
    let frames = &mut *frames;
    let id = layer.as_deref().map_or(0, |l| l.id);
    let known = frames.layer == id;
    frames.pixels.par_chunks_mut(n).zip(frames.rows.par_iter_mut()).enumerate().for_each(|(slot, (image, rows))| {
        *rows = match layer.as_deref() {
            Some(layer) => {
                render_frame_over(&cam, layer, &shapes, poses.row(slot), image, if known { *rows } else { Rows::all(cam.height) })
            }
            None => render_frame(&cam, &shapes, poses.row(slot), image),
        };
    });
    frames.layer = id;
    if let Some(mut c) = clock {
        c.render += t0.elapsed().as_secs_f64();
    }
}

/// The camera's part of [`vt_core::Reset`]: draws the first view of every slot the
/// [`vt_core::ResetPlan`] resets (the others keep their frames), the pixels [`render_views`]
/// would draw for the same poses. Timed into [`vt_core::StageClock::render`].
pub fn render_reset_views(world: &mut World) {
    let t0 = std::time::Instant::now();
    let slots: Vec<bool> = {
        let plan = world.resource::<vt_core::ResetPlan>();
        let f = world.resource::<FrameBatch>();
        (0..f.pixels.len() / f.frame_len().max(1)).map(|s| plan.resets(s)).collect()
    };
    render_slots(world, &slots);
    if let Some(mut c) = world.get_resource_mut::<vt_core::StageClock>() {
        c.render += t0.elapsed().as_secs_f64();
    }
}

/// Re-renders only the views of the slots marked in `slots` (the others keep their frames):
/// for a driver that restarts some episodes between ticks (`viewteach::env`). The pixels are
/// those [`render_views`] would draw for the same poses.
pub fn render_slots(world: &mut World, slots: &[bool]) {
    world.resource_scope(|world, mut frames: Mut<FrameBatch>| {
        let cam = world.resource::<CameraModel>().intrinsics;
        let shapes = world.resource::<SceneShapes>();
        let poses = world.resource::<PoseBatch>();
        let layer = world.get_resource::<StaticLayer>();
        let n = frames.frame_len();
        let frames = &mut *frames;
        // Rows that refer to another layer say nothing about this one: "every row" holds for
        // any layer, so the slots that are not redrawn keep a true claim.
        let id = layer.map_or(0, |l| l.id);
        if frames.layer != id {
            frames.rows.fill(Rows::all(frames.height));
            frames.layer = id;
        }
        frames.pixels.par_chunks_mut(n).zip(frames.rows.par_iter_mut()).enumerate().for_each(|(slot, (image, rows))| {
            if !slots.get(slot).copied().unwrap_or(false) {
                return;
            }
            *rows = match layer {
                Some(layer) => render_frame_over(&cam, layer, shapes, poses.row(slot), image, *rows),
                None => render_frame(&cam, shapes, poses.row(slot), image),
            }
        });
    });
}
