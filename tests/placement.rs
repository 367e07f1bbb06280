//! A mesh from outside Drape placed on the skeleton: the scene's per-mesh transform (unit,
//! up axis, scale, rotation, translation), and the warning for a mesh that lies away from
//! its skeleton, with a suggestion that works. The body is a real MakeHuman mesh (centred on
//! the origin, so its feet stand 0.82 m below the skeleton's).

#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;

use drape::scene::{self, LoadError, LoadedScene, MemorySource, MeshTransform, Units};
use glam::Vec3;

const BODY: &str = "assets/characters/realdata/mh_body_1229.obj";

fn body_text() -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/realdata/mh_body_1229.obj"),
    )
    .unwrap()
}

/// The default scene with its skin replaced by `obj`, placed by `transform` (RON text, or
/// empty for none); the body's groups are gone, so the skin's group behaviours go too.
fn scene_text(obj: &str, transform: &str) -> String {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/default.ron"),
    )
    .unwrap();
    let skin = "obj: \"../characters/default/skin.obj\",";
    assert!(text.contains(skin));
    let text = text.replacen(skin, &format!("obj: \"{obj}\",{transform}"), 1);
    let groups = "groups: [(\"hand_l\", Geometric), (\"hand_r\", Geometric), (\"foot_l\", Geometric), (\"foot_r\", Geometric)],";
    assert!(text.contains(groups));
    text.replacen(groups, "groups: [],", 1)
}

fn load(scene: &str, files: &[(&str, String)]) -> Result<LoadedScene, LoadError> {
    let mut src: MemorySource = common::shipped(&common::DEFAULT_SCENE_DIRS);
    for (p, t) in files {
        src.insert(p, t.as_bytes().to_vec());
    }
    src.insert("assets/scenes/user.ron", scene.as_bytes().to_vec());
    scene::load_scene(&src, Path::new("assets/scenes/user.ron"))
}

fn placement_warnings(s: &LoadedScene) -> Vec<&LoadError> {
    s.warnings
        .iter()
        .filter(|w| w.message.contains("lies away from its skeleton"))
        .collect()
}

/// (line, column), 1-based, of the first `needle` in `text`.
fn position(text: &str, needle: &str) -> (usize, usize) {
    let at = text.find(needle).unwrap();
    let line = text[..at].matches('\n').count() + 1;
    let col = at - text[..at].rfind('\n').map_or(0, |n| n + 1) + 1;
    (line, col)
}

/// The translation a warning suggests, parsed back out of its text.
fn suggested_translation(message: &str) -> Vec3 {
    let at = message.find("`translation: (").unwrap() + "`translation: (".len();
    let end = at + message[at..].find(')').unwrap();
    let v: Vec<f32> = message[at..end]
        .split(',')
        .map(|c| c.trim().parse().unwrap())
        .collect();
    Vec3::new(v[0], v[1], v[2])
}

#[test]
fn a_body_off_its_skeleton_is_reported_and_the_suggested_translation_places_it() {
    let text = scene_text("../characters/realdata/mh_body_1229.obj", "");
    let s = load(&text, &[(BODY, body_text())]).unwrap();
    let w = placement_warnings(&s);
    assert_eq!(w.len(), 1, "{:?}", s.warnings);
    let w = w[0];
    assert!(
        w.message.starts_with("mesh `skin` lies away"),
        "{}",
        w.message
    );
    // At the mesh's entry in the scene, where the transform goes.
    assert_eq!(w.path, Path::new("assets/scenes/user.ron"));
    assert_eq!(
        (w.line.unwrap(), w.col.unwrap()),
        position(&text, "\"skin\"")
    );
    println!("{w}");
    let t = suggested_translation(&w.message);
    // The body is centred on the origin and the skeleton stands on it: mostly up.
    assert!((0.75..0.95).contains(&t.y), "{t}");
    assert!(t.x.abs() < 0.05 && t.z.abs() < 0.15, "{t}");

    let placed = scene_text(
        "../characters/realdata/mh_body_1229.obj",
        &format!(
            " transform: Some(MeshTransform(translation: ({}, {}, {}))),",
            t.x, t.y, t.z
        ),
    );
    let s = load(&placed, &[(BODY, body_text())]).unwrap();
    assert!(placement_warnings(&s).is_empty(), "{:?}", s.warnings);
    // Half a metre short of it, the legs still overlap their ellipsoids, but a skin is
    // held to the skeleton's bounds.
    let low = scene_text(
        "../characters/realdata/mh_body_1229.obj",
        &format!(
            " transform: Some(MeshTransform(translation: ({}, {}, {}))),",
            t.x,
            t.y - 0.5,
            t.z
        ),
    );
    let short = load(&low, &[(BODY, body_text())]).unwrap();
    let w = placement_warnings(&short);
    assert_eq!(w.len(), 1, "{:?}", short.warnings);
    assert!(
        (suggested_translation(&w[0].message).y - 0.5).abs() < 0.01,
        "{}",
        w[0]
    );
    // Every vertex moved by exactly the translation.
    let raw = drape::scene::obj::parse_obj(Path::new(BODY), &body_text()).unwrap();
    for (a, b) in raw.positions.iter().zip(&s.trimeshes[0].positions) {
        assert!((*a + t - *b).length() < 1e-5, "{a} + {t} != {b}");
    }
}

