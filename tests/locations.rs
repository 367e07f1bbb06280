//! Every validated value, set out of range in a copy of a shipped file, is reported at the
//! exact line and column where the value is written, with its allowed range.

#![allow(clippy::unwrap_used)]

use std::path::Path;

mod common;

use drape::scene::{self, LoadError, MemorySource};

const SCENE: &str = "assets/scenes/default.ron";
const SKELETON: &str = "assets/characters/default/skeleton.ron";
const CLIP: &str = "assets/motions/walk.ron";
const MAP: &str = "assets/characters/default/blouse.map.ron";

/// Every file the default scene reads, in memory under its real relative path.
fn source() -> MemorySource {
    common::shipped(&common::DEFAULT_SCENE_DIRS)
}

/// Replaces the first `old` after the first `anchor` in `file`, loads the default scene,
/// and returns the error and the edited text.
fn edited(file: &str, anchor: &str, old: &str, new: &str) -> (LoadError, String) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join(file)).unwrap();
    let a = text
        .find(anchor)
        .unwrap_or_else(|| panic!("no `{anchor}` in {file}"));
    let k = a + text[a..]
        .find(old)
        .unwrap_or_else(|| panic!("no `{old}` after `{anchor}` in {file}"));
    let edited = format!("{}{new}{}", &text[..k], &text[k + old.len()..]);
    let mut src = source();
    src.insert(file, edited.clone());
    match scene::load_scene(&src, Path::new(SCENE)) {
        Ok(_) => panic!("{file}: `{new}` loaded without error"),
        Err(e) => (e, edited),
    }
}

/// One case: in `file`, after `anchor`, `old` becomes `new`; the error must be in `file` at
/// `at` ("line:col"), the text there must start with `value`, and the message must contain
/// `says`.
struct Case {
    file: &'static str,
    anchor: &'static str,
    old: &'static str,
    new: &'static str,
    at: &'static str,
    value: &'static str,
    says: &'static str,
}

