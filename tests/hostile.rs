//! The hostile inputs found by fuzzing and by hand: each makes `drape check` exit 2 with the
//! right file and line, under a 200 MB address-space limit and one second of CPU time
//! (enforced by the kernel through `ulimit`, so a hang or a huge allocation fails the test
//! instead of the machine).

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// A scratch copy of the shipped assets with one file edited.
fn scratch(tag: &str, file: &str, edit: &dyn Fn(&str) -> String) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("drape-hostile-{tag}-{}", std::process::id()));
    for sub in [
        "assets/scenes",
        "assets/characters/default",
        "assets/motions",
        "assets/face",
    ] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
        for entry in std::fs::read_dir(root.join(sub)).unwrap() {
            let p = entry.unwrap().path();
            std::fs::copy(&p, dir.join(sub).join(p.file_name().unwrap())).unwrap();
        }
    }
    let target = dir.join(file);
    let text = std::fs::read_to_string(&target).unwrap();
    let new = edit(&text);
    assert_ne!(new, text, "{tag}: the edit changed nothing");
    std::fs::write(&target, new).unwrap();
    dir
}

/// Runs `drape check SCENE` with the kernel's limits, returning its exit code and stderr.
fn check_limited(scene: &Path) -> (Option<i32>, String) {
    let out = Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 204800 && ulimit -t 1 && exec \"$0\" check \"$1\"")
        .arg(env!("CARGO_BIN_EXE_drape"))
        .arg(scene)
        .output()
        .unwrap();
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// (tag, scene, file edited, edit, where the error must point: file suffix and ":line")
type Case = (
    &'static str,
    &'static str,
    &'static str,
    Box<dyn Fn(&str) -> String>,
    &'static str,
);

fn replace(old: &'static str, new: &'static str) -> Box<dyn Fn(&str) -> String> {
    Box::new(move |t: &str| t.replacen(old, new, 1))
}

