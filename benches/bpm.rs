//! Supervised-fit throughput: rows per second of per-sample BPM ([`Trainer::train`], §V) at
//! the bundled scenes' network sizes (pick-and-place: 10 factor scores + 4 previous actions + 4
//! hand DOFs → 100 → 5, as `distill` fits it; pushing: 100 + 3 → 100 → 4, as `train` fits
//! it), on 4,096 random rows. One thread: fits run one per learner, in parallel over learners.
//! `cargo bench --bench bpm`.

use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use vt_policy::adam::{AdamConfig, AdamTrainer};
use vt_policy::mlp::{Mlp, TrainSet, Trainer};

fn fit_throughput(c: &mut Criterion) {
    let mut group = c.benchmark_group("bpm");
    group.sample_size(10).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(3));
    // pick_distill: distill's network as first measured; push_train: pushing's SL network;
    // pick_kinematic_distill: pick-and-place's distill since the kinematic hand (a 20-component
    // basis, the hand's DOFs and the cube view beside a_{t−1}, 150 hidden units).
    for (label, n_in, n_hidden, n_out) in
        [("pick_distill", 18usize, 100usize, 5usize), ("push_train", 103, 100, 4), ("pick_kinematic_distill", 31, 150, 4)]
    {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
        let rows = 4096;
        let mut set = TrainSet::new(n_in, n_out);
        for _ in 0..rows {
            let x: Vec<f32> = (0..n_in).map(|_| rng.random::<f32>() * 2.0 - 1.0).collect();
            let t: Vec<f32> = (0..n_out).map(|_| rng.random::<f32>() - 0.5).collect();
            set.push(&x, &t);
        }
        let mut net = Mlp::new(n_in, n_hidden, n_out, &mut rng);
        let mut trainer = Trainer::new(&net);
        group.throughput(Throughput::Elements(rows as u64));
        group.bench_function(format!("{label}/epoch"), |b| b.iter(|| trainer.train(&mut net, &set, 1, 1e-4, 0.9, &mut rng)));
        for batch in [32usize, 64] {
            let mut adam = AdamTrainer::new(&net, AdamConfig { rate: 1e-4, batch });
            group.bench_function(format!("{label}/adam{batch}_epoch"), |b| b.iter(|| adam.train(&mut net, &set, 1, &mut rng)));
        }
    }
    group.finish();
}

criterion_group!(benches, fit_throughput);
criterion_main!(benches);
