//! The software rasterizer: plain functions over caller-owned buffers, no ECS and no allocation.
//!
//! Pipeline, one box at a time: the 8 corners go to clip space once (so triangles that share an
//! edge use bit-identical projected vertices) → faces whose outward normal points away from the
//! eye are culled → each face gets one Lambert shade (fixed directional light plus ambient) →
//! triangles are clipped against the near plane in clip space → screen-space triangles are
//! filled row by row.
//!
//! Filling rule: a pixel is covered when its centre (x + ½, y + ½) satisfies
//! `y_top ≤ y_c < y_bottom` and `x_left ≤ x_c < x_right`, where each edge's crossing x at a row
//! is computed from the edge's endpoints in a canonical order (sorted by y, then x). Two
//! triangles sharing an edge therefore compute the same crossing and split the row exactly:
//! no gaps, no pixel drawn twice. Depth is z_ndc, which is affine in screen space, stepped
//! along the span with a branch-free compare-and-select loop.

use glam::{Mat4, Vec3, Vec4};
use vt_core::{BoxShape, Pose};

/// Everything the rasterizer needs to know about the camera, precomputed once.
#[derive(Debug, Clone, Copy)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// World → clip transform (perspective · view).
    pub view_proj: Mat4,
    /// Eye position in world coordinates (for back-face culling).
    pub eye: Vec3,
    /// Unit vector toward the light.
    pub light_dir: Vec3,
    /// Ambient fraction of the shade, 0–1.
    pub ambient: f32,
    /// Gray level of pixels no surface covers, 0–255.
    pub background: u8,
}

/// A range of image rows `[start, end)`: where a draw touched the image. Empty when
/// `start >= end` ([`Rows::EMPTY`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rows {
    /// First row.
    pub start: usize,
    /// One past the last row.
    pub end: usize,
}

impl Rows {
    /// No row.
    pub const EMPTY: Rows = Rows { start: usize::MAX, end: 0 };

    /// Rows `0..height`.
    pub fn all(height: usize) -> Rows {
        Rows { start: 0, end: height }
    }

    /// Whether no row is in the range.
    pub fn is_empty(self) -> bool {
        self.start >= self.end
    }

    /// The smallest range holding both.
    pub fn union(self, o: Rows) -> Rows {
        if self.is_empty() {
            o
        } else if o.is_empty() {
            self
        } else {
            Rows { start: self.start.min(o.start), end: self.end.max(o.end) }
        }
    }

    /// The rows as a `Range` (empty as `0..0`), clipped to `height`.
    pub fn range(self, height: usize) -> std::ops::Range<usize> {
        if self.is_empty() { 0..0 } else { self.start.min(height)..self.end.min(height) }
    }
}

/// Unit box corner signs and the 6 faces as corner quads (counter-clockwise seen from outside).
const CORNERS: [[f32; 3]; 8] = [
    [-1.0, -1.0, -1.0],
    [1.0, -1.0, -1.0],
    [1.0, 1.0, -1.0],
    [-1.0, 1.0, -1.0],
    [-1.0, -1.0, 1.0],
    [1.0, -1.0, 1.0],
    [1.0, 1.0, 1.0],
    [-1.0, 1.0, 1.0],
];
const FACES: [([usize; 4], [f32; 3]); 6] = [
    ([0, 3, 2, 1], [0.0, 0.0, -1.0]),
    ([4, 5, 6, 7], [0.0, 0.0, 1.0]),
    ([0, 1, 5, 4], [0.0, -1.0, 0.0]),
    ([2, 3, 7, 6], [0.0, 1.0, 0.0]),
    ([1, 2, 6, 5], [1.0, 0.0, 0.0]),
    ([0, 4, 7, 3], [-1.0, 0.0, 0.0]),
];

/// Clears the image to the background and the depth buffer to +∞.
pub fn clear(cam: &Intrinsics, image: &mut [u8], depth: &mut [f32]) {
    image.fill(cam.background);
    depth.fill(f32::INFINITY);
}

/// Draws the boxes `shapes[i]` at `poses[i]` into `image` (8-bit gray, row-major, top row
/// first) with z-buffer `depth`. Both buffers are `width × height` and owned by the caller.
/// Returns the rows it wrote to (every row where a triangle covered a pixel, whether or not the
/// depth test let it through): outside them both buffers are as they were.
///
/// On a CPU with AVX2 the same code runs compiled for it (wider spans; IEEE-exact f32
/// arithmetic either way and no fused multiply-add, so the same bits: the golden images and
/// `draws_the_same_bits_on_avx2` check it).
pub fn draw_boxes(cam: &Intrinsics, shapes: &[BoxShape], poses: &[Pose], image: &mut [u8], depth: &mut [f32]) -> Rows {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        return avx2::draw_boxes(cam, shapes, poses, image, depth);
    }
    draw_boxes_body(cam, shapes, poses, image, depth)
}