/// The body written as a Z-up tool in centimetres would write it.
fn body_in_centimetres_z_up() -> String {
    body_text()
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            if f.first() == Some(&"v") {
                let (x, y, z): (f64, f64, f64) = (
                    f[1].parse().unwrap(),
                    f[2].parse().unwrap(),
                    f[3].parse().unwrap(),
                );
                // Y up, +Z front → Z up, -Y front.
                format!("v {} {} {}\n", x * 100.0, -z * 100.0, y * 100.0)
            } else {
                format!("{l}\n")
            }
        })
        .collect()
}

#[test]
fn a_z_up_body_in_centimetres_lands_where_the_metre_y_up_one_does() {
    let cm = "assets/characters/realdata/body_cm_z_up.obj";
    let move_up = "translation: (0.0, 0.83, 0.0)";
    let metres = scene_text(
        "../characters/realdata/mh_body_1229.obj",
        &format!(" transform: Some(MeshTransform({move_up})),"),
    );
    let want = load(&metres, &[(BODY, body_text())]).unwrap();
    let text = scene_text(
        "../characters/realdata/body_cm_z_up.obj",
        &format!(" transform: Some(MeshTransform(units: Centimetres, up: Z, {move_up})),"),
    );
    let got = load(&text, &[(cm, body_in_centimetres_z_up())]).unwrap();
    assert!(placement_warnings(&got).is_empty(), "{:?}", got.warnings);
    for (a, b) in want.trimeshes[0]
        .positions
        .iter()
        .zip(&got.trimeshes[0].positions)
    {
        assert!((*a - *b).length() < 1e-5, "{a} != {b}");
    }
    // Without the transform, the warning names the unit and the axis.
    let bare = scene_text("../characters/realdata/body_cm_z_up.obj", "");
    let s = load(&bare, &[(cm, body_in_centimetres_z_up())]).unwrap();
    let w = placement_warnings(&s);
    assert_eq!(w.len(), 1, "{:?}", s.warnings);
    assert!(
        w[0].message.contains("`units: Centimetres`") && w[0].message.contains("`up: Z`"),
        "{}",
        w[0].message
    );
    println!("{}", w[0]);
}

#[test]
fn transform_order_is_unit_up_scale_rotation_translation() {
    let t = MeshTransform {
        units: Units::Centimetres,
        up: drape::rig::UpAxis::Z,
        scale: 2.0,
        rotation_deg: Vec3::new(0.0, 90.0, 0.0),
        translation: Vec3::new(1.0, 2.0, 3.0),
    };
    let m = t.matrix();
    // (0, 0, 50) cm, up in the file: 0.5 m up, doubled to 1 m; a turn about Y leaves it;
    // then moved.
    let p = m.transform_point3(Vec3::new(0.0, 0.0, 50.0));
    assert!((p - Vec3::new(1.0, 3.0, 3.0)).length() < 1e-5, "{p}");
    // (50, 0, 0) cm: along +X, 1 m; a quarter turn about +Y takes +X to -Z.
    let p = m.transform_point3(Vec3::new(50.0, 0.0, 0.0));
    assert!((p - Vec3::new(1.0, 2.0, 2.0)).length() < 1e-5, "{p}");
    // (0, -50, 0) cm: the front of a Z-up file, +Z after the up axis, +X after the turn.
    let p = m.transform_point3(Vec3::new(0.0, -50.0, 0.0));
    assert!((p - Vec3::new(2.0, 2.0, 3.0)).length() < 1e-5, "{p}");
}

#[test]
fn impossible_transforms_are_refused_at_their_field() {
    let body = [(BODY, body_text())];
    let text = scene_text(
        "../characters/realdata/mh_body_1229.obj",
        " transform: Some(MeshTransform(scale: 0.0)),",
    );
    let e = load(&text, &body).err().unwrap();
    let (line, col) = position(&text, "scale: 0.0");
    assert_eq!(e.line, Some(line), "{e}");
    // At the value, after the field name.
    assert_eq!(e.col, Some(col + "scale: ".len()), "{e}");
    assert!(e.message.contains("a scale factor"), "{e}");

    let text = scene_text(
        "../characters/realdata/mh_body_1229.obj",
        " transform: Some(MeshTransform(rotation_deg: (0.0, 400.0, 0.0))),",
    );
    let e = load(&text, &body).err().unwrap();
    assert_eq!(e.line, Some(position(&text, "rotation_deg").0), "{e}");
    assert!(e.message.contains("an angle in degrees"), "{e}");

    // Within range field by field, but the body lands 16 km wide.
    let text = scene_text(
        "../characters/realdata/mh_body_1229.obj",
        " transform: Some(MeshTransform(scale: 10000.0, translation: (9000.0, 0.0, 0.0))),",
    );
    let e = load(&text, &body).err().unwrap();
    assert_eq!(
        (e.line.unwrap(), e.col.unwrap()),
        position(&text, "\"skin\""),
        "{e}"
    );
    assert!(
        e.message
            .starts_with("mesh `skin`: its transform puts vertex ")
            && e.message
                .ends_with("expected every vertex within 10000 m of the origin"),
        "{e}"
    );
}

#[test]
fn the_shipped_scenes_lie_on_their_skeletons() {
    for name in [
        "default.ron",
        "skirt.ron",
        "wind.ron",
        "squat.ron",
        "face.ron",
        "complete.ron",
        "mocap.ron",
    ] {
        let s = common::load_scene(name);
        assert!(
            placement_warnings(&s).is_empty(),
            "{name}: {:?}",
            s.warnings
        );
    }
}