fn check(cases: &[Case]) {
    let mut failures = Vec::new();
    for c in cases {
        let (e, text) = edited(c.file, c.anchor, c.old, c.new);
        let got = format!("{}:{}", e.line.unwrap_or(0), e.col.unwrap_or(0));
        let line = text.lines().nth(e.line.unwrap_or(1) - 1).unwrap_or("");
        let there: String = line.chars().skip(e.col.unwrap_or(1) - 1).collect();
        let ok = e.path == Path::new(c.file)
            && got == c.at
            && there.starts_with(c.value)
            && e.message.contains(c.says);
        if !ok {
            failures.push(format!(
                "`{}` in {}: got {got} `{}` (text there: `{}`), want {} `{}` mentioning `{}`",
                c.new,
                c.file,
                e,
                there.chars().take(30).collect::<String>(),
                c.at,
                c.value,
                c.says
            ));
        }
    }
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

macro_rules! case {
    ($file:expr, $anchor:expr, $old:expr => $new:expr, $at:expr, $value:expr, $says:expr) => {
        Case {
            file: $file,
            anchor: $anchor,
            old: $old,
            new: $new,
            at: $at,
            value: $value,
            says: $says,
        }
    };
}

#[test]
fn mesh_parameters_are_reported_where_they_are_written() {
    // The blouse is the third mesh: a field-name search would land on the skin's.
    let b = "name: \"blouse\"";
    check(&[
        case!(SCENE, b, "particle_mass: 0.005" => "particle_mass: 0", "36:51", "0", "from 1e-5 to 10"),
        case!(SCENE, b, "stiffness: 16.0" => "stiffness: -1", "36:69", "-1", "N/m"),
        case!(SCENE, b, "damping: 0.113" => "damping: 2116", "36:84", "2116", "N·s/m from 0 to 10"),
        case!(SCENE, b, "bend_stiffness: 2.0" => "bend_stiffness: 1e9", "36:120", "1e9", "N/m"),
        case!(SCENE, b, "distance_stiffness: 1.0" => "distance_stiffness: -3", "36:145", "-3", "N/m"),
        case!(SCENE, b, "distance_damping: 0.01" => "distance_damping: 50", "36:168", "50", "N·s/m"),
        case!(SCENE, b, "rest_offset: 0.0" => "rest_offset: 2.0", "36:187", "2.0", "metres"),
        case!(SCENE, b, "follow: 0.9" => "follow: 1.5", "36:200", "1.5", "a fraction from 0 to 1"),
        case!(SCENE, b, "attract: 0.6" => "attract: -0.6", "36:214", "-0.6", "N/m"),
        case!(SCENE, b, "hold: 4.0" => "hold: inf", "36:225", "inf", "N/m"),
        case!(SCENE, b, "wind_drag: 0.004" => "wind_drag: -1", "36:241", "-1", "N·s/m"),
        case!(SCENE, b, "drag: 2.4600003" => "drag: -2", "36:254", "-2", "1/s"),
        case!(SCENE, b, "collision_offset: 0.006" => "collision_offset: 5", "36:283", "5", "metres"),
        case!(SCENE, b, "layer_gap: 0.008" => "layer_gap: -0.01", "36:301", "-0.01", "a gap in metres"),
        case!(SCENE, b, "max_stretch: Some(1.06)" => "max_stretch: Some(0.5)", "36:321", "Some(0.5)", "stretch ratio"),
    ]);
}

#[test]
fn solver_forces_motion_camera_lights_and_render_are_reported_where_they_are_written() {
    check(&[
        case!(SCENE, "solver:", "frame_dt: 0.016666668" => "frame_dt: 0", "56:19", "0", "seconds"),
        case!(SCENE, "solver:", "max_substeps: 64" => "max_substeps: 0", "58:23", "0", "substeps from 1 to 4096"),
        case!(SCENE, "solver:", "substeps: 1" => "substeps: 5000", "57:19", "5000", "substeps from 1 to 4096"),
        case!(SCENE, "solver:", "settle_frames: 90" => "settle_frames: 601", "65:24", "601", "settling frames from 0 to 600"),
        case!(SCENE, "solver:", "constraint_iterations: 32" => "constraint_iterations: 65", "66:32", "65", "constraint passes from 0 to 64"),
        case!(SCENE, "forces:", "gravity: Vec3(0.0, -9.81, 0.0)" => "gravity: Vec3(0.0, -9.81e9, 0.0)", "47:18", "Vec3(0.0, -9.81e9", "m/s²"),
        case!(SCENE, "wind:", "direction: Vec3(1.0, 0.0, 0.0)" => "direction: Vec3(1e30, 0.0, 0.0)", "49:24", "Vec3(1e30", "direction"),
        case!(SCENE, "wind:", "speed: 0.0" => "speed: -1", "50:20", "-1", "m/s"),
        case!(SCENE, "wind:", "gust_amplitude: 0.0" => "gust_amplitude: -1", "51:29", "-1", "gust"),
        case!(SCENE, "wind:", "gust_frequency: 0.5" => "gust_frequency: -0.5", "52:29", "-0.5", "Hz"),
        case!(SCENE, "motion:", "speed: 1.0" => "speed: 1e30", "44:16", "1e30", "playback speed"),
        case!(SCENE, "camera:", "eye: Vec3(2.4, 1.45, 3.0)" => "eye: Vec3(2.4, 1e19, 3.0)", "69:14", "Vec3(2.4, 1e19", "metres"),
        case!(SCENE, "camera:", "fov_deg: 35.0" => "fov_deg: 0.5", "71:18", "0.5", "degrees"),
        case!(SCENE, "lights:", "direction: Vec3(0.5, 1.0, 0.7)" => "direction: Vec3(0, 0, 0)", "76:24", "Vec3(0, 0, 0)", "non-zero"),
        case!(SCENE, "lights:", "color: (1.0, 0.96, 0.9)" => "color: (1.0, -0.96, 0.9)", "77:20", "(1.0, -0.96", "RGB"),
        case!(SCENE, "lights:", "intensity: 2.2" => "intensity: -1", "78:24", "-1", "light intensity"),
        case!(SCENE, "render:", "width: 1280" => "width: 0", "87:16", "0", "pixels"),
        case!(SCENE, "render:", "height: 720" => "height: 100000", "88:17", "100000", "pixels"),
        case!(SCENE, "render:", "msaa: 4" => "msaa: 3", "89:15", "3", "1 or 4"),
        case!(SCENE, "render:", "background: (0.16, 0.18, 0.22)" => "background: (0.16, 2.0, 0.22)", "90:21", "(0.16, 2.0", "RGB"),
        case!(SCENE, "name: \"pants\"", "color: (0.06, 0.09, 0.2)" => "color: (0.06, 0.09, 7)", "25:47", "(0.06, 0.09, 7)", "RGB"),
        case!(SCENE, "name: \"pants\"", "roughness: 0.85" => "roughness: 2", "25:97", "2", "fraction"),
    ]);
}

#[test]
fn skeleton_clip_and_map_values_are_reported_where_they_are_written() {
    check(&[
        case!(SKELETON, "\"chest\"", "offset: Vec3(0.0, 0.17, 0.0)" => "offset: Vec3(0.0, 1e19, 0.0)", "16:21", "Vec3(0.0, 1e19", "joint offset"),
        case!(SKELETON, "ellipsoids:", "radii: Vec3(0.165, 0.11, 0.115)" => "radii: Vec3(0.165, 1e-45, 0.115)", "95:20", "Vec3(0.165, 1e-45", "semi-axis in metres from 0.0001 to 10"),
        case!(SKELETON, "ellipsoids:", "center: Vec3(0.0, 0.96, -0.005)" => "center: Vec3(0.0, 3.4e38, -0.005)", "93:21", "Vec3(0.0, 3.4e38", "metres"),
        case!(SKELETON, "ellipsoids:", "rotation: Quat(0.0, 0.0, 0.0, 1.0)" => "rotation: Quat(0.0, 0.0, 0.0, 0.0)", "94:23", "Quat(0.0, 0.0, 0.0, 0.0)", "zero quaternion"),
        case!(CLIP, "fps:", "fps: 30.0" => "fps: 0.0001", "2:10", "0.0001", "key rate"),
        case!(CLIP, "root_translation:", "Vec3(0.0" => "Vec3(1e30", "24:9", "Vec3(1e30", "root translation"),
        case!(CLIP, "rotations: [", "Quat(0.0" => "Quat(NaN", "60:13", "Quat(NaN", "quaternion"),
        case!(MAP, "vertices:", "vertices: 450" => "vertices: 9223372036854775807", "2:15", "9223372036854775807", "at most"),
        case!(MAP, "runs:", "(Free, 356),\n    ]" => "(Free, 356),\n        (Free, 18446744073709551615),\n    ]", "3:5", "runs", "past the map's 450 vertices"),
    ]);
}

/// Parses OBJ text and returns the error's "line:col" and message.
fn obj_error(text: &[u8]) -> (String, String) {
    let p = Path::new("m.obj");
    let text = match drape::scene::source::decode_text(p, text.to_vec()) {
        Ok(t) => t,
        Err(e) => {
            return (
                format!("{}:{}", e.line.unwrap_or(0), e.col.unwrap_or(0)),
                e.message,
            )
        }
    };
    match drape::scene::obj::parse_obj(p, &text) {
        Ok(_) => panic!("{text:?} parsed"),
        Err(e) => (
            format!("{}:{}", e.line.unwrap_or(0), e.col.unwrap_or(0)),
            e.message,
        ),
    }
}

#[test]
fn obj_errors_have_a_line_and_column() {
    let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    let cases: &[(&str, &str, &str)] = &[
        (
            "v 0 0 0\nv 1 3.4e38 0\nv 0 1 0\nf 1 2 3\n",
            "2:5",
            "3.4e38 is out of range",
        ),
        ("v 0 0 0\nv 1 abc 0\n", "2:5", "`abc` is not a number"),
        ("v 0 0\n", "1:1", "`v` with 2 numbers"),
        (
            &format!("{tri}f 1 2 4\n"),
            "4:0",
            "face refers to vertex 4 but the file has 3 vertices",
        ),
        (&format!("{tri}f 1 2 0\n"), "4:7", "vertex index 0"),
        (
            &format!("{tri}f 1 2 -4\n"),
            "4:7",
            "reaches before the first vertex",
        ),
        (
            &format!("{tri}f 1 2 99999999999\n"),
            "4:7",
            "expected at most",
        ),
        (
            &format!("{tri}f 1 2/x 3\n"),
            "4:5",
            "bad vertex reference `2/x`",
        ),
        (&format!("{tri}f 1 2\n"), "4:1", "at least three"),
        (&format!("{tri}f 1 2 2\n"), "4:0", "degenerate"),
        (
            &format!("{tri}vt 0 0\nf 1/1 2/2 3/1\n"),
            "5:0",
            "texture coordinate 2 but the file has 1",
        ),
        (
            &format!("{tri}\nbogus 1 2\nf 1 2 3\n"),
            "5:1",
            "unknown statement `bogus`",
        ),
        (&format!("{tri}curv 0 1 1 2\n"), "4:1", "free-form"),
        (
            "v 0 0 0\r\nv 1 0 0 # c\r\nv 0 1 0\r\nf 1 2 3 x\r\n",
            "4:9",
            "bad vertex reference `x`",
        ),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 \\\n 2 \\\n 3 q\n",
            "6:4",
            "bad vertex reference `q`",
        ),
        ("# only a comment\n", "0:0", "no vertices"),
        (tri, "0:0", "no faces"),
    ];
    let mut bad = Vec::new();
    for (text, at, says) in cases {
        let (got, msg) = obj_error(text.as_bytes());
        if got != *at || !msg.contains(says) {
            bad.push(format!("{text:?}: got {got} `{msg}`, want {at} `{says}`"));
        }
    }
    // Bytes that are not UTF-8: reported by line, column and byte offset.
    let (got, msg) = obj_error(b"v 0 0 0\nv 1 \xff 0\n");
    if got != "2:5" || !msg.contains("byte offset 12") {
        bad.push(format!("non-UTF-8: got {got} `{msg}`"));
    }
    assert!(bad.is_empty(), "\n{}", bad.join("\n"));
}

