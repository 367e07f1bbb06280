//! Real motion in: BVH (and the scene's motion options) retargeted onto the default
//! character. Values, not shapes: joint positions within tolerances, feet that stay put,
//! errors at their line and column.

#![allow(clippy::unwrap_used)]

mod common;

use std::path::{Path, PathBuf};

use drape::rig::{Clip, Skeleton};
use drape::scene::{self, LoadError, LoadedScene, MemorySource};
use glam::{Affine3A, EulerRot, Quat, Vec3, Vec3A};

const CMU: &str = "tests/fixtures/realdata/01_01.bvh";
const MOCAPBANK: &str = "tests/fixtures/realdata/test_mocapbank.bvh";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The default scene with its `motion: MotionDesc(...)` replaced by `motion` (the fields, RON),
/// and `files` added beside the shipped motions.
fn scene_with(motion: &str, files: &[(&str, Vec<u8>)]) -> Result<LoadedScene, LoadError> {
    let mut src: MemorySource = common::shipped(&common::DEFAULT_SCENE_DIRS);
    let text = std::fs::read_to_string(root().join("assets/scenes/default.ron")).unwrap();
    let start = text.find("    motion: MotionDesc(").unwrap();
    let end = start + text[start..].find("    ),\n").unwrap() + "    ),\n".len();
    let scene = format!(
        "{}    motion: MotionDesc(\n{motion}\n    ),\n{}",
        &text[..start],
        &text[end..]
    );
    src.insert("assets/scenes/test.ron", scene.into_bytes());
    for (name, bytes) in files {
        src.insert(Path::new("assets/motions").join(name), bytes.clone());
    }
    scene::load_scene(&src, Path::new("assets/scenes/test.ron"))
}

fn read(rel: &str) -> Vec<u8> {
    std::fs::read(root().join(rel)).unwrap()
}

/// World joint positions of `clip` at key `k` (root travel included).
fn joints_at(skel: &Skeleton, clip: &Clip, t: f64) -> Vec<Vec3> {
    let mut rot = vec![Quat::IDENTITY; skel.len()];
    let root = clip.sample(t, &mut rot);
    let mut world = vec![Affine3A::IDENTITY; skel.len()];
    skel.forward_kinematics(&rot, Vec3A::from(root.as_vec3()), &mut world);
    world.iter().map(|m| Vec3::from(m.translation)).collect()
}

fn joint(skel: &Skeleton, name: &str) -> usize {
    skel.find(name).unwrap() as usize
}

// ---------------------------------------------------------------------------------------
// A BVH written from the default walk, in another tool's conventions

/// The BVH joints: (name, parent, character joint it stands for or None for an extra joint).
const MIXAMO: &[(&str, Option<&str>, Option<&str>)] = &[
    ("mixamorig:Hips", None, Some("pelvis")),
    ("mixamorig:Spine", Some("mixamorig:Hips"), Some("spine")),
    ("mixamorig:Spine2", Some("mixamorig:Spine"), Some("chest")),
    ("mixamorig:Neck", Some("mixamorig:Spine2"), Some("neck")),
    ("mixamorig:Head", Some("mixamorig:Neck"), Some("head")),
    ("mixamorig:LeftShoulder", Some("mixamorig:Spine2"), None),
    (
        "mixamorig:LeftArm",
        Some("mixamorig:LeftShoulder"),
        Some("upperarm_l"),
    ),
    (
        "mixamorig:LeftForeArm",
        Some("mixamorig:LeftArm"),
        Some("forearm_l"),
    ),
    (
        "mixamorig:LeftHand",
        Some("mixamorig:LeftForeArm"),
        Some("hand_l"),
    ),
    ("mixamorig:RightShoulder", Some("mixamorig:Spine2"), None),
    (
        "mixamorig:RightArm",
        Some("mixamorig:RightShoulder"),
        Some("upperarm_r"),
    ),
    (
        "mixamorig:RightForeArm",
        Some("mixamorig:RightArm"),
        Some("forearm_r"),
    ),
    (
        "mixamorig:RightHand",
        Some("mixamorig:RightForeArm"),
        Some("hand_r"),
    ),
    (
        "mixamorig:LeftUpLeg",
        Some("mixamorig:Hips"),
        Some("thigh_l"),
    ),
    (
        "mixamorig:LeftLeg",
        Some("mixamorig:LeftUpLeg"),
        Some("calf_l"),
    ),
    (
        "mixamorig:LeftFoot",
        Some("mixamorig:LeftLeg"),
        Some("foot_l"),
    ),
    (
        "mixamorig:RightUpLeg",
        Some("mixamorig:Hips"),
        Some("thigh_r"),
    ),
    (
        "mixamorig:RightLeg",
        Some("mixamorig:RightUpLeg"),
        Some("calf_r"),
    ),
    (
        "mixamorig:RightFoot",
        Some("mixamorig:RightLeg"),
        Some("foot_r"),
    ),
];

