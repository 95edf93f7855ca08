//! Step throughput: physics only, render only, physics + render, PCA projection, actor with
//! noise, and the full step, at batch 1, 8, 64 and 256 (the PCA stage with int8 and f32).
//! Criterion reports elements (episode control steps) per second. The thread count is the
//! global rayon pool's (a bevy `App` is not `Send`, so it cannot move into a local pool):
//! `cargo bench --bench step` uses all cores; `RAYON_NUM_THREADS=1 cargo bench --bench step`
//! measures one thread. Groups are named `step/<threads>t`. `viewteach bench --threads T`
//! prints the same figures as a table.

use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use viewteach::bench::{Stage, bench_model, run_stage, stage_world};
use viewteach::scene::Scene;

fn step_throughput(c: &mut Criterion) {
    let scene = Scene::load("scenes/push.toml").expect("bundled scene");
    let model = bench_model(&scene);
    {
        let threads = rayon::current_num_threads();
        let mut group = c.benchmark_group(format!("step/{threads}t"));
        group.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
        for batch in [1usize, 8, 64, 256] {
            group.throughput(Throughput::Elements(batch as u64));
            for stage in Stage::ALL {
                let mut app = stage_world(&scene, Some(&model), stage, batch);
                let mut t = 0;
                group.bench_function(format!("{}/batch{batch}", stage.label()), |b| {
                    b.iter(|| {
                        run_stage(&mut app, &scene, stage, t);
                        t += 1;
                    })
                });
            }
        }
        group.finish();
    }
}

criterion_group!(benches, step_throughput);
criterion_main!(benches);
