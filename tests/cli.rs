//! The command line behaves as a well-made Rust program's does: help and version on stdout
//! with exit 0, usage errors with exit 2, several scenes per check, JSON that parses, a
//! closed pipe as a normal end.

#![allow(clippy::unwrap_used)]

use std::io::Read;
use std::path::Path;
use std::process::{Command, Stdio};

const DRAPE: &str = env!("CARGO_BIN_EXE_drape");

fn run(args: &[&str]) -> (Option<i32>, String, String) {
    let out = Command::new(DRAPE)
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn help_and_version() {
    let (code, out, _) = run(&["--version"]);
    assert_eq!(code, Some(0));
    assert_eq!(out.trim(), format!("drape {}", env!("CARGO_PKG_VERSION")));
    for sub in ["render", "check", "view", "soak", "completions"] {
        let (code, out, err) = run(&[sub, "--help"]);
        assert_eq!(code, Some(0), "{sub} --help: {err}");
        assert!(out.contains(&format!("Usage: drape {sub}")), "{sub}: {out}");
    }
    let (code, out, _) = run(&["render", "--help"]);
    assert_eq!(code, Some(0));
    assert!(
        out.contains("--frames <N>") && out.contains("[default: 60]"),
        "{out}"
    );
    let (code, out, _) = run(&["help", "check"]);
    assert_eq!(code, Some(0));
    assert!(out.contains("--json"), "{out}");
}

#[test]
fn usage_errors_exit_2_and_say_what_was_expected() {
    let (code, _, err) = run(&["render", "--frames", "x"]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("`x`: expected a whole number of frames"),
        "{err}"
    );
    let (code, _, err) = run(&["render", "--frames=0"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("at least 1 frame"), "{err}");
    let (code, _, err) = run(&["render", "--size", "10x"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("height"), "{err}");
    let (code, _, err) = run(&["check"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("<SCENES>"), "{err}");
    let (code, _, err) = run(&["frobnicate", "--now"]);
    assert_eq!(code, Some(2), "{err}");
    let (code, _, err) = run(&["completions", "tcsh"]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("bash") && err.contains("zsh") && err.contains("fish"),
        "{err}"
    );
}

#[test]
fn equals_form_is_accepted() {
    // A bad scene fails at loading, after the options were accepted.
    let (code, _, err) = run(&[
        "render",
        "--frames=10",
        "--size=64x32",
        "--out=/nonexistent/x",
        "no/such.ron",
    ]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("no/such.ron: cannot read file: no such file"),
        "{err}"
    );
    let (code, _, err) = run(&["view", "--exit-after-frames=3", "no/such.ron"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("no/such.ron"), "{err}");
}

#[test]
fn errors_say_their_cause_once() {
    let (code, _, err) = run(&["check", "Cargo.toml/x.ron"]);
    assert_eq!(code, Some(2));
    assert_eq!(
        err.trim(),
        "drape: Cargo.toml/x.ron: cannot read file: Not a directory"
    );
}

#[test]
fn no_display_is_a_machine_failure_not_bad_input() {
    let (code, _, err) = run(&["view", "--exit-after-frames", "3"]);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("no display"), "{err}");
}

#[test]
fn the_joint_editor_opens_only_a_fitted_scene() {
    let (code, _, err) = run(&["view", "assets/scenes/skirt.ron", "--edit-joints"]);
    assert_eq!(code, Some(2), "{err}");
    assert_eq!(
        err.trim(),
        "drape: --edit-joints: assets/scenes/skirt.ron was not written by `drape fit` (expected joints.json and skeleton.ron beside it): fit the body first"
    );
}

#[test]
fn check_reports_every_scene() {
    let (code, out, err) = run(&[
        "check",
        "assets/scenes/default.ron",
        "no/such.ron",
        "assets/scenes/skirt.ron",
    ]);
    assert_eq!(code, Some(2));
    assert!(
        out.contains("assets/scenes/default.ron: `Walk in trousers and blouse` is valid"),
        "{out}"
    );
    assert!(out.contains("assets/scenes/skirt.ron: `"), "{out}");
    assert!(
        err.contains("no/such.ron: cannot read file: no such file"),
        "{err}"
    );
    assert!(err.contains("1 of 3 scenes did not load"), "{err}");
    let (code, out, _) = run(&[
        "check",
        "assets/scenes/default.ron",
        "assets/scenes/face.ron",
    ]);
    assert_eq!(code, Some(0));
    assert_eq!(out.matches("is valid").count(), 2);
}

#[test]
fn check_json_is_one_object_per_scene() {
    let (code, out, _) = run(&["check", "--json", "assets/scenes/face.ron", "nope.ron"]);
    assert_eq!(code, Some(2));
    let lines: Vec<serde_json::Value> = out
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 2);
    let face = &lines[0];
    assert_eq!(face["scene"], "assets/scenes/face.ron");
    assert_eq!(face["valid"], true);
    assert_eq!(face["joints"], 17);
    assert_eq!(face["ellipsoids"], 19);
    let names: Vec<&str> = face["meshes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["skin", "pants", "blouse"]);
    assert_eq!(face["meshes"][0]["particles"], 1927);
    assert_eq!(face["face"]["particles"], 468);
    assert_eq!(face["face"]["feature_points"], 62);
    let bad = &lines[1];
    assert_eq!(bad["valid"], false);
    assert_eq!(bad["error"]["file"], "nope.ron");
    assert_eq!(bad["error"]["message"], "cannot read file: no such file");
    // A name with quotes and a backslash survives the round trip.
    let dir = std::env::temp_dir().join(format!("drape-cli-json-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("assets/scenes/default.ron"))
        .unwrap()
        .replace("\"../", &format!("\"{}/assets/scenes/../", root.display()))
        .replacen("Walk in trousers and blouse", "say \\\"hi\\\" \\\\ é", 1);
    let scene = dir.join("q.ron");
    std::fs::write(&scene, text).unwrap();
    let (code, out, err) = run(&["check", "--json", scene.to_str().unwrap()]);
    assert_eq!(code, Some(0), "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["name"], "say \"hi\" \\ é");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_closed_pipe_is_a_normal_end() {
    let mut child = Command::new(DRAPE)
        .args([
            "check",
            "assets/scenes/default.ron",
            "assets/scenes/skirt.ron",
            "assets/scenes/wind.ron",
        ])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close our end before drape writes (it loads a scene first), as `head -1` does once it
    // has its line: every write drape makes then fails with a broken pipe.
    drop(child.stdout.take());
    let mut err = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?}: {err}");
    assert!(
        !err.contains("panicked") && !err.contains("Broken pipe"),
        "{err}"
    );
}

#[test]
fn completions_for_each_shell() {
    for (shell, marker) in [
        ("bash", "_drape()"),
        ("zsh", "#compdef drape"),
        ("fish", "complete -c drape"),
    ] {
        let (code, out, err) = run(&["completions", shell]);
        assert_eq!(code, Some(0), "{shell}: {err}");
        assert!(
            out.contains(marker),
            "{shell}: {}",
            &out[..out.len().min(200)]
        );
        assert!(out.contains("soak"), "{shell}");
    }
}

#[test]
fn verbosity_flags_control_the_log() {
    let (code, _, err) = run(&["-v", "check", "assets/scenes/default.ron"]);
    assert_eq!(code, Some(0), "{err}");
    assert!(
        err.contains("[INFO  drape::scene] loaded assets/scenes/default.ron: 3 meshes"),
        "{err}"
    );
    let (code, _, err) = run(&["check", "assets/scenes/default.ron"]);
    assert_eq!(code, Some(0));
    assert_eq!(err, "", "warn level is quiet on a good scene");
    let (code, _, err) = run(&["check", "-q", "-v", "assets/scenes/default.ron"]);
    assert_eq!(code, Some(2), "-q and -v conflict: {err}");
}

#[test]
fn check_with_a_bvh_lists_the_joint_map() {
    let root = env!("CARGO_MANIFEST_DIR");
    let scene = format!("{root}/assets/scenes/default.ron");
    let bvh = format!("{root}/tests/fixtures/realdata/01_01.bvh");
    let (code, out, err) = run(&["check", &scene, "--motion", &bvh]);
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("motion: BVH"), "{out}");
    assert!(
        out.contains("31 joints, 2752 frames at 120.0005 fps"),
        "{out}"
    );
    for pair in [
        "Hips                     -> pelvis",
        "Spine1                   -> chest",
        "LeftForeArm              -> forearm_l",
        "RightFoot                -> foot_r",
    ] {
        assert!(out.contains(pair), "{pair} in {out}");
    }
    assert!(
        out.contains("source joints dropped (14; their rotation still reaches the joints below): LHipJoint, LeftToeBase"),
        "{out}"
    );
    let (code, out, _) = run(&["check", &scene, "--motion", &bvh, "--json"]);
    assert_eq!(code, Some(0));
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["motion"]["mapped"][0][0], "Hips");
    assert_eq!(v["motion"]["mapped"][0][1], "pelvis");
    assert_eq!(v["motion"]["source_joints"], 31);
    // A motion file that is not there: exit 2, the file named.
    let (code, _, err) = run(&["check", &scene, "--motion", "/nonexistent/x.bvh"]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("/nonexistent/x.bvh: cannot read file: no such file"),
        "{err}"
    );
}