/// Writes the default scene's walk as a Mixamo-named BVH in centimetres, Z up, facing +Y
/// (turned away from the camera once Y is up), with clavicles the character
/// lacks (each taking a third of the way to the shoulder), at `fps`, ZXY channels.
fn walk_as_bvh(scene: &LoadedScene, fps: f64, seconds: f64) -> String {
    let skel = &scene.world.body.skeleton;
    let clip = &scene.world.clip;
    // Source world = C · character world: Y up becomes Z up, and the body turns 180°.
    let c = Quat::from_rotation_z(std::f32::consts::PI)
        * Quat::from_rotation_x(std::f32::consts::FRAC_PI_2);
    let offset_of = |name: &str| -> Vec3 {
        let (_, parent, role) = MIXAMO.iter().find(|j| j.0 == name).unwrap();
        let own = |r: &str| Vec3::from(skel.rest_offsets[joint(skel, r)]);
        match (role, parent) {
            (Some(r), _) if r.starts_with("upperarm") => own(r) * (2.0 / 3.0),
            (Some(r), _) => own(r),
            (None, _) => {
                let arm = if name.contains("Left") {
                    "upperarm_l"
                } else {
                    "upperarm_r"
                };
                own(arm) / 3.0
            }
        }
    };
    let mut s = String::from("HIERARCHY\n");
    let mut depth = 0usize;
    let mut stack: Vec<&str> = Vec::new();
    for (k, (name, parent, _)) in MIXAMO.iter().enumerate() {
        while stack.last().copied() != *parent && !stack.is_empty() {
            stack.pop();
            depth -= 1;
            s += &format!("{}}}\n", "\t".repeat(depth));
        }
        let tabs = "\t".repeat(depth);
        let o = c * offset_of(name) * 100.0;
        if k == 0 {
            s += &format!("ROOT {name}\n{{\n\tOFFSET {:.6} {:.6} {:.6}\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n", o.x, o.y, o.z);
        } else {
            s += &format!(
                "{tabs}JOINT {name}\n{tabs}{{\n{tabs}\tOFFSET {:.6} {:.6} {:.6}\n{tabs}\tCHANNELS 3 Zrotation Xrotation Yrotation\n",
                o.x, o.y, o.z
            );
        }
        let leaf = !MIXAMO.iter().any(|j| j.1 == Some(*name));
        if leaf {
            let end = if name.ends_with("Head") {
                Vec3::new(0.0, 0.2, 0.0)
            } else if name.ends_with("Foot") {
                Vec3::new(0.0, -0.05, 0.15)
            } else {
                Vec3::from(skel.rest_offsets[joint(skel, "forearm_l")]) * 0.4
            };
            let e = c * end * 100.0;
            s += &format!(
                "{tabs}\tEnd Site\n{tabs}\t{{\n{tabs}\t\tOFFSET {:.6} {:.6} {:.6}\n{tabs}\t}}\n",
                e.x, e.y, e.z
            );
        }
        stack.push(name);
        depth += 1;
    }
    while depth > 0 {
        depth -= 1;
        s += &format!("{}}}\n", "\t".repeat(depth));
    }
    let frames = (seconds * fps).round() as usize;
    s += &format!("MOTION\nFrames: {frames}\nFrame Time: {:.7}\n", 1.0 / fps);
    let mut rot = vec![Quat::IDENTITY; skel.len()];
    for f in 0..frames {
        let t = f as f64 / fps;
        let root = clip.sample(t, &mut rot).as_vec3();
        let mut line = Vec::new();
        let p = c * (Vec3::from(skel.rest_offsets[0]) + root) * 100.0;
        line.extend([p.x, p.y, p.z]);
        for (_, _, role) in MIXAMO {
            let local = match role {
                Some(r) => rot[joint(skel, r)],
                None => Quat::IDENTITY,
            };
            // Conjugated into the source's world, so the rest pose stands up in Z.
            let q = c * local * c.inverse();
            let (z, x, y) = q.to_euler(EulerRot::ZXY);
            line.extend([z.to_degrees(), x.to_degrees(), y.to_degrees()]);
        }
        let text: Vec<String> = line.iter().map(|v| format!("{v:.5}")).collect();
        s += &text.join(" ");
        s += "\n";
    }
    s
}