#[test]
fn obj_variants_real_tools_write_are_read() {
    // Blender: objects, smoothing, materials, v/vt/vn; Maya: groups with several names,
    // `g default`; scanners: vertex colours; relative (negative) indices; quads.
    let text = "# Blender 4.2\nmtllib body.mtl\no Body\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1.0 0.5 0.2\n\
                vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\ns 1\nusemtl skin\nf 1/1/1 2/2/1 3/3/1 4/4/1\n\
                g default\ng arm left_side\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf -3//1 -2//1 -1//1\nl 1 2\np 1\n";
    let m = drape::scene::obj::parse_obj(Path::new("m.obj"), text).unwrap();
    assert_eq!(m.positions.len(), 7);
    assert_eq!(m.triangles, vec![[0, 1, 2], [0, 2, 3], [4, 5, 6]]);
    let names: Vec<&str> = m.groups.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["Body", "arm", "left_side"]);
    assert_eq!(m.groups[0].1, vec![0, 1]);
    assert_eq!(m.groups[1].1, vec![2]);
    assert_eq!(m.uvs[2], glam::Vec2::new(1.0, 1.0));
}

#[test]
fn behaviour_map_run_lengths_cannot_exhaust_memory() {
    let path = Path::new("m.map.ron");
    let cases = [
        (
            "BehaviourMapFile(vertices:2,runs:[(Sticky,2),(Free,9223372036854775807)])",
            "1:29",
            "run 2",
        ),
        (
            "BehaviourMapFile(vertices:2,runs:[(Sticky,4294967295)])",
            "1:29",
            "run 1 (4294967295 vertices)",
        ),
        (
            "BehaviourMapFile(vertices:2,runs:[(Sticky,3000000000)])",
            "1:29",
            "past the map's 2 vertices",
        ),
        (
            "BehaviourMapFile(vertices:2,runs:[(Sticky,1)])",
            "1:29",
            "runs add up to 1 vertices but the map has 2",
        ),
        (
            "BehaviourMapFile(vertices:18446744073709551615,runs:[])",
            "1:27",
            "at most 16777216",
        ),
    ];
    for (text, at, says) in cases {
        let t = std::time::Instant::now();
        let e = scene::load_behaviour_map(path, text, "m", 2).unwrap_err();
        assert!(t.elapsed().as_secs_f32() < 1.0);
        assert_eq!(format!("{}:{}", e.line.unwrap(), e.col.unwrap()), at, "{e}");
        assert!(e.message.contains(says), "{e}");
    }
    let ok = scene::load_behaviour_map(
        path,
        "BehaviourMapFile(vertices:3,runs:[(Sticky,1),(Free,2)])",
        "m",
        3,
    )
    .unwrap();
    assert_eq!(ok.len(), 3);
}

