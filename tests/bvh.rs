//! BVH import: real files made by other tools, and synthetic variants of what such tools
//! write. Every error names the file, its line and column.

#![allow(clippy::unwrap_used)]

use std::path::{Path, PathBuf};
use std::time::Instant;

use drape::rig::{SourceMotion, NO_PARENT};
use drape::scene::bvh::parse_bvh;
use drape::scene::{LoadError, MAX_JOINTS};
use glam::{DQuat, Quat, Vec3};

fn fixture(name: &str) -> (PathBuf, String) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/realdata")
        .join(name);
    let text = std::fs::read_to_string(&path).unwrap();
    (path, text)
}

/// A rotation built by hand from a frame line's values: intrinsic, in the listed order.
fn euler(order: &str, degrees: [f64; 3]) -> Quat {
    let mut q = DQuat::IDENTITY;
    for (axis, d) in order.chars().zip(degrees) {
        let r = d.to_radians();
        q *= match axis {
            'X' => DQuat::from_rotation_x(r),
            'Y' => DQuat::from_rotation_y(r),
            _ => DQuat::from_rotation_z(r),
        };
    }
    q.as_quat()
}

fn assert_rotation(got: Quat, want: Quat) {
    let d = (got - want).length().min((got + want).length());
    assert!(d < 1e-5, "rotation {got:?}, want {want:?}");
}

fn parent_name(m: &SourceMotion, joint: &str) -> Option<String> {
    let p = m.parents[m.find(joint).unwrap()];
    (p != NO_PARENT).then(|| m.names[p as usize].clone())
}

/// Rotation of `joint` in `frame`.
fn rot(m: &SourceMotion, frame: usize, joint: &str) -> Quat {
    m.rotations[frame * m.joints() + m.find(joint).unwrap()]
}

/// Translation of `joint` in `frame`.
fn pos(m: &SourceMotion, frame: usize, joint: &str) -> Vec3 {
    m.translations[frame * m.joints() + m.find(joint).unwrap()]
}

fn parse(text: &str) -> Result<(SourceMotion, Vec<LoadError>), LoadError> {
    parse_bvh(Path::new("synthetic.bvh"), text)
}

fn ok(text: &str) -> (SourceMotion, Vec<LoadError>) {
    let (m, w) = parse(text).unwrap_or_else(|e| panic!("expected a motion: {e}"));
    assert!(m.is_consistent());
    (m, w)
}

/// Expects an error at `line:col` whose message contains `want`.
fn err(text: &str, line: usize, col: usize, want: &str) {
    let e = match parse(text) {
        Ok(_) => panic!("expected an error at {line}:{col} ({want})"),
        Err(e) => e,
    };
    assert_eq!(e.path, Path::new("synthetic.bvh"), "{e}");
    assert_eq!((e.line, e.col), (Some(line), Some(col)), "{e}");
    assert!(e.message.contains(want), "`{e}` should say `{want}`");
}

// ---------------------------------------------------------------------------------------
// Real files