#[cfg(target_arch = "x86_64")]
#[allow(unsafe_code, reason = "a #[target_feature] function called after run-time feature detection")]
mod avx2 {
    //! [`super::draw_boxes`] compiled for AVX2, called only after run-time detection found it
    //! (the only `unsafe` of the rasterizer).
    use super::*;

    pub(super) fn draw_boxes(cam: &Intrinsics, shapes: &[BoxShape], poses: &[Pose], image: &mut [u8], depth: &mut [f32]) -> Rows {
        // SAFETY: the caller found AVX2 on this CPU.
        unsafe { inner(cam, shapes, poses, image, depth) }
    }

    #[target_feature(enable = "avx2")]
    unsafe fn inner(cam: &Intrinsics, shapes: &[BoxShape], poses: &[Pose], image: &mut [u8], depth: &mut [f32]) -> Rows {
        draw_boxes_body(cam, shapes, poses, image, depth)
    }
}

#[inline(always)]
fn draw_boxes_body(cam: &Intrinsics, shapes: &[BoxShape], poses: &[Pose], image: &mut [u8], depth: &mut [f32]) -> Rows {
    assert_eq!(shapes.len(), poses.len(), "one pose per shape");
    assert_eq!(image.len(), cam.width * cam.height, "image size");
    assert_eq!(depth.len(), cam.width * cam.height, "depth size");
    let mut rows = Rows::EMPTY;
    for (shape, pose) in shapes.iter().zip(poses) {
        if !pose.is_finite() {
            continue;
        }
        let mut world = [Vec3::ZERO; 8];
        let mut clip = [Vec4::ZERO; 8];
        for (k, c) in CORNERS.iter().enumerate() {
            world[k] = pose.transform_point(Vec3::from(*c) * shape.half_extents);
            clip[k] = cam.view_proj * world[k].extend(1.0);
        }
        for (quad, n) in FACES.iter() {
            let normal = pose.rotation * Vec3::from(*n);
            if normal.dot(world[quad[0]] - cam.eye) >= 0.0 {
                continue; // back face
            }
            let lambert = normal.dot(cam.light_dir).max(0.0);
            let shade = shape.albedo * (cam.ambient + (1.0 - cam.ambient) * lambert);
            let gray = (shade.clamp(0.0, 1.0) * 255.0).round() as u8;
            let q = [clip[quad[0]], clip[quad[1]], clip[quad[2]], clip[quad[3]]];
            draw_clip_triangle(cam, [q[0], q[1], q[2]], gray, image, depth, &mut rows);
            draw_clip_triangle(cam, [q[0], q[2], q[3]], gray, image, depth, &mut rows);
        }
    }
    rows
}

/// Smallest clip-space w a drawn vertex may have (the near plane in clip space).
const W_NEAR: f32 = 1e-3;

/// Clips a clip-space triangle against w ≥ near (z ≥ −w in GL terms) and fills the result.
#[inline(always)]
fn draw_clip_triangle(cam: &Intrinsics, v: [Vec4; 3], gray: u8, image: &mut [u8], depth: &mut [f32], rows: &mut Rows) {
    let inside = |p: Vec4| p.z >= -p.w && p.w > W_NEAR;
    let n_in = v.iter().filter(|p| inside(**p)).count();
    if n_in == 3 {
        fill_shaded(cam, [to_screen(cam, v[0]), to_screen(cam, v[1]), to_screen(cam, v[2])], gray, image, depth, rows);
        return;
    }
    if n_in == 0 {
        return;
    }
    // Sutherland–Hodgman against the near plane d(p) = z + w ≥ 0.
    let mut poly = [Vec4::ZERO; 4];
    let mut n = 0;
    for i in 0..3 {
        let a = v[i];
        let b = v[(i + 1) % 3];
        let (da, db) = (a.z + a.w, b.z + b.w);
        if da >= 0.0 {
            poly[n] = a;
            n += 1;
        }
        if (da >= 0.0) != (db >= 0.0) {
            let t = da / (da - db);
            poly[n] = a + (b - a) * t;
            n += 1;
        }
    }
    for k in 1..n.saturating_sub(1) {
        let tri = [poly[0], poly[k], poly[k + 1]];
        if tri.iter().all(|p| p.w > W_NEAR) {
            fill_shaded(cam, [to_screen(cam, tri[0]), to_screen(cam, tri[1]), to_screen(cam, tri[2])], gray, image, depth, rows);
        }
    }
}