#[test]
fn a_missing_file_is_reported_where_the_scene_names_it() {
    let (e, _) = edited(
        SCENE,
        "name: \"blouse\"",
        "blouse.map.ron",
        "blouse.mapp.ron",
    );
    assert_eq!(e.path, Path::new(SCENE));
    assert_eq!((e.line, e.col), (Some(34), Some(37)), "{e}");
    assert!(
        e.message
            .contains("assets/characters/default/blouse.mapp.ron`: cannot read file: no such file"),
        "{e}"
    );
}

#[test]
fn paths_keep_their_leading_parent_folders() {
    use drape::scene::source::{normalize, resolve};
    assert_eq!(normalize(Path::new("../../x")), Path::new("../../x"));
    assert_eq!(normalize(Path::new("a/../../b/./c")), Path::new("../b/c"));
    assert_eq!(normalize(Path::new("/../a")), Path::new("/a"));
    assert_eq!(
        resolve(Path::new("scenes/s.ron"), "../../../m.obj"),
        Path::new("../../m.obj")
    );
    assert_eq!(
        resolve(Path::new("s.ron"), "../m.obj"),
        Path::new("../m.obj")
    );
}

#[cfg(unix)]
#[test]
fn special_files_are_refused_by_name() {
    use drape::scene::{AssetSource, FsSource};
    let cases = [
        ("/dev/zero", "is a device"),
        ("/dev/null", "is a device"),
        ("/tmp", "is a directory"),
        ("/no/such/file.obj", "cannot read file: no such file"),
    ];
    for (p, says) in cases {
        let t = std::time::Instant::now();
        let e = FsSource.read(Path::new(p)).unwrap_err();
        assert!(t.elapsed().as_secs_f32() < 1.0);
        assert!(
            e.to_string().starts_with(p) && e.message.contains(says),
            "{e}"
        );
    }
    let dir = std::env::temp_dir().join(format!("drape-fifo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("body.obj");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .map(|s| s.success());
    if made.unwrap_or(false) {
        let e = FsSource.read(&fifo).unwrap_err();
        assert!(e.message.contains("is a FIFO"), "{e}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_clip_key_with_the_wrong_rotation_count_is_reported_at_the_key() {
    // Drop one rotation from the second key.
    let (e, text) = edited(
        CLIP,
        "rotations: [",
        "],\n        [\n            Quat(",
        "],\n        [\n            Quat(0.0, 0.0, 0.0, 1.0), Quat(",
    );
    assert_eq!(e.path, Path::new(CLIP));
    let (line, col) = (e.line.unwrap(), e.col.unwrap());
    assert_eq!(
        text.lines().nth(line - 1).unwrap().chars().nth(col - 1),
        Some('['),
        "{e}"
    );
    // The second key's bracket: the second line under `rotations:` that is just `[`.
    let start = text[..text.find("rotations: [").unwrap()].lines().count();
    let second = text
        .lines()
        .enumerate()
        .skip(start)
        .filter(|(_, l)| l.trim() == "[")
        .nth(1)
        .unwrap()
        .0
        + 1;
    assert_eq!((line, col), (second, 9), "{e}");
    assert!(
        e.message
            .contains("key 2 has 18 rotations: expected one per joint (17)"),
        "{e}"
    );
}

#[test]
fn real_meshes_made_by_other_tools_load() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/realdata");
    let load = |name: &str| {
        let p = root.join(name);
        let text = drape::scene::AssetSource::read(&drape::scene::FsSource, &p).unwrap();
        drape::scene::obj::parse_obj(&p, &text).unwrap()
    };
    // Blender: an `o` object, `s` smoothing, 2,030 triangles and 212 quads.
    let body = load("mh_body_1229.obj");
    assert_eq!(body.positions.len(), 1229);
    assert_eq!(body.triangles.len(), 2030 + 2 * 212);
    assert_eq!(body.groups.len(), 1);
    assert_eq!(body.groups[0].0, "template_mesh.001");
    assert_eq!(body.groups[0].1.len(), body.triangles.len());
    assert!((body.positions[0] - glam::Vec3::new(-0.031994, 0.733642, 0.141138)).length() < 1e-6);
    let face = load("mediapipe_canonical_face_468.obj");
    assert_eq!(face.positions.len(), 468);
    assert_eq!(face.triangles.len(), 898);
    assert!(face.groups.is_empty() && face.uvs.is_empty());
    assert!((face.positions[1] - glam::Vec3::new(0.0, -1.126865, 7.475604)).length() < 1e-6);
}
