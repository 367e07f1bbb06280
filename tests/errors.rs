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

fn expect_error(tag: &str, file: &str, edit: impl Fn(&str) -> String, want_line: bool, want: &str) {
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
    if want_line {
        assert!(e.line.is_some(), "{tag}: no line in `{msg}`");
    }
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
        true,
        "nmae",
    );
}

#[test]
fn wrong_type_in_scene() {
    expect_error(
        "type",
        "assets/scenes/default.ron",
        |t| t.replacen("substeps: 1", "substeps: \"many\"", 1),
        true,
        "",
    );
}

#[test]
fn missing_obj_file() {
    let (_, r) = load_edited("missing", "assets/scenes/default.ron", |t| {
        t.replacen("pants.obj", "trousers.obj", 1)
    });
    let e = r.expect_err("a missing OBJ must be an error");
    assert!(e.path.ends_with("trousers.obj"), "{e}");
    assert!(e.to_string().contains("cannot read"), "{e}");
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
        true,
        "positive",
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
        true,
        "radii",
    );
}

#[test]
fn face_index_past_the_mesh() {
    expect_error(
        "index",
        "assets/characters/default/pants.obj",
        |t| format!("{t}f 1 2 99999\n"),
        true,
        "vertices",
    );
}

#[test]
fn nan_in_obj() {
    expect_error(
        "nan",
        "assets/characters/default/pants.obj",
        |t| t.replacen("\nv ", "\nv NaN 0 0\nv ", 1),
        true,
        "not finite",
    );
}

#[test]
fn malformed_obj_line() {
    expect_error(
        "malformed",
        "assets/characters/default/pants.obj",
        |t| t.replacen("\nv ", "\nv 1.0 abc 2.0\nv ", 1),
        true,
        "abc",
    );
}

#[test]
fn out_of_range_parameter() {
    expect_error(
        "param",
        "assets/scenes/default.ron",
        |t| t.replacen("particle_mass: 0.05", "particle_mass: -1.0", 1),
        true,
        "particle_mass",
    );
}

#[test]
fn impossible_solver_setting() {
    expect_error(
        "solver",
        "assets/scenes/default.ron",
        |t| t.replacen("substeps: 1", "substeps: 0", 1),
        true,
        "substeps",
    );
}

#[test]
fn clip_with_unknown_joint() {
    expect_error(
        "clip",
        "assets/motions/walk.ron",
        |t| t.replacen("\"spine\"", "\"tail\"", 1),
        true,
        "tail",
    );
}

#[test]
fn behaviour_map_of_the_wrong_size() {
    expect_error(
        "map",
        "assets/characters/default/blouse.map.ron",
        |t| t.replacen("vertices: 456", "vertices: 400", 1),
        true,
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
