//! Diagnostic: does continued BPM on the demonstration's own teaching signals (what `vsil`
//! retrains on every round, with nothing from RL) change the key policy's success map?
//! `cargo run --release --example retrain_drift -- MODEL SCENE DEMO[,DEMO...] [EPOCHS_PER_CALL] [CALLS] [LR_FACTOR]`
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use viewteach::demo::Demo;
use viewteach::eval::{Grid, evaluate};
use viewteach::learn::teaching_signals;
use viewteach::model::Model;
use viewteach::scene::Scene;
use vt_policy::Trainer;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let m = Model::load(a[1].as_ref()).unwrap();
    let scene = Scene::load(&a[2]).unwrap();
    let demos: Vec<Demo> = a[3].split(',').map(|p| Demo::load(p.as_ref()).unwrap()).collect();
    let per: usize = a.get(4).map(|s| s.parse().unwrap()).unwrap_or(2);
    let calls: usize = a.get(5).map(|s| s.parse().unwrap()).unwrap_or(50);
    let lr_factor: f32 = a.get(6).map(|s| s.parse().unwrap()).unwrap_or(1.0);
    let starts = Grid::default_for(&scene).starts(&scene);
    let count = |m: &Model| evaluate(&scene, m, &starts, "x").iter().filter(|e| e.success).count();
    let set = teaching_signals(&scene, &m.pca, &m.policy, &demos);
    println!("start: {} of {} (rows {})", count(&m), starts.len(), set.len());
    // Where the network cannot fit its own demonstration: the records with the largest action
    // error, with the target key presses and the network's outputs (in increments).
    let mut scratch = vt_policy::Scratch::new(&m.policy.net);
    let a = m.policy.n_act();
    let mut err: Vec<(f32, usize, Vec<f32>, Vec<f32>)> = (0..set.len())
        .map(|r| {
            m.policy.net.forward(&set.inputs[r * set.n_in..(r + 1) * set.n_in], &mut scratch);
            let t = set.targets[r * set.n_out..r * set.n_out + a].to_vec();
            let o = scratch.out[..a].to_vec();
            (t.iter().zip(&o).map(|(t, o)| (t - o).powi(2)).sum::<f32>(), r, t, o)
        })
        .collect();
    err.sort_by(|x, y| y.0.total_cmp(&x.0));
    for (e, r, t, o) in err.iter().take(8) {
        println!("record {r}: squared action error {e:.3}, target {t:?}, output {o:.2?}");
    }
    for fresh in [true] {
        let mut net = m.policy.net.clone();
        let mut tr = Trainer::new(&net);
        for c in 0..calls {
            if fresh {
                tr = Trainer::new(&net);
            }
            let mut rng = Xoshiro256PlusPlus::seed_from_u64(1000 + c as u64);
            let curve = tr.train(&mut net, &set, per, scene.trainer.learning_rate * lr_factor, scene.trainer.momentum, &mut rng);
            if (c + 1) % (calls / 5).max(1) == 0 {
                let mut mm = m.clone();
                mm.policy.net = net.clone();
                println!(
                    "fresh trainer per call {fresh}: after {} epochs: loss {:.5}, {} of {}",
                    (c + 1) * per,
                    curve.last().unwrap(),
                    count(&mm),
                    starts.len()
                );
            }
        }
    }
}