/// `s` plays `base`'s clip: at each key (60 Hz), every joint within 2 mm of it relative to
/// the pelvis, and the pelvis's travel and height from the start within 2 mm.
fn assert_plays(base: &LoadedScene, s: &LoadedScene, keys: &[usize]) {
    let skel = &s.world.body.skeleton;
    let clip = &s.world.clip;
    let start = joints_at(skel, &base.world.clip, 0.0)[0];
    let start_here = joints_at(skel, clip, 0.0)[0];
    for &k in keys {
        let t = k as f64 / 60.0;
        let want = joints_at(skel, &base.world.clip, t);
        let got = joints_at(skel, clip, t);
        for j in 0..skel.len() {
            let (w, g) = (want[j] - want[0], got[j] - got[0]);
            assert!(
                (w - g).length() < 2e-3,
                "key {k}, joint {}: {w:?} vs {g:?}",
                skel.names[j]
            );
        }
        let (w, g) = (want[0] - start, got[0] - start_here);
        assert!((w - g).length() < 2e-3, "key {k}: travel {w:?} vs {g:?}");
    }
}

#[test]
fn a_mixamo_bvh_in_centimetres_z_up_facing_away_plays_the_walk_it_was_written_from() {
    let base = common::load_scene("default.ron");
    let bvh = walk_as_bvh(&base, 120.0, 2.0);
    let s = scene_with(
        "        clip: \"../motions/walk.bvh\",\n        foot_lock: false,\n        looping: Some(false),\n        yaw_deg: Some(180.0),",
        &[("walk.bvh", bvh.into_bytes())],
    )
    .unwrap();
    let report = s.motion.as_ref().unwrap();
    // Every character joint is driven by the joint it was written from; the clavicles drop.
    for (source, _, role) in MIXAMO {
        match role {
            Some(r) => assert!(
                report.mapped.iter().any(|(a, b)| a == source && b == r),
                "{source} -> {r} in {:?}",
                report.mapped
            ),
            None => assert!(report.dropped.iter().any(|d| d == source)),
        }
    }
    assert!(report.undriven.is_empty(), "{:?}", report.undriven);
    assert!(report.unit.starts_with("centimetres"), "{}", report.unit);
    assert!(report.up.starts_with('Z'), "{}", report.up);
    assert!(
        (report.yaw_deg.abs() - 180.0).abs() < 1e-3,
        "{}",
        report.yaw_deg
    );
    assert!(
        (report.leg_scale - 0.01).abs() < 1e-4,
        "{}",
        report.leg_scale
    );
    let clip = &s.world.clip;
    assert_eq!(clip.fps, 60.0);
    assert_eq!(clip.frames(), 120);
    assert_plays(&base, &s, &[0, 17, 40, 77, 118]);
}