#[test]
fn cmu_01_01() {
    let (path, text) = fixture("01_01.bvh");
    let t0 = Instant::now();
    let (m, warnings) = parse_bvh(&path, &text).unwrap();
    let elapsed = t0.elapsed();
    eprintln!("01_01.bvh parsed in {elapsed:?}");
    assert!(m.is_consistent());
    assert_eq!(m.joints(), 31);
    // The header says 2752 and 2752 frame lines follow.
    assert_eq!(m.frames(), 2752);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert!((m.fps - 1.0 / 0.0083333).abs() < 1e-9, "{}", m.fps);
    assert_eq!(m.names[0], "Hips");
    assert_eq!(m.parents[0], NO_PARENT);
    assert_eq!(m.names[30], "RThumb");
    assert_eq!(parent_name(&m, "LHipJoint").as_deref(), Some("Hips"));
    assert_eq!(parent_name(&m, "LeftUpLeg").as_deref(), Some("LHipJoint"));
    assert_eq!(parent_name(&m, "LeftShoulder").as_deref(), Some("Spine1"));
    assert_eq!(parent_name(&m, "RThumb").as_deref(), Some("RightHand"));
    assert_eq!(
        m.offsets[m.find("LeftUpLeg").unwrap()],
        Vec3::new(1.36306, -1.79463, 0.83929)
    );
    assert!(m.rest_rotations.iter().all(|q| *q == Quat::IDENTITY));
    assert_eq!(m.metres_per_unit, None);
    assert_eq!(m.up, None);

    // Frame 0 (line 188): the root at its position channels, LeftUpLeg's Zrotation -17.
    assert_eq!(pos(&m, 0, "Hips"), Vec3::new(9.3722, 17.8693, -17.3198));
    assert_rotation(rot(&m, 0, "Hips"), Quat::IDENTITY);
    assert_rotation(rot(&m, 0, "LeftUpLeg"), euler("ZYX", [-17.0, 0.0, 0.0]));
    assert_rotation(rot(&m, 0, "LeftArm"), euler("ZYX", [-5.0, 0.0, 0.0]));
    // Frame 1000 (line 1188): all three of the root's rotations are non-zero.
    assert_eq!(pos(&m, 1000, "Hips"), Vec3::new(9.0373, 18.1429, 44.5038));
    assert_rotation(
        rot(&m, 1000, "Hips"),
        euler("ZYX", [-4.7909, -7.8618, -3.2169]),
    );
    assert_rotation(
        rot(&m, 1000, "LeftUpLeg"),
        euler("ZYX", [-9.6522, 1.3129, 1.2199]),
    );
    // A joint without position channels keeps its offset in every frame.
    assert_eq!(
        pos(&m, 1000, "LeftUpLeg"),
        Vec3::new(1.36306, -1.79463, 0.83929)
    );

    // Seven End Sites: toes, head, fingers and thumbs.
    assert_eq!(m.end_sites.iter().filter(|e| e.is_some()).count(), 7);
    assert_eq!(
        m.end_sites[m.find("LeftToeBase").unwrap()],
        Some(Vec3::new(0.0, 0.0, 1.18966))
    );
    assert_eq!(
        m.end_sites[m.find("Head").unwrap()],
        Some(Vec3::new(0.03720, 1.77044, -0.06241))
    );
    assert_eq!(m.end_sites[0], None);
    assert!(elapsed.as_secs_f64() < 2.0, "took {elapsed:?}");
}

#[test]
fn mocapbank() {
    let (path, text) = fixture("test_mocapbank.bvh");
    let (m, warnings) = parse_bvh(&path, &text).unwrap();
    assert!(m.is_consistent());
    assert_eq!(m.joints(), 19);
    assert_eq!(m.frames(), 455);
    assert!(warnings.is_empty(), "{warnings:?}");
    assert!((m.fps - 1.0 / 0.033333).abs() < 1e-9, "{}", m.fps);
    assert_eq!(m.names[0], "Hips");
    assert_eq!(m.names[18], "RightAnkle");
    assert_eq!(parent_name(&m, "Chest").as_deref(), Some("Hips"));
    assert_eq!(parent_name(&m, "RightCollar").as_deref(), Some("Chest2"));
    assert_eq!(parent_name(&m, "Head").as_deref(), Some("Neck"));
    assert_eq!(parent_name(&m, "LeftHip").as_deref(), Some("Hips"));
    assert_eq!(
        m.offsets[m.find("Chest").unwrap()],
        Vec3::new(-0.1728, 10.2870, 0.1254)
    );

    // Frame 0 (line 120), ZXY order.
    assert_eq!(pos(&m, 0, "Hips"), Vec3::new(-44.0003, 93.5663, 229.0256));
    assert_rotation(rot(&m, 0, "Hips"), euler("ZXY", [-7.98, -20.33, -7.46]));
    assert_rotation(
        rot(&m, 0, "LeftShoulder"),
        euler("ZXY", [15.82, -32.83, -86.66]),
    );
    assert_rotation(
        rot(&m, 0, "RightShoulder"),
        euler("ZXY", [-18.72, -29.19, 73.96]),
    );

    assert_eq!(m.end_sites.iter().filter(|e| e.is_some()).count(), 5);
    assert_eq!(
        m.end_sites[m.find("LeftWrist").unwrap()],
        Some(Vec3::new(1.4871, -13.9919, 1.1523))
    );
    assert_eq!(
        m.end_sites[m.find("Head").unwrap()],
        Some(Vec3::new(0.0452, 18.0438, 0.3379))
    );
    assert_eq!(m.end_sites[m.find("Chest").unwrap()], None);
}

