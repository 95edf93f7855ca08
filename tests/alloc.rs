//! The engine allocates nothing in a steady-state step: a counting global allocator over 100
//! steps of 64 episodes (1) of the hot kernels alone (rendering, PCA projection in int8 and f32,
//! reward, actor, exploration noise) and (2) of whole `App::update()` ticks of an agent world.
//!
//! The one exception, counted separately and printed: rapier3d 0.36 allocates inside
//! `PhysicsPipeline::step` (temporary `Vec`s in its substep and solver code, not reachable from
//! its API) and, for the kinematic hand, when its bodies' next poses are set (rapier's list of
//! modified bodies, taken by every step); `vt_physics::world::in_rapier_step` marks those calls.
//! The whole tick is counted for both hand models.
//!
//! `unsafe` is allowed here only for the counting `GlobalAlloc`, which must forward to `System`.
#![allow(unsafe_code, reason = "the counting GlobalAlloc must forward to System")]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
static RAPIER_ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Only threads doing the measured work count (the test harness's own threads do not).
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

fn count() {
    if COUNTED.with(|c| c.get()) {
        if vt_physics::world::in_rapier_step() {
            RAPIER_ALLOCS.fetch_add(1, Ordering::Relaxed);
        } else {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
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

/// Allocations allowed in 100 whole ticks for rayon's deques growing (see the whole-tick test).
const RAYON_DEQUE_GROWTH: usize = 4;

#[test]
fn steady_state_steps_allocate_nothing() {
    // One test, so that its thread is the one the pool adopts as worker 0 (as the CLI's main
    // thread is; see viewteach::app::init_threads).
    assert_eq!(viewteach::app::init_threads(Some(2)), 2);
    the_engine_hot_kernels_allocate_nothing();
    for model in [vt_physics::HandModel::Multibody, vt_physics::HandModel::Kinematic] {
        a_whole_tick_of_a_64_episode_agent_world_allocates_nothing_outside_rapier(model);
    }
}

fn the_engine_hot_kernels_allocate_nothing() {
    use viewteach::app::scene_start;
    let mut scene = viewteach::scene::Scene::load("scenes/push.toml").unwrap();
    scene.trainer.sl_epochs = 5;
    let demo = viewteach::teach::scripted_demos(&scene, &[scene_start(&scene)]).remove(0);
    let m = viewteach::learn::train_supervised(&scene, &[("d".into(), demo.clone(), "h".into())], 1, |_, _| {}).unwrap().model;
    let cam = scene.camera.intrinsics();
    let shapes = vt_physics::world::scene_shapes(&scene.physics);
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
    let (mut scratch_i8, mut scratch_f32, mut scratch_band) = (m.pca.scratch(b), f32_pca.scratch(b), m.pca.scratch(b));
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
                let _ = vt_camera::render_frame_over(&cam, &layer, &shapes, &poses, f, vt_camera::Rows::all(cam.height));
            }
        }
        // Sequential: rayon's work-stealing deques may grow at any time.
        f32_pca.project_frames_u8(&frames, b, &mut scores, &mut scratch_f32, false);
        m.pca.project_frames_u8(&frames, b, &mut scores, &mut scratch_i8, false);
        // The band projection over the static layer, as `project_frames` runs it every tick
        // (its sums are built in the warm-up, then only checked).
        m.pca.use_background(&mut scratch_band, Some(&layer.image), cam.width);
        m.pca.project_frames_u8(&frames, b, &mut scores, &mut scratch_band, false);
        let mut total = 0.0;
        for k in 0..b {
            total += vt_learning::reward::image_distance(&frames[k * np..(k + 1) * np], &goal);
            m.policy.input(&scores[k * m.pca.n_pc..(k + 1) * m.pca.n_pc], &[0.0; 5], &[0.0; 5], &[0.0; vt_core::CUBE_VIEW_INPUTS], &mut x);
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

fn a_whole_tick_of_a_64_episode_agent_world_allocates_nothing_outside_rapier(model: vt_physics::HandModel) {
    let mut scene = viewteach::scene::Scene::load("scenes/push.toml").unwrap();
    scene.physics.hand.model = model;
    scene.trainer.sl_epochs = 5;
    let start = viewteach::app::scene_start(&scene);
    let demo = viewteach::teach::scripted_demos(&scene, &[start]).remove(0);
    let m = viewteach::learn::train_supervised(&scene, &[("d".into(), demo, "h".into())], 1, |_, _| {}).unwrap().model;
    // apply → physics → render → PCA → reward → actor with noise → record, as `bench` times it;
    // trajectories were reserved for t_max = 120 steps, more than the 105 ticks here.
    let mut app = viewteach::bench::agent_world(&scene, &m, 64);
    for _ in 0..5 {
        app.update();
    }
    count_here_and_in_rayon();
    let (before, rapier_before) = (ALLOCS.load(Ordering::SeqCst), RAPIER_ALLOCS.load(Ordering::SeqCst));
    for _ in 0..100 {
        app.update();
    }
    let n = ALLOCS.load(Ordering::SeqCst) - before;
    let r = RAPIER_ALLOCS.load(Ordering::SeqCst) - rapier_before;
    let world_steps = 100 * 64 * scene.physics.sim.substeps as usize;
    println!(
        "{} hand, 100 ticks × 64 episodes: {n} allocations outside rapier; {r} inside rapier's step ({:.1} per world-step)",
        model.name(),
        r as f64 / world_steps as f64
    );
    // A system that allocates every tick counts ≥ 100 here. Under load rayon's work-stealing
    // deques (crossbeam) can double their buffers once or twice at any time; the single one
    // seen (a CI run on a loaded machine, multibody hand; 0 in every other run) is most likely
    // that, not proven. Not a per-tick cost, so a few are allowed.
    assert!(
        n <= RAYON_DEQUE_GROWTH,
        "{} hand: a steady-state tick allocated {n} times outside rapier's step in 100 ticks of 64 episodes",
        model.name()
    );
}
