//! The real teaching window records a demonstration: Xvfb provides the display, xdotool presses
//! the keys. Under CI (CI=true) a missing Xvfb or xdotool is a failure; elsewhere the test says
//! what to install and skips.

mod common;
use common::Scratch;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use viewteach::demo::Demo;

fn have(tool: &str) -> bool {
    Command::new("sh").arg("-c").arg(format!("command -v {tool}")).stdout(Stdio::null()).status().map(|s| s.success()).unwrap_or(false)
}

struct Kill(std::process::Child);
impl Drop for Kill {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn xdotool(display: &str, args: &[&str]) -> String {
    let out = Command::new("xdotool").args(args).env("DISPLAY", display).output().expect("xdotool runs");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

#[test]
fn teaching_window_records_a_demo_from_key_presses() {
    if !have("Xvfb") || !have("xdotool") {
        let msg = "the window test needs Xvfb and xdotool: apt-get install xvfb xdotool";
        if std::env::var("CI").is_ok_and(|v| v == "true") {
            panic!("{msg}");
        }
        eprintln!("skipping: {msg}");
        return;
    }
    // A display no server holds: a killed Xvfb leaves its socket and lock file behind, and a
    // stale socket would make the wait below pass with no server behind it.
    let free = |n: u32| {
        !std::path::Path::new(&format!("/tmp/.X11-unix/X{n}")).exists() && !std::path::Path::new(&format!("/tmp/.X{n}-lock")).exists()
    };
    let first = 50 + std::process::id() % 400;
    let n = (first..first + 400).find(|&n| free(n)).expect("a free X display number");
    let display = format!(":{n}");
    let _x = Kill(
        Command::new("Xvfb")
            .args([display.as_str(), "-screen", "0", "800x700x24", "-nolisten", "tcp"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb starts"),
    );
    let socket = format!("/tmp/.X11-unix/X{}", &display[1..]);
    let t0 = Instant::now();
    while !std::path::Path::new(&socket).exists() {
        assert!(t0.elapsed() < Duration::from_secs(10), "Xvfb did not start");
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = Scratch::file("window", "push.demo");
    let mut teach = Kill(
        Command::new(env!("CARGO_BIN_EXE_viewteach"))
            .args(["teach", "scenes/push.toml", "--out"])
            .arg(&out)
            .env("DISPLAY", &display)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("viewteach teach starts"),
    );
    // Wait for the window, focus it, hold keys, press Enter.
    let t0 = Instant::now();
    let wid = loop {
        let w = xdotool(&display, &["search", "--name", "viewteach"]);
        if let Some(id) = w.lines().next() {
            break id.trim().to_string();
        }
        if let Ok(Some(status)) = teach.0.try_wait() {
            let mut err = String::new();
            if let Some(mut e) = teach.0.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut e, &mut err);
            }
            panic!("viewteach teach exited ({status}) before its window appeared on {display}: {err}");
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "the teaching window did not appear on {display}");
        std::thread::sleep(Duration::from_millis(100));
    };
    xdotool(&display, &["windowfocus", &wid]);
    std::thread::sleep(Duration::from_millis(300));
    for (key, ms) in [("Right", 700u64), ("Up", 400), ("a", 300)] {
        xdotool(&display, &["keydown", key]);
        std::thread::sleep(Duration::from_millis(ms));
        xdotool(&display, &["keyup", key]);
    }
    // z (W) is not active in the pushing scene: pressing it must not record a z action.
    xdotool(&display, &["keydown", "w"]);
    std::thread::sleep(Duration::from_millis(300));
    xdotool(&display, &["keyup", "w"]);
    xdotool(&display, &["key", "Return"]);
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = teach.0.try_wait().unwrap() {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "viewteach teach did not exit after Enter");
        std::thread::sleep(Duration::from_millis(100));
    };
    assert!(status.success(), "teach exited with {status}");

    let d = Demo::load(&out).expect("the window saved a readable demo");
    assert_eq!(d.maker, viewteach::demo::Maker::Person);
    assert!(d.len() > 20, "{} records", d.len());
    // Actions are the active DOFs' (x, y, theta) only; x, y and theta were all pressed.
    assert_eq!(d.active.len(), 3);
    let col_nonzero = |j: usize| (0..d.len()).any(|t| d.actions[t * 3 + j] != 0.0);
    assert!(col_nonzero(0) && col_nonzero(1) && col_nonzero(2), "x, y and theta presses were recorded");
    for t in 0..d.len() {
        let a = d.action_full(t);
        assert_eq!(a[2], 0.0, "z is inactive");
        assert_eq!(a[4], 0.0, "alpha is inactive");
    }
    assert_ne!(d.frame(0), d.frame(d.len() - 1), "the images change as the hand moves");
}
