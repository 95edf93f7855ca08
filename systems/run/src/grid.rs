//! Grids of cube starts over which policies are scored (Figs. 9 and 14): the scene's default
//! grid around its demonstration and RL starts, and `--grid` text.

use vt_physics::CubeStart;

use crate::scene::{Scene, SecondAxis};

/// A grid of starts: x range and count, second-axis range and count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// x from, to (m) and count.
    pub x: (f32, f32, usize),
    /// Second axis (y in m, or yaw in rad) from, to and count.
    pub s: (f32, f32, usize),
    /// Which second axis.
    pub axis: SecondAxis,
}

impl Grid {
    /// The scene's default: its `[demo]` region widened to three times its size (at least
    /// ±4 cm in x), 9 × 9 (9 × 5 when the second axis is yaw). Along an axis where the scene's
    /// `rl_start` lies off the demonstration start by d, the 9 points are instead the
    /// demonstration start ± 4d in steps of d, so the map shows the RL start and the poses
    /// between it and the demonstration's (Figs. 9 and 14).
    pub fn default_for(scene: &Scene) -> Grid {
        let d = &scene.demo;
        let widen = |r: [f32; 2], min_half: f32| {
            let c = 0.5 * (r[0] + r[1]);
            let h = (1.5 * (r[1] - r[0])).max(min_half);
            (c - h, c + h)
        };
        let demo = crate::app::scene_start(scene);
        let around_rl = |range: (f32, f32), demo_at: f32, rl_at: Option<f32>| match rl_at {
            Some(r) if (r - demo_at).abs() > 1e-4 => {
                let step = (r - demo_at).abs();
                (demo_at - 4.0 * step, demo_at + 4.0 * step)
            }
            _ => range,
        };
        let (x0, x1) = around_rl(widen(d.x_range, 0.04), demo.x, d.rl_start.map(|r| r[0]));
        match d.second_axis() {
            SecondAxis::Y => {
                let (y0, y1) = around_rl(widen(d.y_range, 0.04), demo.y, d.rl_start.map(|r| r[1]));
                Grid { x: (x0, x1, 9), s: (y0, y1, 9), axis: SecondAxis::Y }
            }
            SecondAxis::Yaw => {
                let r = d.yaw_range.unwrap_or([0.0, 0.0]);
                Grid { x: (x0, x1, 9), s: (r[0], r[1], 5), axis: SecondAxis::Yaw }
            }
        }
    }

    /// Parses `X0:X1:NX,S0:S1:NS` (metres; the second axis is the scene's).
    pub fn parse(s: &str, axis: SecondAxis) -> Result<Grid, String> {
        let parts: Vec<&str> = s.split(',').collect();
        if parts.len() != 2 {
            return Err(format!("--grid `{s}`: expected X0:X1:NX,S0:S1:NS"));
        }
        let one = |p: &str| -> Result<(f32, f32, usize), String> {
            let v: Vec<&str> = p.split(':').collect();
            if v.len() != 3 {
                return Err(format!("--grid `{p}`: expected FROM:TO:COUNT"));
            }
            let a = v[0].trim().parse::<f32>().map_err(|e| format!("--grid `{}`: {e}", v[0]))?;
            let b = v[1].trim().parse::<f32>().map_err(|e| format!("--grid `{}`: {e}", v[1]))?;
            let n = v[2].trim().parse::<usize>().map_err(|e| format!("--grid `{}`: {e}", v[2]))?;
            if n == 0 || n > 1000 || !a.is_finite() || !b.is_finite() {
                return Err(format!("--grid `{p}`: COUNT must be 1..=1000 and the range finite"));
            }
            Ok((a, b, n))
        };
        Ok(Grid { x: one(parts[0])?, s: one(parts[1])?, axis })
    }

    /// The `i`-th of the `r.2` evenly spaced values from `r.0` to `r.1` (their middle when one).
    pub fn at(r: (f32, f32, usize), i: usize) -> f32 {
        if r.2 > 1 { r.0 + (r.1 - r.0) * i as f32 / (r.2 - 1) as f32 } else { 0.5 * (r.0 + r.1) }
    }

    /// Every start, row-major (x fastest).
    pub fn starts(&self, scene: &Scene) -> Vec<CubeStart> {
        let mut v = Vec::with_capacity(self.x.2 * self.s.2);
        for j in 0..self.s.2 {
            for i in 0..self.x.2 {
                let x = Self::at(self.x, i);
                let s = Self::at(self.s, j);
                v.push(match self.axis {
                    SecondAxis::Y => CubeStart { x, y: s, yaw: scene.physics.cube.yaw },
                    SecondAxis::Yaw => CubeStart { x, y: scene.physics.cube.position[1], yaw: s },
                });
            }
        }
        v
    }
}
