#![allow(clippy::unwrap_used)]
//! The real window under a virtual X server: `drape view --exit-after-frames N --screenshot`
//! must open the viewer, draw N frames and save an image showing the 3D view and the panels.
#![cfg(target_os = "linux")]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

const DRAPE: &str = env!("CARGO_BIN_EXE_drape");

/// An Xvfb server on a display of its own, stopped on drop.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Xvfb {
        let found = std::env::var_os("PATH")
            .map(|p| std::env::split_paths(&p).any(|d| d.join("Xvfb").is_file()))
            .unwrap_or(false);
        assert!(
            found,
            "Xvfb is needed for the window test: apt-get install -y xvfb (the CI script installs it)"
        );
        // A display number unlikely to clash with a running server or a parallel test run.
        for n in (200 + std::process::id() % 500)..(200 + std::process::id() % 500 + 50) {
            if Path::new(&format!("/tmp/.X11-unix/X{n}")).exists()
                || Path::new(&format!("/tmp/.X{n}-lock")).exists()
            {
                continue;
            }
            let display = format!(":{n}");
            let mut child = Command::new("Xvfb")
                .args([&display, "-screen", "0", "1280x800x24", "-nolisten", "tcp"])
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap();
            let socket = PathBuf::from(format!("/tmp/.X11-unix/X{n}"));
            let start = Instant::now();
            while start.elapsed() < Duration::from_secs(10) {
                if socket.exists() {
                    return Xvfb { child, display };
                }
                if let Ok(Some(_)) = child.try_wait() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
        panic!("could not start Xvfb on any display");
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn run_with_timeout(mut cmd: Command, limit: Duration) -> (i32, String) {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let out = child.wait_with_output().unwrap();
            let text = String::from_utf8_lossy(&out.stderr).into_owned()
                + &String::from_utf8_lossy(&out.stdout);
            return (status.code().unwrap_or(-1), text);
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "drape view did not exit within {limit:?}:\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn luminance(p: &image::Rgba<u8>) -> f32 {
    0.299 * p[0] as f32 + 0.587 * p[1] as f32 + 0.114 * p[2] as f32
}

#[test]
fn the_window_shows_the_3d_view_and_the_panels() {
    let x = Xvfb::start();
    let dir = std::env::temp_dir().join(format!("drape-window-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let shot = dir.join("window.png");
    let mut cmd = Command::new(DRAPE);
    cmd.args(["view", "--exit-after-frames", "120", "--screenshot"])
        .arg(&shot)
        .env("DISPLAY", &x.display)
        .env_remove("WAYLAND_DISPLAY")
        .env("XDG_RUNTIME_DIR", &dir);
    let (code, log) = run_with_timeout(cmd, Duration::from_secs(300));
    assert_eq!(code, 0, "drape view failed:\n{log}");
    assert!(log.contains("drew 120 frames"), "{log}");
    let img = image::open(&shot).unwrap().to_rgba8();
    let (w, h) = img.dimensions();
    assert!(w >= 900 && h >= 560, "window image is {w}x{h}");

    // Side panels: egui's dark panel fill, with light text on it.
    let region = |x0: u32, x1: u32, y0: u32, y1: u32| {
        let mut px = Vec::new();
        for y in y0..y1 {
            for x in x0..x1 {
                px.push(*img.get_pixel(x, y));
            }
        }
        px
    };
    for (name, px) in [
        ("left", region(4, 200, 60, h - 60)),
        ("right", region(w - 200, w - 4, 60, h - 60)),
    ] {
        let dark = px.iter().filter(|p| luminance(p) < 45.0).count();
        let text = px.iter().filter(|p| luminance(p) > 150.0).count();
        assert!(
            dark * 10 > px.len() * 6,
            "{name} panel is not mostly panel colour ({dark} of {})",
            px.len()
        );
        assert!(
            text > 300,
            "{name} panel shows no text ({text} light pixels)"
        );
    }

    // The 3D view in the middle: the scene's blue-grey background and the character (skin
    // tones: red well above blue) in front of it.
    let centre = region(w / 2 - 150, w / 2 + 150, 80, h - 80);
    let background = centre
        .iter()
        .filter(|p| p[2] > p[0] && luminance(p) > 40.0 && luminance(p) < 140.0)
        .count();
    let skin = centre
        .iter()
        .filter(|p| p[0] as i32 > p[2] as i32 + 40 && p[0] > 150)
        .count();
    assert!(
        background > centre.len() / 5,
        "no 3D background: {background}"
    );
    assert!(
        skin > 400,
        "no character in the 3D view: {skin} skin pixels"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn view_reports_bad_arguments_and_scenes_without_a_window() {
    let run = |args: &[&str]| {
        let out = Command::new(DRAPE)
            .args(args)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY")
            .output()
            .unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    };
    let (code, err) = run(&["view", "no/such/scene.ron", "--exit-after-frames", "5"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("no/such/scene.ron"), "{err}");
    let (code, err) = run(&["view", "--exit-after-frames", "zero"]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("`zero`: expected a whole number of frames"),
        "{err}"
    );
    let (code, err) = run(&["view", "--screenshot", "x.png"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("--exit-after-frames"), "{err}");
    // A missing display is the machine's failure (1), not bad input (2).
    let (code, err) = run(&["view", "--exit-after-frames", "3"]);
    assert_eq!(code, Some(1));
    assert!(err.contains("no display"), "{err}");
}