// ---------------------------------------------------------------------------------------
// Synthetic variants

/// A two-joint motion, two frames; line numbers in the comments.
const BASE: &str = "\
HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 8 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
1 2 3 10 20 30 40 50 60
4 5 6 0 0 0 0 0 0
";

#[test]
fn base_reads() {
    let (m, w) = ok(BASE);
    assert!(w.is_empty());
    assert_eq!(m.names, ["Hips", "Chest"]);
    assert_eq!(m.parents, [NO_PARENT, 0]);
    assert_eq!(m.frames(), 2);
    assert!((m.fps - 25.0).abs() < 1e-12);
    assert_eq!(pos(&m, 0, "Hips"), Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(pos(&m, 1, "Hips"), Vec3::new(4.0, 5.0, 6.0));
    assert_eq!(pos(&m, 0, "Chest"), Vec3::new(0.0, 10.0, 0.0));
    assert_rotation(rot(&m, 0, "Hips"), euler("ZXY", [10.0, 20.0, 30.0]));
    assert_rotation(rot(&m, 0, "Chest"), euler("ZXY", [40.0, 50.0, 60.0]));
    assert_eq!(m.end_sites, [None, Some(Vec3::new(0.0, 8.0, 0.0))]);
}

#[test]
fn crlf_tabs_braces_on_keyword_lines_names_with_spaces() {
    let text = "\u{feff}  hierarchy\r\n\
        ROOT\tBip01 Pelvis  {\r\n\
        \tOFFSET\t0.0\t0.0\t0.0 \r\n\
        \tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\t\r\n\
        \r\n\
        \tJOINT mixamorig:Left Up Leg\r\n\
        \t{ OFFSET 1 -2 3\r\n\
        \t\tCHANNELS 3 Zrotation Xrotation Yrotation\r\n\
        \t\tEND SITE { OFFSET 0 -1 0 }\r\n\
        \t}}\r\n\
        Motion\r\n\
        Frames:\t2\r\n\
        Frame time:\t0.0083333\r\n\
        \r\n\
        1\t2\t3\t0\t0\t0\t0\t0\t90 \r\n\
        \r\n\
        -1.5e0 .5 -0.00000 0 0 0 0 0 0\r\n\
        \r\n";
    let (m, w) = ok(text);
    assert!(w.is_empty(), "{w:?}");
    assert_eq!(m.names, ["Bip01 Pelvis", "mixamorig:Left Up Leg"]);
    assert_eq!(m.offsets[1], Vec3::new(1.0, -2.0, 3.0));
    assert_eq!(m.end_sites[1], Some(Vec3::new(0.0, -1.0, 0.0)));
    assert_eq!(m.frames(), 2);
    assert_eq!(m.translations[2], Vec3::new(-1.5, 0.5, 0.0));
    assert_rotation(m.rotations[1], euler("ZXY", [0.0, 0.0, 90.0]));
}

#[test]
fn six_channels_on_every_joint() {
    let text = BASE
        .replace(
            "CHANNELS 3 Zrotation Xrotation Yrotation",
            "CHANNELS 6 Yposition Xposition Zposition Xrotation Yrotation Zrotation",
        )
        .replace(
            "1 2 3 10 20 30 40 50 60\n4 5 6 0 0 0 0 0 0",
            "1 2 3 10 20 30 7 8 9 40 50 60\n4 5 6 0 0 0 0 0 0 0 0 0",
        );
    let (m, _) = ok(&text);
    // Yposition Xposition Zposition: the values go to y, x, z.
    assert_eq!(pos(&m, 0, "Chest"), Vec3::new(8.0, 7.0, 9.0));
    assert_eq!(pos(&m, 1, "Chest"), Vec3::ZERO);
    assert_rotation(rot(&m, 0, "Chest"), euler("XYZ", [40.0, 50.0, 60.0]));
}

#[test]
fn xyz_order_and_subsets_of_channels() {
    let text = BASE
        .replace(
            "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
            "CHANNELS 4 Yposition Xrotation Yrotation Zrotation",
        )
        .replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 0")
        .replace(
            "1 2 3 10 20 30 40 50 60\n4 5 6 0 0 0 0 0 0",
            "2 10 20 30\n5 0 0 0",
        );
    let (m, _) = ok(&text);
    // Yposition alone: x and z keep the offset's components.
    assert_eq!(pos(&m, 0, "Hips"), Vec3::new(0.0, 2.0, 0.0));
    assert_rotation(rot(&m, 0, "Hips"), euler("XYZ", [10.0, 20.0, 30.0]));
    assert_rotation(rot(&m, 0, "Chest"), Quat::IDENTITY);
    assert_eq!(pos(&m, 1, "Chest"), Vec3::new(0.0, 10.0, 0.0));
}

#[test]
fn several_roots() {
    let text = BASE.replace(
        "}\nMOTION",
        "}\nROOT Prop\n{\n  OFFSET 5 0 0\n  CHANNELS 1 Yrotation\n}\nMOTION",
    );
    let text = text
        .replace("60\n", "60 90\n")
        .replace("0 0 0 0 0 0\n", "0 0 0 0 0 0 0\n");
    let (m, _) = ok(&text);
    assert_eq!(m.names, ["Hips", "Chest", "Prop"]);
    assert_eq!(m.parents, [NO_PARENT, 0, NO_PARENT]);
    assert_rotation(rot(&m, 0, "Prop"), euler("Y", [90.0, 0.0, 0.0]));
}

#[test]
fn frames_count_one_more_or_one_less_is_a_warning() {
    for (said, word) in [(3, "3"), (1, "1")] {
        let text = BASE.replace("Frames: 2", &format!("Frames: {said}"));
        let (m, w) = ok(&text);
        assert_eq!(m.frames(), 2, "the frames present are played");
        assert_eq!(w.len(), 1, "{w:?}");
        assert_eq!(w[0].path, Path::new("synthetic.bvh"));
        assert_eq!(w[0].line, Some(17));
        assert_eq!(
            w[0].message,
            format!("Frames: says {word} but 2 frame lines follow; playing the 2 there are")
        );
    }
}

#[test]
fn a_huge_frames_count_is_a_warning_not_an_allocation() {
    let text = BASE.replace("Frames: 2", "Frames: 99999999999999");
    let (m, w) = ok(&text);
    assert_eq!(m.frames(), 2);
    assert!(m.rotations.capacity() < 64, "{}", m.rotations.capacity());
    assert_eq!(w.len(), 1);
    assert_eq!(w[0].line, Some(17));
    assert!(w[0].message.contains("99999999999999"), "{}", w[0]);
    // Past u64: still only advisory.
    let text = BASE.replace("Frames: 2", "Frames: 99999999999999999999999999");
    assert_eq!(ok(&text).1.len(), 1);
}

#[test]
fn blank_lines_between_and_after_frames_are_skipped() {
    let text = BASE.replace("60\n4", "60\n\n  \t\n4") + "\n\n   \n";
    let (m, w) = ok(&text);
    assert_eq!(m.frames(), 2);
    assert!(w.is_empty());
}

#[test]
fn a_frame_line_with_a_missing_value() {
    let text = BASE.replace("4 5 6 0 0 0 0 0 0", "4 5 6 0 0 0 0 0");
    err(
        &text,
        20,
        1,
        "frame 2 has 8 values: expected 9 (the channels of 2 joints)",
    );
}

#[test]
fn a_frame_line_with_an_extra_value() {
    let text = BASE.replace("4 5 6 0 0 0 0 0 0", "4 5 6 0 0 0 0 0 0 7 8");
    err(&text, 20, 19, "frame 2 has 11 values: expected 9");
}

#[test]
fn a_non_numeric_value() {
    let text = BASE.replace("1 2 3 10 20 30 40", "1 2 3 10 2O 30 40");
    err(
        &text,
        19,
        10,
        "`2O` is not a number: expected Xrotation of joint `Hips` (value 5 of frame 1)",
    );
    let text = BASE.replace("4 5 6 0 0 0 0 0 0", "4 5 6 0 0 0 0 nan 0");
    err(&text, 20, 15, "`nan`");
    let text = BASE.replace("4 5 6 0 0 0 0 0 0", "4 5 inf 0 0 0 0 0 0");
    err(&text, 20, 5, "`inf`");
    let text = BASE.replace("4 5 6 0 0 0 0 0 0", "4 5 6 0 0 0 0 1e400 0");
    err(&text, 20, 15, "`1e400` is not a finite number");
    let text = BASE.replace("4 5 6 0 0 0 0 0 0", "4 5 6 0 0 0 0 1e8 0");
    err(
        &text,
        20,
        15,
        "1e8 is out of range: expected Xrotation of joint `Chest` (value 8 of frame 2), an angle in degrees from -1e7 to 1e7",
    );
}

#[test]
fn unknown_channel() {
    let text = BASE.replace(
        "Zrotation Xrotation Yrotation\n    End",
        "Zrotation Xrotaton Yrotation\n    End",
    );
    err(&text, 9, 26, "unknown channel `Xrotaton`");
}

#[test]
fn channel_count_that_disagrees_with_the_names() {
    let text = BASE.replace("CHANNELS 3 Zrotation", "CHANNELS 4 Zrotation");
    err(&text, 9, 14, "CHANNELS 4 but 3 channel names follow");
    let text = BASE.replace("CHANNELS 3 Zrotation", "CHANNELS 4294967296 Zrotation");
    err(&text, 9, 14, "expected at most 6");
    let text = BASE.replace(
        "CHANNELS 3 Zrotation Xrotation Yrotation",
        "CHANNELS 3 Zrotation Xrotation Zrotation",
    );
    err(&text, 9, 36, "listed twice");
}

#[test]
fn missing_motion() {
    let text = &BASE[..BASE.find("MOTION").unwrap()];
    err(text, 16, 1, "expected MOTION");
}

#[test]
fn frame_time_zero_negative_or_huge() {
    for (t, col) in [("0", 13), ("-0.04", 13), ("11", 13), ("NaN", 13)] {
        let text = BASE.replace("Frame Time: 0.04", &format!("Frame Time: {t}"));
        err(&text, 18, col, "seconds per frame");
    }
    let text = BASE.replace("Frame Time: 0.04", "Frame Time:\t\t0");
    err(&text, 18, 14, "seconds per frame");
}

#[test]
fn too_many_joints() {
    // A root and 1024 children: the 1025th joint is refused at its line.
    let mut text = String::from("HIERARCHY\nROOT j0\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n");
    for j in 1..=MAX_JOINTS {
        text += &format!("JOINT j{j}\n{{\nOFFSET 0 1 0\n}}\n");
    }
    text += "}\nMOTION\nFrames: 1\nFrame Time: 1\n0\n";
    // Joint j (1-based after the root) starts at line 6 + 4·(j − 1).
    err(&text, 6 + 4 * (MAX_JOINTS - 1), 1, "at most 1024 joints");
    // A chain as deep is refused the same way, without recursion.
    let mut text = String::from("HIERARCHY\nROOT j0 {\nOFFSET 0 0 0\n");
    for j in 1..=MAX_JOINTS {
        text += &format!("JOINT j{j} {{ OFFSET 0 1 0\n");
    }
    err(&text, 3 + MAX_JOINTS, 1, "at most 1024 joints");
}

#[test]
fn duplicate_joint_names() {
    let text = BASE.replace("JOINT Chest", "JOINT Hips");
    err(
        &text,
        6,
        9,
        "joint `Hips` is defined twice (first at line 2)",
    );
}

#[test]
fn structure_errors_at_their_line_and_column() {
    // Not a BVH file.
    err("\n\n  ROOT Hips\n", 3, 3, "expected HIERARCHY");
    err("", 1, 1, "expected a BVH file");
    // A keyword where a brace belongs.
    let text = BASE.replace("  JOINT Chest\n  {\n", "  JOINT Chest\n  OFFSET 0 1 0\n");
    err(&text, 7, 3, "`OFFSET` after `JOINT Chest`: expected `{`");
    // A `}` that closes nothing.
    let text = BASE.replace("}\nMOTION", "}\n}\nMOTION");
    err(&text, 16, 1, "closes nothing");
    // An unclosed block meets MOTION.
    let text = BASE.replace("  }\n}\nMOTION", "  }\nMOTION");
    err(&text, 15, 1, "MOTION inside joint `Hips` (line 2)");
    // The file ends inside a block.
    err(
        &BASE[..BASE.find("    End").unwrap()],
        10,
        1,
        "ends inside joint `Chest`",
    );
    // OFFSET with too few, too many or non-numbers.
    let text = BASE.replace("OFFSET 0 10 0", "OFFSET 0 10");
    err(&text, 8, 5, "OFFSET has 2 values: expected 3");
    let text = BASE.replace("OFFSET 0 10 0", "OFFSET 0 10 0 4");
    err(&text, 8, 19, "after the 3 OFFSET values");
    let text = BASE.replace("OFFSET 0 10 0", "OFFSET 0 1O 0");
    err(&text, 8, 14, "`1O` is not a number");
    // No OFFSET in a joint, or in an End Site.
    let text = BASE.replace("    OFFSET 0 10 0\n", "");
    err(&text, 13, 3, "joint `Chest` (line 6) has no OFFSET");
    let text = BASE.replace("      OFFSET 0 8 0\n", "");
    err(&text, 12, 5, "End Site of `Chest` (line 10) has no OFFSET");
    // Something unknown in a joint.
    let text = BASE.replace("    End Site", "    Ende Site");
    err(&text, 10, 5, "`Ende` in joint `Chest`");
    let text = BASE.replace("    End Site", "    End Sight");
    err(&text, 10, 9, "expected `End Site`");
    // A joint without a name.
    let text = BASE.replace("JOINT Chest", "JOINT");
    err(&text, 6, 3, "without a name");
    // MOTION without `Frames:`, or `Frames:` that is not a count.
    let text = BASE.replace("Frames: 2\n", "");
    err(&text, 17, 1, "`Frame`: expected `Frames: N`");
    let text = BASE.replace("Frames: 2", "Frames: 2.5");
    err(&text, 17, 9, "not a frame count");
    let text = BASE.replace("Frame Time: 0.04\n", "");
    err(&text, 18, 1, "`1`: expected `Frame Time: T`");
}

#[test]
fn no_frame_lines() {
    let text = BASE.replace("1 2 3 10 20 30 40 50 60\n4 5 6 0 0 0 0 0 0\n", "\n\n");
    err(&text, 19, 1, "no frame lines");
}

#[test]
fn no_channels_at_all() {
    let text = "HIERARCHY\nROOT A\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 1\nFrame Time: 1\n\n";
    err(text, 9, 1, "no channels");
}

#[test]
fn lone_carriage_returns_end_lines_too() {
    let (m, w) = ok(&BASE.replace('\n', "\r"));
    assert!(w.is_empty());
    assert_eq!(m.frames(), 2);
    assert_eq!(m.names, ["Hips", "Chest"]);
    let text = BASE
        .replace("4 5 6 0 0 0 0 0 0", "4 5 6 0 0 0 0 0")
        .replace('\n', "\r");
    err(&text, 20, 1, "frame 2 has 8 values");
    let text = BASE
        .replace("CHANNELS 3 Zrotation", "CHANNELS 3 Qrotation")
        .replace('\n', "\r");
    err(&text, 9, 16, "unknown channel `Qrotation`");
    err(
        &BASE[..BASE.find("MOTION").unwrap()].replace('\n', "\r"),
        16,
        1,
        "expected MOTION",
    );
}

#[test]
fn end_sites_in_any_case_and_the_first_of_several() {
    for spelling in ["End Site", "End site", "END SITE", "end  Site"] {
        let text = BASE.replace(
            "    End Site\n    {\n      OFFSET 0 8 0\n    }\n",
            &format!("    {spelling}\n    {{\n      OFFSET 0 8 0\n    }}\n    End Site {{ OFFSET 0 9 0 }}\n"),
        );
        let (m, _) = ok(&text);
        assert_eq!(m.joints(), 2, "{spelling}: End Sites are not joints");
        assert_eq!(m.end_sites[1], Some(Vec3::new(0.0, 8.0, 0.0)), "{spelling}");
    }
}