/// Fills a screen-space triangle with one gray level, depth-tested, adding its rows to `rows`.
#[inline(always)]
fn fill_shaded(cam: &Intrinsics, s: [Vec3; 3], gray: u8, image: &mut [u8], depth: &mut [f32], rows: &mut Rows) {
    let w = cam.width;
    let (mut r0, mut r1) = (usize::MAX, 0);
    fill_triangle(s, w, cam.height, |row, x0, x1, z0, dzdx| {
        r0 = r0.min(row);
        r1 = row + 1;
        shade_span(&mut image[row * w..(row + 1) * w], &mut depth[row * w..(row + 1) * w], x0, x1, z0, dzdx, gray)
    });
    *rows = rows.union(Rows { start: r0, end: r1 });
}

/// Clip space → screen space: x right and y down in pixels, z = z_ndc.
fn to_screen(cam: &Intrinsics, p: Vec4) -> Vec3 {
    let inv_w = 1.0 / p.w;
    Vec3::new((p.x * inv_w * 0.5 + 0.5) * cam.width as f32, (0.5 - p.y * inv_w * 0.5) * cam.height as f32, p.z * inv_w)
}

/// Depth-tested fill of pixels `x0..x1` of one row with gray level `gray`; `z0` is the depth
/// at the centre of pixel `x0` and `dzdx` its step per pixel.
#[inline(always)]
fn shade_span(image_row: &mut [u8], depth_row: &mut [f32], x0: usize, x1: usize, z0: f32, dzdx: f32, gray: u8) {
    let d = &mut depth_row[x0..x1];
    let c = &mut image_row[x0..x1];
    for (i, (dp, cp)) in d.iter_mut().zip(c.iter_mut()).enumerate() {
        let z = z0 + i as f32 * dzdx;
        let nearer = z < *dp;
        *dp = if nearer { z } else { *dp };
        *cp = if nearer { gray } else { *cp };
    }
}

/// An edge a–b with its endpoints in a canonical order (sorted by y, then x), so that every
/// triangle sharing the edge computes the same crossings, bit for bit.
#[derive(Clone, Copy)]
struct Edge {
    ax: f32,
    ay: f32,
    slope: f32,
}

impl Edge {
    #[inline]
    fn new(a: Vec3, b: Vec3) -> Edge {
        let (a, b) = if (a.y, a.x) <= (b.y, b.x) { (a, b) } else { (b, a) };
        Edge { ax: a.x, ay: a.y, slope: (b.x - a.x) / (b.y - a.y) }
    }

    /// x where the edge crosses the horizontal line y = `yc` (the slope taken once per
    /// triangle, not per row: the same expression, so the same bits).
    #[inline]
    fn x_at(self, yc: f32) -> f32 {
        self.ax + (yc - self.ay) * self.slope
    }
}

/// `x.ceil()` for the pixel bounds above, without a libm call: the baseline x86-64 target has no
/// SSE4.1 `roundss`, so `f32::ceil` was a call per span end (2.8 % of an evaluation's samples,
/// 2026-12-21). The same value as `f32::ceil` for every finite x, up to the sign of a zero
/// (−0.0 for x in (−1, 0)), which the callers' clamp to ≥ 0 and `as usize` erase; NaN gives 0
/// and ±∞ itself, which the callers also map as they did (tested).
#[inline]
fn ceil(x: f32) -> f32 {
    if x.abs() >= 8_388_608.0 || x.is_nan() {
        return if x.is_nan() { 0.0 } else { x }; // |x| ≥ 2²³ is an integer already
    }
    let t = x as i32 as f32;
    if t < x { t + 1.0 } else { t }
}