#[test]
fn hostile_inputs_exit_2_at_the_right_line_in_bounded_time_and_memory() {
    let default = "assets/scenes/default.ron";
    let face = "assets/scenes/face.ron";
    let map = "assets/characters/default/blouse.map.ron";
    let skel = "assets/characters/default/skeleton.ron";
    let cases: Vec<Case> = vec![
        (
            "map_overflow",
            default,
            map,
            replace(
                "(Free, 356),\n    ]",
                "(Free, 356),\n        (Free, 9223372036854775807),\n    ]",
            ),
            "blouse.map.ron:3:",
        ),
        (
            "map_u32",
            default,
            map,
            replace("(Sticky, 73)", "(Sticky, 4294967295)"),
            "blouse.map.ron:3:",
        ),
        (
            "map_3e9",
            default,
            map,
            replace("(Sticky, 73)", "(Sticky, 3000000000)"),
            "blouse.map.ron:3:",
        ),
        (
            "joint_offset",
            default,
            skel,
            replace(
                "offset: Vec3(0.0, 0.17, 0.0)",
                "offset: Vec3(0.0, 1e19, 0.0)",
            ),
            "skeleton.ron:16:",
        ),
        (
            "radius",
            default,
            skel,
            replace(
                "radii: Vec3(0.165, 0.11, 0.115)",
                "radii: Vec3(0.165, 1e-45, 0.115)",
            ),
            "skeleton.ron:95:",
        ),
        (
            "coordinate",
            default,
            "assets/characters/default/pants.obj",
            Box::new(|t: &str| t.replacen("\nv ", "\nv 3.4e38 0 0\nv ", 1)),
            "pants.obj:",
        ),
        (
            "damping",
            default,
            default,
            replace("damping: 0.25", "damping: 2116"),
            "default.ron:13:",
        ),
        (
            "speed",
            default,
            default,
            replace("speed: 1.0", "speed: 1e30"),
            "default.ron:44:",
        ),
        (
            "fap_count",
            face,
            face,
            replace(
                "track: Some(\"../face/hello.track.csv\")",
                "fap: Some(\"../face/smile.fap\")",
            ),
            "",
        ),
        (
            "fap_huge",
            face,
            "assets/face/smile.fap",
            replace("smile_and_blink 25 100", "k 5 923372036854775807"),
            "smile.fap:1",
        ),
        (
            "fap_big",
            face,
            "assets/face/smile.fap",
            replace("smile_and_blink 25 100", "k 5 200000000"),
            "smile.fap:1",
        ),
        (
            "fap_slow",
            face,
            "assets/face/smile.fap",
            replace("smile_and_blink 25 100", "k 0.0001 100"),
            "smile.fap:1",
        ),
        (
            "fap_tiny",
            face,
            "assets/face/smile.fap",
            replace("smile_and_blink 25 100", "k 1e-30 100"),
            "smile.fap:1",
        ),
        (
            "fit",
            face,
            "assets/face/face.ron",
            Box::new(|t: &str| {
                t.replacen("fit_tolerance: 0.0002", "fit_tolerance: 1e-30", 1)
                    .replacen(
                        "fit_max_iterations: 3000",
                        "fit_max_iterations: 4000000000",
                        1,
                    )
            }),
            "face.ron:",
        ),
    ];
    let mut failures = Vec::new();
    for (tag, scene, file, edit, at) in &cases {
        // The FAP cases play the FAP file instead of the track.
        let dir = scratch(tag, file, edit.as_ref());
        if tag.starts_with("fap_") && *tag != "fap_count" {
            let s = dir.join(face);
            let t = std::fs::read_to_string(&s).unwrap();
            std::fs::write(
                &s,
                t.replacen(
                    "track: Some(\"../face/hello.track.csv\")",
                    "fap: Some(\"../face/smile.fap\")",
                    1,
                ),
            )
            .unwrap();
        }
        let (code, err) = check_limited(&dir.join(scene));
        std::fs::remove_dir_all(&dir).unwrap();
        if *tag == "fap_count" {
            // The unedited FAP file loads: the harness itself is sound.
            if code != Some(0) {
                failures.push(format!(
                    "{tag}: the shipped FAP file does not load: {code:?} {err}"
                ));
            }
            continue;
        }
        let first = err.lines().next().unwrap_or("");
        if code != Some(2) || !first.contains(at) || err.contains("panicked") {
            failures.push(format!("{tag}: exit {code:?}, want 2 at `{at}`: {err}"));
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[cfg(unix)]
#[test]
fn special_files_named_by_a_scene_are_refused_at_the_line_that_names_them() {
    let pants = "\"../characters/default/pants.obj\"";
    let cases: [(&str, &str, &str); 3] = [
        (
            "dev_zero",
            "\"/dev/zero\"",
            "`/dev/zero`: is a device: expected a regular file",
        ),
        (
            "folder",
            "\"../characters\"",
            "characters`: is a directory: expected a regular file",
        ),
        (
            "fifo",
            "\"../characters/default/fifo.obj\"",
            "fifo.obj`: is a FIFO (named pipe): expected a regular file",
        ),
    ];
    for (tag, path, says) in cases {
        let dir = scratch(tag, "assets/scenes/default.ron", &|t: &str| {
            t.replacen(pants, path, 1)
        });
        let fifo = dir.join("assets/characters/default/fifo.obj");
        let made = Command::new("mkfifo").arg(&fifo).status().unwrap();
        assert!(made.success());
        let (code, err) = check_limited(&dir.join("assets/scenes/default.ron"));
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(code, Some(2), "{tag}: {err}");
        assert!(
            err.contains("default.ron:20:22: ") && err.contains(says),
            "{tag}: {err}"
        );
    }
}

#[test]
fn missing_face_files_are_reported_where_the_scene_names_them() {
    let scene = "assets/scenes/face.ron";
    let cases: [(&str, &str, &str, &str); 3] = [
        (
            "track",
            "\"../face/hello.track.csv\"",
            "\"../face/nope.csv\"",
            "face.ron:98:21: `/assets/face/nope.csv`: cannot read file: no such file",
        ),
        (
            "facefile",
            "file: \"../face/face.ron\"",
            "file: \"../face/nope.ron\"",
            "face.ron:95:15: `/assets/face/nope.ron`: cannot read file: no such file",
        ),
        (
            "two",
            "track: Some(",
            "speech: Some(\"hi\"), track: Some(",
            "face.ron:94:5: the face names more than one",
        ),
    ];
    for (tag, old, new, says) in cases {
        let dir = scratch(tag, scene, &|t: &str| t.replacen(old, new, 1));
        let (code, err) = check_limited(&dir.join(scene));
        std::fs::remove_dir_all(&dir).unwrap();
        assert_eq!(code, Some(2), "{tag}: {err}");
        let shown = err
            .replace(&dir.display().to_string(), "")
            .replace("//", "/");
        assert!(shown.contains(says), "{tag}: {shown}");
    }
}