#[test]
fn the_cmu_clip_maps_every_character_joint_and_plays_at_60_hz() {
    let s = scene_with(
        "        clip: \"../motions/01_01.bvh\",",
        &[("01_01.bvh", read(CMU))],
    )
    .unwrap();
    let r = s.motion.as_ref().unwrap();
    let want = [
        ("Hips", "pelvis"),
        ("LowerBack", "spine"),
        ("Spine1", "chest"),
        ("Neck", "neck"),
        ("Head", "head"),
        ("LeftArm", "upperarm_l"),
        ("LeftForeArm", "forearm_l"),
        ("LeftHand", "hand_l"),
        ("LeftUpLeg", "thigh_l"),
        ("LeftLeg", "calf_l"),
        ("LeftFoot", "foot_l"),
        ("RightArm", "upperarm_r"),
        ("RightForeArm", "forearm_r"),
        ("RightHand", "hand_r"),
        ("RightUpLeg", "thigh_r"),
        ("RightLeg", "calf_r"),
        ("RightFoot", "foot_r"),
    ];
    for (a, b) in want {
        assert!(
            r.mapped.iter().any(|(x, y)| x == a && y == b),
            "{a} -> {b} in {:?}",
            r.mapped
        );
    }
    assert_eq!(r.mapped.len(), 17);
    assert_eq!(r.source_joints, 31);
    assert!((r.source_fps - 120.0).abs() < 0.01);
    // 0.056 m per unit, as the CMU conversion is known to be; from the legs, no common unit.
    assert!((r.leg_scale - 0.056).abs() < 0.004, "{}", r.leg_scale);
    let clip = &s.world.clip;
    assert_eq!(clip.fps, 60.0);
    // The jump's pelvis stays within a human range of heights above the floor, and the
    // lowest ankle sits at the character's rest ankle height.
    let skel = &s.world.body.skeleton;
    let ankle_rest = Vec3::from(skel.rest_world[joint(skel, "foot_l")].translation).y;
    let mut lows = Vec::new();
    let mut highest_pelvis = f32::NEG_INFINITY;
    let mut lowest_pelvis = f32::INFINITY;
    for k in 0..clip.frames() {
        let p = joints_at(skel, clip, k as f64 / 60.0);
        lows.push(p[joint(skel, "foot_l")].y.min(p[joint(skel, "foot_r")].y));
        highest_pelvis = highest_pelvis.max(p[0].y);
        lowest_pelvis = lowest_pelvis.min(p[0].y);
    }
    lows.sort_by(f32::total_cmp);
    // The standing ankle (5th percentile of the lower ankle) at its rest height; a foot
    // planted on the floor never sinks far below it.
    let standing = lows[lows.len() / 20];
    assert!(
        (standing - ankle_rest).abs() < 3e-3,
        "{standing} vs {ankle_rest}"
    );
    assert!(lows[0] > ankle_rest - 0.03, "{} vs {ankle_rest}", lows[0]);
    assert!(
        lowest_pelvis > 0.5 && highest_pelvis < 1.6,
        "{lowest_pelvis}..{highest_pelvis}"
    );
}

/// Horizontal distance an ankle moves between keys while it is low (within 2 cm of its
/// lowest) at both: how far a planted foot slides.
fn slide(s: &LoadedScene, name: &str) -> (f32, f32) {
    let skel = &s.world.body.skeleton;
    let clip = &s.world.clip;
    let a = joint(skel, name);
    let track: Vec<Vec3> = (0..clip.frames())
        .map(|k| joints_at(skel, clip, k as f64 / 60.0)[a])
        .collect();
    let lowest = track.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
    let (mut total, mut worst) = (0.0f32, 0.0f32);
    for w in track.windows(2) {
        if w[0].y < lowest + 0.02 && w[1].y < lowest + 0.02 {
            let d = Vec3::new(w[1].x - w[0].x, 0.0, w[1].z - w[0].z).length();
            total += d;
            worst = worst.max(d);
        }
    }
    (total, worst)
}

#[test]
fn planted_feet_stay_where_they_landed() {
    for file in [CMU, MOCAPBANK] {
        let name = Path::new(file).file_name().unwrap().to_str().unwrap();
        let clip = format!("        clip: \"../motions/{name}\",");
        let locked = scene_with(&clip, &[(name, read(file))]).unwrap();
        let free = scene_with(
            &format!("{clip}\n        foot_lock: false,"),
            &[(name, read(file))],
        )
        .unwrap();
        let planted = locked.motion.as_ref().unwrap().planted_frames;
        assert!(planted[0] > 60 && planted[1] > 60, "{file}: {planted:?}");
        assert_eq!(free.motion.as_ref().unwrap().planted_frames, [0, 0]);
        for foot in ["foot_l", "foot_r"] {
            let (total_free, _) = slide(&free, foot);
            let (total, worst) = slide(&locked, foot);
            eprintln!("{file} {foot}: slide {total_free:.3} m free, {total:.3} m locked (worst step {worst:.4} m)");
            assert!(
                total < 0.5 * total_free,
                "{file} {foot}: {total} vs {total_free}"
            );
        }
    }
}