/// Scan-converts a screen-space triangle (x, y in pixels, z depth) and calls
/// `span(row, x0, x1, z_at_x0, dz_dx)` for every non-empty row span, clipped to the image.
/// Exposed so coverage can be tested without shading (see the shared-edge test).
#[inline(always)]
pub fn fill_triangle(v: [Vec3; 3], width: usize, height: usize, mut span: impl FnMut(usize, usize, usize, f32, f32)) {
    let mut s = v;
    s.sort_by(|a, b| a.y.total_cmp(&b.y));
    let [v0, v1, v2] = s;
    if !(v0.is_finite() && v1.is_finite() && v2.is_finite()) {
        return;
    }
    let area = (v1.x - v0.x) * (v2.y - v0.y) - (v2.x - v0.x) * (v1.y - v0.y);
    if area.abs() < 1e-9 {
        return;
    }
    // Depth plane z = v0.z + dzdx (x − v0.x) + dzdy (y − v0.y).
    let dzdx = ((v1.z - v0.z) * (v2.y - v0.y) - (v2.z - v0.z) * (v1.y - v0.y)) / area;
    let dzdy = ((v2.z - v0.z) * (v1.x - v0.x) - (v1.z - v0.z) * (v2.x - v0.x)) / area;
    let y_start = (ceil(v0.y - 0.5).max(0.0)) as usize;
    let y_end = (ceil(v2.y - 0.5).min(height as f32)).max(0.0) as usize;
    let (e02, e01, e12) = (Edge::new(v0, v2), Edge::new(v0, v1), Edge::new(v1, v2));
    for row in y_start..y_end {
        let yc = row as f32 + 0.5;
        let xa = e02.x_at(yc);
        let xb = if yc < v1.y { e01.x_at(yc) } else { e12.x_at(yc) };
        let (xl, xr) = if xa <= xb { (xa, xb) } else { (xb, xa) };
        let x0 = ceil(xl - 0.5).clamp(0.0, width as f32) as usize;
        let x1 = ceil(xr - 0.5).clamp(0.0, width as f32) as usize;
        if x0 < x1 {
            let z0 = v0.z + dzdx * (x0 as f32 + 0.5 - v0.x) + dzdy * (yc - v0.y);
            span(row, x0, x1, z0, dzdx);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::ceil;

    /// The AVX2 build of [`super::draw_boxes`] against the baseline one: the same image, depth
    /// (bit for bit) and rows, over many boxes seen from a perspective camera.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn draws_the_same_bits_on_avx2() {
        use super::*;
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2 on this CPU: nothing to compare");
            return;
        }
        let (w, h) = (256, 256);
        let eye = Vec3::new(0.1, -0.6, 0.5);
        let view = glam::Mat4::look_at_rh(eye, Vec3::ZERO, Vec3::Z);
        let proj = glam::Mat4::perspective_rh_gl(0.9, 1.0, 0.05, 5.0);
        let cam = Intrinsics {
            width: w,
            height: h,
            view_proj: proj * view,
            eye,
            light_dir: Vec3::new(0.3, -0.4, 0.87).normalize(),
            ambient: 0.3,
            background: 40,
        };
        let mut seed = 12345u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 40) as f32 / (1u64 << 24) as f32) - 0.5
        };
        let mut shapes = Vec::new();
        let mut poses = Vec::new();
        for _ in 0..40 {
            shapes.push(BoxShape {
                half_extents: Vec3::new(0.01 + 0.05 * next().abs(), 0.01 + 0.05 * next().abs(), 0.01 + 0.05 * next().abs()),
                albedo: 0.5 + next(),
            });
            let rot = glam::Quat::from_euler(glam::EulerRot::XYZ, 3.0 * next(), 3.0 * next(), 3.0 * next());
            poses.push(Pose { translation: Vec3::new(0.6 * next(), 0.6 * next(), 0.3 * next()), rotation: rot });
        }
        let (mut img_a, mut dep_a) = (vec![0u8; w * h], vec![0f32; w * h]);
        let (mut img_b, mut dep_b) = (vec![0u8; w * h], vec![0f32; w * h]);
        clear(&cam, &mut img_a, &mut dep_a);
        clear(&cam, &mut img_b, &mut dep_b);
        let ra = draw_boxes_body(&cam, &shapes, &poses, &mut img_a, &mut dep_a);
        let rb = avx2::draw_boxes(&cam, &shapes, &poses, &mut img_b, &mut dep_b);
        assert_eq!(ra, rb);
        assert!(img_a.iter().filter(|&&p| p != 40).count() > 5000, "the boxes cover the view");
        assert_eq!(img_a, img_b);
        assert!(dep_a.iter().zip(&dep_b).all(|(a, b)| a.to_bits() == b.to_bits()));
    }

    /// The pixel bounds use [`ceil`] as `f32::ceil` followed by the callers' clamp and cast.
    #[test]
    fn ceil_gives_the_pixel_bounds_of_f32_ceil() {
        let bound = |c: f32| c.clamp(0.0, 4096.0) as usize;
        let mut x = -3000.0f32;
        while x < 3000.0 {
            assert_eq!(bound(ceil(x)), bound(x.ceil()), "{x}");
            assert_eq!(ceil(x), x.ceil(), "{x}");
            x = if x.abs() < 1.0 { x + 1.0e-3 } else { x * (1.0 + 1e-4f32.copysign(x)) + 1.0e-2 };
        }
        for x in
            [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 1.0e-30, -1.0e-30, 8_388_607.5, 8_388_608.0, 1e20, -1e20, f32::INFINITY, f32::NEG_INFINITY]
        {
            assert_eq!(bound(ceil(x)), bound(x.ceil()), "{x}");
            assert!(ceil(x) == x.ceil(), "{x}");
        }
        assert_eq!(bound(ceil(f32::NAN)), bound(f32::NAN.ceil()));
    }
}
