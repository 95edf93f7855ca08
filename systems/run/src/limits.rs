//! Clear limits: the memory a command will need, estimated before it starts, and a refusal
//! that names the estimate when the machine does not have it (rather than the kernel's OOM
//! killer discovering it halfway). Estimates are deliberately simple upper-side sums of the
//! big buffers; the per-episode physics figure was measured (4,096 episodes: 683 MB max RSS).

use crate::scene::Scene;

/// Measured resident bytes of one episode's rapier world, ECS entities and small buffers.
pub const PHYSICS_BYTES_PER_EPISODE: u64 = 110_000;

/// Bytes one world of `episodes` episodes needs: physics, frames, the PCA projection scratch
/// (f32 pixels for the f32 path), trajectories of t_max steps when agents run.
pub fn world_bytes(scene: &Scene, episodes: usize, agents: bool) -> u64 {
    let px = scene.camera.pixels() as u64;
    let scratch = if scene.pca.precision == vt_pca::Precision::F32 { 4 * px } else { 4 * 128 };
    let n_in = (scene.pca.n_pc
        + vt_policy::Policy::n_extra(scene.physics.hand.active.len(), scene.network.hand_inputs, scene.network.cube_inputs))
        as u64;
    let traj = if agents { (scene.episodes.t_max as u64 + 1) * (n_in + 16) * 4 } else { 0 };
    episodes as u64 * (PHYSICS_BYTES_PER_EPISODE + px + scratch + traj)
}

/// Bytes the PCA fit of `n_images` frames needs (`vt_pca::fit`): the images and the VNNI
/// kernel's shifted copy of them (bytes), the exact Gram matrix, its f64 centring and the
/// eigenvectors (n × n each), the f64 basis and its f32 copy, and each thread's f64 block of
/// 1,024 pixels of every image. No n × N_pixel f64 matrix since the twenty-fifth session.
pub fn fit_bytes(scene: &Scene, n_images: usize) -> u64 {
    let (px, n, k) = (scene.camera.pixels() as u64, n_images as u64, scene.pca.n_pc as u64);
    let threads = rayon::current_num_threads() as u64;
    2 * n * px + 24 * n * n + 12 * px * k.min(n) + 8 * 1024 * n * threads
}

/// MemAvailable from /proc/meminfo, bytes (None where it cannot be read).
pub fn available_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Human-readable size.
pub fn human(b: u64) -> String {
    if b >= 1 << 30 { format!("{:.1} GiB", b as f64 / (1u64 << 30) as f64) } else { format!("{:.0} MiB", b as f64 / (1u64 << 20) as f64) }
}

/// Refuses `what` when its estimate `need` exceeds 80 % of the available memory (`avail`, or
/// the machine's when `None`), saying what to change (`hint`).
pub fn check_with(what: &str, need: u64, avail: Option<u64>, hint: &str) -> Result<(), String> {
    match avail {
        Some(a) if need > a / 10 * 8 => {
            Err(format!("{what} would need about {} of memory, but only {} is available: {hint}", human(need), human(a)))
        }
        _ => Ok(()),
    }
}

/// [`check_with`] against this machine's available memory.
pub fn check(what: &str, need: u64, hint: &str) -> Result<(), String> {
    check_with(what, need, available_bytes(), hint)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn estimates_scale_and_refusals_name_the_estimate() {
        let s = Scene::load("scenes/push.toml").unwrap();
        assert!(world_bytes(&s, 64, true) > 64 * 65_536, "frames alone");
        assert_eq!(world_bytes(&s, 128, true), 2 * world_bytes(&s, 64, true));
        let e = check_with("a world of 10,000,000 episodes", world_bytes(&s, 10_000_000, true), Some(24 << 30), "use fewer").unwrap_err();
        assert!(e.contains("GiB") && e.contains("24.0 GiB") && e.contains("use fewer"), "{e}");
        assert!(check_with("a small world", world_bytes(&s, 64, true), Some(24 << 30), "").is_ok());
        assert!(check_with("anything", u64::MAX, None, "").is_ok(), "unknown memory: no refusal");
        // The fit holds the images as bytes (twice with VNNI), never as an n × N_pixel f64 matrix.
        let fit = fit_bytes(&s, 1200);
        assert!(fit >= 2 * 1200 * 65_536 && fit < 8 * 1200 * 65_536, "{fit}");
    }
}