#[test]
fn a_real_frame_count_that_disagrees_with_the_header_is_a_warning_and_the_frames_play() {
    let text = String::from_utf8(read(MOCAPBANK)).unwrap();
    let frames_line = text.lines().position(|l| l.starts_with("Frames:")).unwrap() + 1;
    let edited = text.replacen("Frames:\t455", "Frames:\t456", 1);
    assert_ne!(edited, text);
    let s = scene_with(
        "        clip: \"../motions/m.bvh\",",
        &[("m.bvh", edited.into_bytes())],
    )
    .unwrap();
    assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
    let w = &s.warnings[0];
    assert!(w.path.ends_with("assets/motions/m.bvh"), "{w}");
    assert_eq!(w.line, Some(frames_line), "{w}");
    assert_eq!(s.motion.as_ref().unwrap().source_frames, 455);
}

#[test]
fn trim_loop_speed_root_and_heading_options_do_what_they_say() {
    let files = [("01_01.bvh", read(CMU))];
    let clip = "        clip: \"../motions/01_01.bvh\",";
    // Trimmed by frames and by seconds: the same range.
    let a = scene_with(
        &format!("{clip}\n        start: Some(Frame(120)),\n        end: Some(Frame(480)),\n        looping: Some(false),"),
        &files,
    )
    .unwrap();
    let b = scene_with(
        &format!("{clip}\n        start: Some(Seconds(1.0)),\n        end: Some(Seconds(4.0)),\n        looping: Some(false),"),
        &files,
    )
    .unwrap();
    assert_eq!(a.motion.as_ref().unwrap().played, (120, 480));
    assert_eq!(b.motion.as_ref().unwrap().played, (120, 480));
    assert!((a.world.clip.duration() - 359.0 / 120.0).abs() < 1.0 / 60.0 + 1e-4);
    assert!(!a.world.clip.looping);
    // Looping with a 10-frame cross-fade: ten keys shorter, and the wrap has no jump.
    let l = scene_with(
        &format!("{clip}\n        start: Some(Frame(120)),\n        end: Some(Frame(480)),\n        loop_blend: Some(10),"),
        &files,
    )
    .unwrap();
    assert!(l.world.clip.looping);
    assert_eq!(l.world.clip.frames(), a.world.clip.frames() - 10);
    let skel = &l.world.body.skeleton;
    let d = l.world.clip.duration() as f64;
    let before = joints_at(skel, &l.world.clip, d - 1.0 / 60.0);
    let after = joints_at(skel, &l.world.clip, d);
    let step = |p: &[Vec3], q: &[Vec3]| {
        (0..p.len())
            .map(|j| ((p[j] - p[0]) - (q[j] - q[0])).length())
            .fold(0.0f32, f32::max)
    };
    let wrap = step(&before, &after);
    let inner = step(
        &joints_at(skel, &l.world.clip, d / 2.0),
        &joints_at(skel, &l.world.clip, d / 2.0 + 1.0 / 60.0),
    );
    assert!(
        wrap < 0.05,
        "pose jump at the wrap {wrap} m (mid-clip step {inner} m)"
    );
    // In place: no travel; the height still follows the source.
    let p = scene_with(&format!("{clip}\n        root_motion: InPlace,"), &files).unwrap();
    let full = scene_with(clip, &files).unwrap();
    let travel = |s: &LoadedScene| {
        s.world
            .clip
            .root_translation
            .iter()
            .map(|t| Vec3::new(t.x, 0.0, t.z).length())
            .fold(0.0f32, f32::max)
    };
    assert_eq!(travel(&p), 0.0);
    assert!(travel(&full) > 1.0, "{}", travel(&full));
    let heights = |s: &LoadedScene| -> Vec<f32> {
        s.world.clip.root_translation.iter().map(|t| t.y).collect()
    };
    let (hp, hf) = (heights(&p), heights(&full));
    let hmax = hp
        .iter()
        .zip(&hf)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    assert!(hmax < 0.1, "{hmax}");
    // Horizontal: travel kept, height fixed.
    let h = scene_with(&format!("{clip}\n        root_motion: Horizontal,"), &files).unwrap();
    assert!(h.world.clip.root_translation.iter().all(|t| t.y == 0.0));
    assert!((travel(&h) - travel(&full)).abs() < 1e-4);
    // An explicit heading turns the clip by that much about the vertical from the file's.
    let y0 = scene_with(&format!("{clip}\n        yaw_deg: Some(0.0),"), &files).unwrap();
    let y90 = scene_with(&format!("{clip}\n        yaw_deg: Some(90.0),"), &files).unwrap();
    assert_eq!(y0.motion.as_ref().unwrap().yaw_deg, 0.0);
    let k = y0.world.clip.frames() - 1;
    let (t0, t90) = (
        y0.world.clip.root_translation[k],
        y90.world.clip.root_translation[k],
    );
    // Rotating (x, z) by +90° about +Y gives (z, -x).
    assert!(
        (t90.x - t0.z).abs() < 1e-3 && (t90.z + t0.x).abs() < 1e-3,
        "{t0:?} {t90:?}"
    );
    // Playback speed still applies to imported clips.
    let fast = scene_with(&format!("{clip}\n        speed: 2.0,"), &files).unwrap();
    assert_eq!(fast.world.clip_speed, 2.0);
}

