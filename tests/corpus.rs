//! Malformed input never panics. `tests/corpus/{scene,demo,model}/` holds broken files
//! (truncated, wrong header, wrong shapes, wrong DOFs, NaN values, wrong format version, empty,
//! huge dimensions); each must be refused by the CLI (`check`, `replay`, `inspect`) with exit
//! code 1 and a message that names the file and the problem: never a panic (exit 101).
//!
//! The demo and model files are made from `tests/corpus/tiny.toml` (a 16 × 16 camera keeps them
//! small) by `cargo test --release --test corpus -- --ignored regenerate`; the fuzz targets
//! (`fuzz/`) start from the same files, and their regression cases land here too.

use std::path::{Path, PathBuf};
use std::process::Command;

/// (file, a word the error must contain).
const EXPECTED: &[(&str, &str)] = &[
    ("scene/empty.toml", "missing field"),
    ("scene/garbage.toml", "expected `=`"),
    ("scene/truncated.toml", "unclosed array"),
    ("scene/unknown_key.toml", "unknown field"),
    ("scene/wrong_type.toml", "invalid type"),
    ("scene/nan_size.toml", "cube.size"),
    ("scene/negative_mass.toml", "cube.mass"),
    ("scene/huge_camera.toml", "camera.width"),
    ("scene/bad_dof.toml", "unknown variant"),
    ("scene/duplicate_table.toml", "duplicate"),
    ("scene/bad_lambda.toml", "learning.td_lambda"),
    ("scene/bad_push_order.toml", "unknown variant"),
    ("scene/bad_several_lr.toml", "learning.several_learning_rate"),
    ("scene/bad_goal_alpha.toml", "learning.goal_max_alpha"),
    ("scene/bad_prev_action.toml", "unknown variant"),
    ("scene/bad_vsil_hidden.toml", "learning.vsil_hidden"),
    ("scene/bad_sl_max_epochs.toml", "learning.sl_max_epochs"),
    ("demo/empty.demo", "truncated or corrupt"),
    ("demo/garbage.demo", "truncated or corrupt"),
    ("demo/truncated.demo", "truncated or corrupt"),
    ("demo/huge_header.demo", "truncated or corrupt"),
    ("demo/huge_dims.demo", "truncated or corrupt"),
    ("demo/wrong_shape.demo", "shape"),
    ("demo/nan.demo", "non-finite"),
    ("demo/version.demo", "format_version"),
    ("demo/bad_dofs.demo", "active"),
    ("demo/no_metadata.demo", "truncated or corrupt"),
    ("model/empty.model", "truncated or corrupt"),
    ("model/garbage.model", "truncated or corrupt"),
    ("model/truncated.model", "truncated or corrupt"),
    ("model/wrong_shape.model", "shape"),
    ("model/nan.model", "non-finite"),
    ("model/version.model", "format_version"),
    ("model/bad_dofs.model", "active"),
    ("model/precision.model", "pca_precision"),
    ("model/huge_dims.model", "truncated or corrupt"),
];

fn corpus() -> PathBuf {
    PathBuf::from("tests/corpus")
}

