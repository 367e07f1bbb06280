//! Every bad input gives an error naming the file (and line where there is one), never a panic.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::process::Command;

use drape::scene::{self, FsSource, LoadError};

/// Copies the default scene's files into a scratch folder, applies `edit` to one of them, and
/// loads the scene from there.
fn load_edited(
    tag: &str,
    file: &str,
    edit: impl Fn(&str) -> String,
) -> (PathBuf, Result<scene::LoadedScene, LoadError>) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("drape-errors-{tag}-{}", std::process::id()));
    for sub in [
        "assets/scenes",
        "assets/characters/default",
        "assets/motions",
    ] {
        let from = root.join(sub);
        let to = dir.join(sub);
        std::fs::create_dir_all(&to).unwrap();
        for entry in std::fs::read_dir(&from).unwrap() {
            let p = entry.unwrap().path();
            std::fs::copy(&p, to.join(p.file_name().unwrap())).unwrap();
        }
    }
    let target = dir.join(file);
    let text = std::fs::read_to_string(&target).unwrap();
    std::fs::write(&target, edit(&text)).unwrap();
    (
        target,
        scene::load_scene(&FsSource, &dir.join("assets/scenes/default.ron")),
    )
}

/// Expects an error in the edited file at `at` ("line:col", or "line" when the message has
/// no column) that mentions `want`.
fn expect_error(tag: &str, file: &str, edit: impl Fn(&str) -> String, at: &str, want: &str) {
    let (target, r) = load_edited(tag, file, edit);
    let e = match r {
        Ok(_) => panic!("{tag}: expected an error"),
        Err(e) => e,
    };
    let msg = e.to_string();
    assert!(
        e.path.ends_with(target.file_name().unwrap()),
        "{tag}: error names {} not {}: {msg}",
        e.path.display(),
        target.display()
    );
    let got = match (e.line, e.col) {
        (Some(l), Some(c)) => format!("{l}:{c}"),
        (Some(l), None) => format!("{l}"),
        _ => String::new(),
    };
    assert_eq!(got, at, "{tag}: wrong place in `{msg}`");
    assert!(
        msg.contains(want),
        "{tag}: `{msg}` does not mention `{want}`"
    );
}

#[test]
fn unknown_field_in_scene() {
    expect_error(
        "unknown",
        "assets/scenes/default.ron",
        |t| t.replacen("name:", "nmae:", 1),
        "2:5",
        "nmae",
    );
}

#[test]
fn wrong_type_in_scene() {
    expect_error(
        "type",
        "assets/scenes/default.ron",
        |t| t.replacen("substeps: 1", "substeps: \"many\"", 1),
        "57:18",
        "",
    );
}

#[test]
fn missing_obj_file() {
    let (_, r) = load_edited("missing", "assets/scenes/default.ron", |t| {
        t.replacen("pants.obj", "trousers.obj", 1)
    });
    let e = r.expect_err("a missing OBJ must be an error");
    // The scene names the file, so the error points at that line of the scene.
    assert!(e.path.ends_with("default.ron"), "{e}");
    assert_eq!((e.line, e.col), (Some(20), Some(22)), "{e}");
    assert!(
        e.to_string()
            .contains("trousers.obj`: cannot read file: no such file"),
        "{e}"
    );
}

#[test]
fn zero_radius_ellipsoid() {
    expect_error(
        "radius",
        "assets/characters/default/skeleton.ron",
        |t| {
            let at = t.find("radii: Vec3(").unwrap() + "radii: Vec3(".len();
            format!("{}0.0{}", &t[..at], &t[at + t[at..].find(',').unwrap()..])
        },
        "95:20",
        "semi-axis in metres from 0.0001 to 10",
    );
}

#[test]
fn negative_radius_ellipsoid() {
    expect_error(
        "negradius",
        "assets/characters/default/skeleton.ron",
        |t| {
            let at = t.find("radii: Vec3(").unwrap() + "radii: Vec3(".len();
            format!("{}-{}", &t[..at], &t[at..])
        },
        "95:20",
        "(-0.165, 0.11, 0.115) is out of range",
    );
}

#[test]
fn face_index_past_the_mesh() {
    expect_error(
        "index",
        "assets/characters/default/pants.obj",
        |t| format!("{t}f 1 2 99999\n"),
        "2180",
        "vertices",
    );
}

#[test]
fn nan_in_obj() {
    expect_error(
        "nan",
        "assets/characters/default/pants.obj",
        |t| t.replacen("\nv ", "\nv NaN 0 0\nv ", 1),
        "5:3",
        "NaN is out of range",
    );
}

#[test]
fn malformed_obj_line() {
    expect_error(
        "malformed",
        "assets/characters/default/pants.obj",
        |t| t.replacen("\nv ", "\nv 1.0 abc 2.0\nv ", 1),
        "5:7",
        "abc",
    );
}

#[test]
fn out_of_range_parameter() {
    expect_error(
        "param",
        "assets/scenes/default.ron",
        |t| t.replacen("particle_mass: 0.05", "particle_mass: -1.0", 1),
        "13:51",
        "particle mass in kg from 1e-5 to 10",
    );
}

#[test]
fn impossible_solver_setting() {
    expect_error(
        "solver",
        "assets/scenes/default.ron",
        |t| t.replacen("substeps: 1", "substeps: 0", 1),
        "57:19",
        "substeps",
    );
}

#[test]
fn clip_with_unknown_joint() {
    expect_error(
        "clip",
        "assets/motions/walk.ron",
        |t| t.replacen("\"spine\"", "\"tail\"", 1),
        "6:9",
        "tail",
    );
}

#[test]
fn behaviour_map_of_the_wrong_size() {
    expect_error(
        "map",
        "assets/characters/default/blouse.map.ron",
        |t| t.replacen("vertices: 450", "vertices: 400", 1),
        "2:5",
        "400",
    );
}

#[test]
fn cli_exits_2_on_bad_input() {
    let (target, _) = load_edited("cli", "assets/scenes/default.ron", |t| {
        t.replacen("name:", "nmae:", 1)
    });
    let out = Command::new(env!("CARGO_BIN_EXE_drape"))
        .arg("check")
        .arg(&target)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("default.ron:"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_drape"))
        .args(["render", "--frames", "x", "--out", "/tmp/x"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = Command::new(env!("CARGO_BIN_EXE_drape"))
        .args(["check", "/nonexistent/scene.ron"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/scene.ron"));
}

#[test]
fn check_prints_every_mesh() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(env!("CARGO_BIN_EXE_drape"))
        .arg("check")
        .arg(root.join("assets/scenes/skirt.ron"))
        .arg("--json")
        .output()
        .unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    for want in [
        "\"skin\"",
        "\"skirt\"",
        "\"blouse\"",
        "\"ellipsoids\":19",
        "\"joints\":17",
    ] {
        assert!(s.contains(want), "{want} missing from {s}");
    }
}