#[test]
fn joint_map_overrides_and_its_errors_point_at_the_scene_line() {
    let files = [("01_01.bvh", read(CMU))];
    let clip = "        clip: \"../motions/01_01.bvh\",";
    // Spine drives the chest instead of Spine1; Neck1 the neck.
    let s = scene_with(
        &format!("{clip}\n        joint_map: {{\"Spine\": \"chest\", \"Neck1\": \"neck\"}},"),
        &files,
    )
    .unwrap();
    let m = &s.motion.as_ref().unwrap().mapped;
    assert!(m.iter().any(|(a, b)| a == "Spine" && b == "chest"), "{m:?}");
    assert!(m.iter().any(|(a, b)| a == "Neck1" && b == "neck"), "{m:?}");
    assert!(!m.iter().any(|(a, _)| a == "Spine1"), "{m:?}");
    // A dropped source joint leaves its character joint undriven.
    let s = scene_with(
        &format!("{clip}\n        joint_map: {{\"Head\": \"\"}},"),
        &files,
    )
    .unwrap();
    assert_eq!(
        s.motion.as_ref().unwrap().undriven,
        vec!["head".to_string()]
    );
    // Unknown names: the scene line and column of the name.
    let e = scene_with(
        &format!("{clip}\n        joint_map: {{\"Hipz\": \"pelvis\"}},"),
        &files,
    )
    .unwrap_err();
    assert!(e.path.ends_with("assets/scenes/test.ron"), "{e}");
    assert_eq!((e.line, e.col), (Some(44), Some(21)), "{e}");
    assert!(e.message.contains("source joint `Hipz`"), "{e}");
    let e = scene_with(
        &format!("{clip}\n        joint_map: {{\"Hips\": \"pelvis2\"}},"),
        &files,
    )
    .unwrap_err();
    assert_eq!((e.line, e.col), (Some(44), Some(29)), "{e}");
    assert!(e.message.contains("character joint `pelvis2`"), "{e}");
    // Out-of-range options are refused while parsing, at their value.
    let e = scene_with(&format!("{clip}\n        yaw_deg: Some(400.0),"), &files).unwrap_err();
    assert_eq!((e.line, e.col), (Some(44), Some(18)), "{e}");
    let e = scene_with(
        &format!("{clip}\n        start: Some(Frame(5000)),"),
        &files,
    )
    .unwrap_err();
    assert_eq!(e.line, Some(44), "{e}");
}

#[test]
fn a_bvh_error_names_the_bvh_file_and_its_line() {
    let mut text = String::from_utf8(read(MOCAPBANK)).unwrap();
    // Drop the last value of the third frame line.
    let lines: Vec<&str> = text.lines().collect();
    let first_frame = lines
        .iter()
        .position(|l| l.starts_with("Frame Time"))
        .unwrap()
        + 1;
    let bad = first_frame + 2;
    let mut out: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    let trimmed = out[bad].trim_end();
    let cut = trimmed.rfind(|c: char| c.is_whitespace()).unwrap();
    out[bad] = trimmed[..cut].to_string();
    text = out.join("\n");
    let e = scene_with(
        "        clip: \"../motions/m.bvh\",",
        &[("m.bvh", text.into_bytes())],
    )
    .unwrap_err();
    assert!(e.path.ends_with("assets/motions/m.bvh"), "{e}");
    assert_eq!(e.line, Some(bad + 1), "{e}");
}

// ---------------------------------------------------------------------------------------
// The same walk as a glTF file, as Blender writes a Mixamo rig: an `Armature` node that
// turns Z-up centimetres into Y-up metres (rotation -90° about X, scale 0.01)

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in bytes.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