fn refuse(path: &Path) -> (Option<i32>, String) {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
    let cmd = match ext {
        "toml" => "check",
        "demo" => "replay",
        _ => "inspect",
    };
    let out = Command::new(env!("CARGO_BIN_EXE_viewteach")).arg(cmd).arg(path).output().unwrap();
    (out.status.code(), format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
}

#[test]
fn every_corpus_file_is_refused_with_a_clear_error_and_no_panic() {
    let mut seen = 0;
    for sub in ["scene", "demo", "model"] {
        for e in std::fs::read_dir(corpus().join(sub)).unwrap() {
            let p = e.unwrap().path();
            let rel = p.strip_prefix(corpus()).unwrap().to_string_lossy().replace('\\', "/");
            let (code, msg) = refuse(&p);
            assert!(!msg.contains("panicked"), "{rel}: panicked:\n{msg}");
            assert_eq!(code, Some(1), "{rel}: exit {code:?}:\n{msg}");
            assert!(msg.contains(&p.display().to_string()), "{rel}: the message does not name the file:\n{msg}");
            if let Some((_, word)) = EXPECTED.iter().find(|(f, _)| *f == rel) {
                assert!(msg.contains(word), "{rel}: `{word}` missing from:\n{msg}");
            } else {
                panic!("{rel} is not listed in EXPECTED");
            }
            seen += 1;
        }
    }
    assert_eq!(seen, EXPECTED.len(), "every listed corpus file exists");
}

/// Replaces the first occurrence of `from` by `to` (same length) in `bytes`.
fn replace_once(bytes: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
    assert_eq!(from.len(), to.len(), "{} vs {}", String::from_utf8_lossy(from), String::from_utf8_lossy(to));
    let i = bytes.windows(from.len()).position(|w| w == from).unwrap_or_else(|| panic!("pattern {}", String::from_utf8_lossy(from)));
    let mut v = bytes.to_vec();
    v[i..i + to.len()].copy_from_slice(to);
    v
}

#[test]
#[ignore = "regenerates the committed corpus"]
fn regenerate() {
    use viewteach::scene::Scene;
    let c = corpus();
    let w = |rel: &str, b: &[u8]| std::fs::write(c.join(rel), b).unwrap();
    let tiny_text = std::fs::read_to_string(c.join("tiny.toml")).unwrap();
    // Scenes.
    w("scene/empty.toml", b"");
    w("scene/garbage.toml", b"\x00\x01 this = is [not toml\n");
    w("scene/truncated.toml", &tiny_text.as_bytes()[..tiny_text.len() / 2]);
    w("scene/unknown_key.toml", tiny_text.replace("[cube]\n", "[cube]\ncolour = \"red\"\n").as_bytes());
    w("scene/wrong_type.toml", tiny_text.replace("mass = 0.1", "mass = \"heavy\"").as_bytes());
    w("scene/nan_size.toml", tiny_text.replace("size = 0.05", "size = nan").as_bytes());
    w("scene/negative_mass.toml", tiny_text.replace("mass = 0.1", "mass = -0.1").as_bytes());
    w("scene/huge_camera.toml", tiny_text.replace("width = 16", "width = 4000000000").as_bytes());
    w("scene/bad_push_order.toml", tiny_text.replace("[demo]\n", "[demo]\npush_order = \"diagonal\"\n").as_bytes());
    w("scene/bad_several_lr.toml", tiny_text.replace("[learning]\n", "[learning]\nseveral_learning_rate = 2.0\n").as_bytes());
    w("scene/bad_dof.toml", tiny_text.replace("active = [\"x\", \"y\", \"theta\"]", "active = [\"x\", \"q\"]").as_bytes());
    w("scene/duplicate_table.toml", format!("{tiny_text}\n[cube]\nsize = 0.05\n").as_bytes());
    // Demos from the tiny scene.
    let scene = Scene::load(c.join("tiny.toml")).unwrap();
    let start = viewteach::app::scene_start(&scene);
    let demo = viewteach::teach::scripted_demos(&scene, &[start]).remove(0);
    let good = demo.to_bytes().unwrap();
    let t = demo.len();
    w("demo/empty.demo", b"");
    w("demo/garbage.demo", b"not a demonstration");
    w("demo/truncated.demo", &good[..good.len() * 2 / 3]);
    let mut huge = good.clone();
    huge[..8].copy_from_slice(&(u64::MAX / 2).to_le_bytes());
    w("demo/huge_header.demo", &huge);
    let nines = "9".repeat(t.to_string().len());
    w("demo/huge_dims.demo", &replace_once(&good, format!("[{t},16,16]").as_bytes(), format!("[{nines},16,16]").as_bytes()));
    w("demo/wrong_shape.demo", &replace_once(&good, format!("[{t},3]").as_bytes(), format!("[3,{t}]").as_bytes()));
    let mut nan = demo.clone();
    nan.dof[7] = f32::NAN;
    w("demo/nan.demo", &nan.to_bytes().unwrap());
    w("demo/version.demo", &replace_once(&good, b"\"format_version\":\"1\"", b"\"format_version\":\"9\""));
    w("demo/bad_dofs.demo", &replace_once(&good, b"\"active\":\"x,y,theta\"", b"\"active\":\"x,y,thetb\""));
    w("demo/no_metadata.demo", &replace_once(&good, b"\"__metadata__\"", b"\"__metadatb__\""));
    // Models.
    let m = viewteach::learn::train_supervised(&scene, &[("tiny.demo".into(), demo.clone(), "h".into())], 1, |_, _| {}).unwrap().model;
    let good = m.to_bytes().unwrap();
    w("model/empty.model", b"");
    w("model/garbage.model", b"GARBAGE GARBAGE GARBAGE");
    w("model/truncated.model", &good[..good.len() / 2]);
    let (h, i) = (m.policy.net.n_hidden, m.policy.net.n_in);
    w(
        "model/wrong_shape.model",
        &replace_once(&good, format!("\"shape\":[{h},{i}]").as_bytes(), format!("\"shape\":[{i},{h}]").as_bytes()),
    );
    let mut nan = m.clone();
    nan.policy.net.w1[3] = f32::NAN;
    w("model/nan.model", &nan.to_bytes().unwrap());
    w("model/version.model", &replace_once(&good, b"\"format_version\":\"1\"", b"\"format_version\":\"9\""));
    w("model/bad_dofs.model", &replace_once(&good, b"\"active\":\"x,y,theta\"", b"\"active\":\"x,y,thetb\""));
    w("model/precision.model", &replace_once(&good, b"\"pca_precision\":\"int8\"", b"\"pca_precision\":\"int4\""));
    let k = m.pca.n_pc;
    let px = m.pca.n_pixel;
    let from = format!("\"shape\":[{px},{k}]");
    let to = format!("\"shape\":[{},{k}]", "9".repeat(format!("{px}").len()));
    w("model/huge_dims.model", &replace_once(&good, from.as_bytes(), to.as_bytes()));
}
