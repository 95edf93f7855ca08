//! The same seed gives the same bits with 1 and with 2 threads: `rl` (weights, momentum-trained
//! models, per-episode logs) and `eval` (every pose's outcome), run as the CLI runs them. The
//! thread count is fixed per process (one rayon pool), so each run is its own process.

mod common;
use common::{Scratch, bin, ok, push_model, without_wall_time};

fn tmp(name: &str) -> Scratch {
    Scratch::new(&format!("determinism-{name}"))
}

#[test]
fn rl_gives_bit_identical_learners_with_one_and_two_threads() {
    let dir = tmp("rl");
    let m = push_model(&dir);
    for t in ["1", "2"] {
        ok(bin()
            .args(["--threads", t, "rl"])
            .arg(&m)
            .args(["--start", "0,0.04", "--episodes", "8", "--learners", "3", "--out"])
            .arg(dir.join(format!("t{t}"))));
    }
    for k in 0..3 {
        let name = format!("learner-{k}.model");
        let (a, b) = (std::fs::read(dir.join("t1").join(&name)).unwrap(), std::fs::read(dir.join("t2").join(&name)).unwrap());
        assert!(a == b, "{name} differs between 1 and 2 threads");
        let csv = format!("learner-{k}.csv");
        let (a, b) = (without_wall_time(&dir.join("t1").join(&csv)), without_wall_time(&dir.join("t2").join(&csv)));
        assert_eq!(a, b, "{csv} differs between 1 and 2 threads");
        assert_eq!(a.lines().count(), 9, "header + 8 episodes");
    }
}

#[test]
fn eval_gives_bit_identical_results_with_one_and_two_threads() {
    let dir = tmp("eval");
    let m = push_model(&dir);
    for t in ["1", "2"] {
        ok(bin()
            .args(["--threads", t, "eval"])
            .arg(&m)
            .args(["--grid=-0.06:0.06:3,-0.04:0.04:7", "--rl-start", "0,0.04", "--out"])
            .arg(dir.join(format!("t{t}"))));
    }
    let a = std::fs::read(dir.join("t1/eval.csv")).unwrap();
    let b = std::fs::read(dir.join("t2/eval.csv")).unwrap();
    // A narrow grid with both marks: its legend once ran past the image edge (panic).
    assert_eq!(String::from_utf8_lossy(&a).lines().count(), 22, "header + 21 poses");
    assert!(a == b, "eval.csv differs between 1 and 2 threads");
    assert_eq!(std::fs::read(dir.join("t1/success-map.png")).unwrap(), std::fs::read(dir.join("t2/success-map.png")).unwrap());
}