fn walk_as_gltf(scene: &LoadedScene, fps: f64, seconds: f64) -> String {
    let skel = &scene.world.body.skeleton;
    let clip = &scene.world.clip;
    let c = Quat::from_rotation_x(std::f32::consts::FRAC_PI_2);
    let joints: Vec<(&str, Option<&str>, Option<&str>)> = MIXAMO.to_vec();
    let offset = |k: usize| -> Vec3 {
        let (name, _, role) = joints[k];
        let own = |r: &str| Vec3::from(skel.rest_offsets[joint(skel, r)]);
        let o = match role {
            Some(r) if r.starts_with("upperarm") => own(r) * (2.0 / 3.0),
            Some(r) => own(r),
            None => {
                own(if name.contains("Left") {
                    "upperarm_l"
                } else {
                    "upperarm_r"
                }) / 3.0
            }
        };
        c * o * 100.0
    };
    let frames = (seconds * fps).round() as usize;
    let mut buf: Vec<u8> = Vec::new();
    let put = |v: &[f32], buf: &mut Vec<u8>| -> (usize, usize) {
        let at = buf.len();
        for x in v {
            buf.extend_from_slice(&x.to_le_bytes());
        }
        (at, v.len() * 4)
    };
    let mut views = Vec::new();
    let mut accessors = Vec::new();
    let times: Vec<f32> = (0..frames).map(|f| (f as f64 / fps) as f32).collect();
    let (at, len) = put(&times, &mut buf);
    views.push(format!(
        "{{\"buffer\":0,\"byteOffset\":{at},\"byteLength\":{len}}}"
    ));
    accessors.push(format!(
        "{{\"bufferView\":0,\"componentType\":5126,\"count\":{frames},\"type\":\"SCALAR\",\"min\":[0],\"max\":[{}]}}",
        times[frames - 1]
    ));
    let mut rot = vec![Quat::IDENTITY; skel.len()];
    let mut channels = Vec::new();
    let mut samplers = Vec::new();
    for (k, (_, _, role)) in joints.iter().enumerate() {
        let mut v = Vec::new();
        for f in 0..frames {
            clip.sample(f as f64 / fps, &mut rot);
            let local = role.map_or(Quat::IDENTITY, |r| rot[joint(skel, r)]);
            let q = c * local * c.inverse();
            v.extend([q.x, q.y, q.z, q.w]);
        }
        let (at, len) = put(&v, &mut buf);
        views.push(format!(
            "{{\"buffer\":0,\"byteOffset\":{at},\"byteLength\":{len}}}"
        ));
        accessors.push(format!(
            "{{\"bufferView\":{},\"componentType\":5126,\"count\":{frames},\"type\":\"VEC4\"}}",
            views.len() - 1
        ));
        samplers.push(format!(
            "{{\"input\":0,\"output\":{},\"interpolation\":\"LINEAR\"}}",
            accessors.len() - 1
        ));
        channels.push(format!(
            "{{\"sampler\":{},\"target\":{{\"node\":{},\"path\":\"rotation\"}}}}",
            samplers.len() - 1,
            k + 1
        ));
    }
    let mut v = Vec::new();
    for f in 0..frames {
        let root = clip.sample(f as f64 / fps, &mut rot).as_vec3();
        let p = c * (Vec3::from(skel.rest_offsets[0]) + root) * 100.0;
        v.extend([p.x, p.y, p.z]);
    }
    let (at, len) = put(&v, &mut buf);
    views.push(format!(
        "{{\"buffer\":0,\"byteOffset\":{at},\"byteLength\":{len}}}"
    ));
    accessors.push(format!(
        "{{\"bufferView\":{},\"componentType\":5126,\"count\":{frames},\"type\":\"VEC3\"}}",
        views.len() - 1
    ));
    samplers.push(format!(
        "{{\"input\":0,\"output\":{},\"interpolation\":\"LINEAR\"}}",
        accessors.len() - 1
    ));
    channels.push(format!(
        "{{\"sampler\":{},\"target\":{{\"node\":1,\"path\":\"translation\"}}}}",
        samplers.len() - 1
    ));
    // Node 0 is the Armature; joint k is node k + 1.
    let r = Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    let mut nodes = vec![format!(
        "{{\"name\":\"Armature\",\"rotation\":[{},{},{},{}],\"scale\":[0.01,0.01,0.01],\"children\":[1]}}",
        r.x, r.y, r.z, r.w
    )];
    for (k, (name, _, _)) in joints.iter().enumerate() {
        let kids: Vec<String> = joints
            .iter()
            .enumerate()
            .filter(|(_, j)| j.1 == Some(*name))
            .map(|(i, _)| (i + 1).to_string())
            .collect();
        let o = if k == 0 { Vec3::ZERO } else { offset(k) };
        let children = if kids.is_empty() {
            String::new()
        } else {
            format!(",\"children\":[{}]", kids.join(","))
        };
        nodes.push(format!(
            "{{\"name\":\"{name}\",\"translation\":[{},{},{}]{children}}}",
            o.x, o.y, o.z
        ));
    }
    let skin_joints: Vec<String> = (1..=joints.len()).map(|i| i.to_string()).collect();
    format!(
        "{{\"asset\":{{\"version\":\"2.0\",\"generator\":\"Khronos glTF Blender I/O v4.2\"}},\"scene\":0,\"scenes\":[{{\"nodes\":[0]}}],\"nodes\":[{}],\"skins\":[{{\"joints\":[{}]}}],\"animations\":[{{\"name\":\"Walk\",\"channels\":[{}],\"samplers\":[{}]}}],\"buffers\":[{{\"byteLength\":{},\"uri\":\"data:application/octet-stream;base64,{}\"}}],\"bufferViews\":[{}],\"accessors\":[{}]}}",
        nodes.join(","),
        skin_joints.join(","),
        channels.join(","),
        samplers.join(","),
        buf.len(),
        base64(&buf),
        views.join(","),
        accessors.join(",")
    )
}

