//! The engine's hot kernels allocate nothing: a counting global allocator over 100 steps of 64
//! episodes of rendering, PCA projection, reward, actor and exploration noise.
//!
//! Not covered, measured instead: rapier3d 0.36 allocates about 19 times per physics step
//! inside `PhysicsPipeline::step` (38 per control step of one world), so a whole
//! `App::update()` is not allocation-free; see the note on the throughput issue.
//!
//! `unsafe` is allowed here only for the counting `GlobalAlloc`, which must forward to `System`.
#![allow(unsafe_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Only threads doing the measured work count (the test harness's own threads do not).
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count() {
    if COUNTED.with(|c| c.get()) {
        ALLOCS.fetch_add(1, Ordering::Relaxed);
    }
}

/// Counts allocations on this thread and on every rayon worker from now on.
fn count_here_and_in_rayon() {
    COUNTED.with(|c| c.set(true));
    rayon::broadcast(|_| COUNTED.with(|c| c.set(true)));
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Counting = Counting;

/// The counter is global: the tests of this file take turns.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn the_engine_hot_kernels_allocate_nothing() {
    let _turn = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    use viewteach::app::scene_start;
    let mut scene = viewteach::scene::Scene::load("scenes/push.toml").unwrap();
    scene.learning.sl_epochs = 5;
    let demo = viewteach::teach::scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
    let m = viewteach::learn::train_supervised(&scene, &[("d".into(), demo.clone(), "h".into())], 1, |_, _| {}).unwrap().model;
    let cam = scene.camera.intrinsics();
    let shapes = vt_core::SceneShapes { shapes: vt_physics::world::scene_shapes(&scene.physics), fixed: 1 };
    let ep = vt_physics::world::build_episode_world(&scene.physics, scene_start(&scene), scene.physics.hand.initial);
    let mut poses = [vt_core::Pose::IDENTITY; vt_physics::SHAPES_PER_EPISODE];
    vt_physics::world::write_poses(&ep, &mut poses);
    let b = 64;
    let np = scene.camera.pixels();
    let mut frames = vec![0u8; b * np];
    let layer = vt_camera::StaticLayer::new(&cam, &shapes, &poses);
    let mut scores = vec![0f32; b * m.pca.n_pc];
    let goal = demo.frame(demo.len() - 1).to_vec();
    let mut f32_pca = m.pca.clone();
    f32_pca.set_precision(vt_pca::Precision::F32).unwrap();
    let (mut scratch_i8, mut scratch_f32) = (m.pca.scratch(b), f32_pca.scratch(b));
    let mut agent_scratch = vt_policy::Scratch::new(&m.policy.net);
    let mut x = vec![0f32; m.policy.net.n_in];
    let mut ex = {
        use rand::SeedableRng;
        vt_learning::explore::Exploration::start(0.1, 0.05, 3, rand::rngs::Xoshiro256PlusPlus::seed_from_u64(1))
    };
    let mut noisy = [0f32; 3];
    let mut step = || {
        for (k, f) in frames.chunks_mut(np).enumerate() {
            if k % 2 == 0 {
                vt_camera::render_frame(&cam, &shapes, &poses, f);
            } else {
                vt_camera::render_frame_over(&cam, &layer, &shapes, &poses, f);
            }
        }
        // Sequential: rayon's work-stealing deques may grow at any time.
        f32_pca.project_frames_u8(&frames, b, &mut scores, &mut scratch_f32, false);
        m.pca.project_frames_u8(&frames, b, &mut scores, &mut scratch_i8, false);
        let mut total = 0.0;
        for k in 0..b {
            total += vt_learning::reward::image_distance(&frames[k * np..(k + 1) * np], &goal);
            m.policy.input(&scores[k * m.pca.n_pc..(k + 1) * m.pca.n_pc], &[0.0; 5], &mut x);
            m.policy.net.forward(&x, &mut agent_scratch);
            ex.perturb(&agent_scratch.out[..3], &mut noisy);
        }
        total
    };
    // Warm-up: per-thread depth buffers and rayon's per-thread job queues grow here, once.
    for _ in 0..5 {
        step();
    }
    count_here_and_in_rayon();
    let before = ALLOCS.load(Ordering::SeqCst);
    for _ in 0..100 {
        std::hint::black_box(step());
    }
    let n = ALLOCS.load(Ordering::SeqCst) - before;
    assert_eq!(n, 0, "render, PCA projection, reward, actor and exploration allocated {n} times in 100 steps of 64 episodes");
}