#[test]
fn a_blender_style_gltf_of_the_walk_plays_the_walk() {
    let base = common::load_scene("default.ron");
    let gltf = walk_as_gltf(&base, 30.0, 2.0);
    let s = scene_with(
        "        clip: \"../motions/walk.gltf\",\n        animation: Some(\"Walk\"),\n        foot_lock: false,\n        looping: Some(false),\n        yaw_deg: Some(0.0),",
        &[("walk.gltf", gltf.into_bytes())],
    )
    .unwrap();
    let report = s.motion.as_ref().unwrap();
    assert_eq!(report.format, "glTF animation \"Walk\"");
    assert_eq!(report.mapped.len(), 17, "{:?}", report.mapped);
    assert!(report.unit.starts_with("metres"), "{}", report.unit);
    assert_eq!(report.up, "Y");
    assert!(
        (report.leg_scale - 1.0).abs() < 1e-3,
        "{}",
        report.leg_scale
    );
    assert_plays(&base, &s, &[0, 10, 33, 59, 90, 116]);
}

#[test]
fn a_following_camera_keeps_the_jumping_character_in_frame() {
    // The shipped motion-capture scene: forward jumps and a turn, travelling metres.
    let mut s = common::load_scene("mocap.ron");
    assert!(s.file.camera.follow);
    let aspect = s.file.render.width as f32 / s.file.render.height as f32;
    let skel = s.world.body.skeleton.clone();
    let (head, feet) = (
        joint(&skel, "head"),
        [joint(&skel, "foot_l"), joint(&skel, "foot_r")],
    );
    let mut worst = 0.0f32;
    let mut travelled = 0.0f32;
    let start = s.world.root_position();
    for _ in 0..(22 * 60) {
        s.world.pose(s.world.time + 1.0 / 60.0);
        s.world.time += 1.0 / 60.0;
        let cam = drape::present::scene_camera(&s.file, &s.world);
        let vp = cam.view_proj(aspect);
        let w = s.world.joint_world();
        for j in [0, head, feet[0], feet[1]] {
            let p = vp * Vec3::from(w[j].translation).extend(1.0);
            let ndc = p.truncate() / p.w;
            worst = worst.max(ndc.x.abs()).max(ndc.y.abs());
        }
        let r: Vec3A = s.world.root_position() + Vec3A::from(s.world.origin.as_vec3());
        travelled = travelled.max((r - start).length());
    }
    assert!(travelled > 2.0, "the clip travels: {travelled} m");
    assert!(
        worst < 0.9,
        "a joint left the middle 90% of the image: {worst}"
    );
}
