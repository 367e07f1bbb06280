//! `drape fit`: the skeleton and its ellipsoids fitted to a real body (a MakeHuman mesh made
//! outside Drape), the same body with its arms raised to a T-pose, joints from a file (JSON or
//! BVH), the scene it writes, and bad input.

#![allow(clippy::unwrap_used, clippy::needless_range_loop)]

use std::path::{Path, PathBuf};
use std::process::Command;

use drape::rig::fit::{self, JOINTS};
use drape::scene::fit::{fit_body_file, parse_joint_centres, FitOutcome, FitRequest};
use drape::scene::{self, FsSource, MeshTransform, Units};
use glam::{Quat, Vec3};

const DRAPE: &str = env!("CARGO_BIN_EXE_drape");

fn fixture() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/realdata/mh_body_1229.obj")
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("drape-fit-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn fit_file(body: &Path, skeleton: Option<&Path>, transform: MeshTransform) -> FitOutcome {
    fit_body_file(
        &FsSource,
        &FitRequest {
            body,
            skeleton,
            transform,
        },
    )
    .unwrap()
}

/// The seventeen joints as Mixamo names them, in [`JOINTS`] order.
const MIXAMO: [&str; 17] = [
    "mixamorig:Hips",
    "mixamorig:Spine",
    "mixamorig:Spine2",
    "mixamorig:Neck",
    "mixamorig:Head",
    "mixamorig:LeftArm",
    "mixamorig:LeftForeArm",
    "mixamorig:LeftHand",
    "mixamorig:LeftUpLeg",
    "mixamorig:LeftLeg",
    "mixamorig:LeftFoot",
    "mixamorig:RightArm",
    "mixamorig:RightForeArm",
    "mixamorig:RightHand",
    "mixamorig:RightUpLeg",
    "mixamorig:RightLeg",
    "mixamorig:RightFoot",
];

fn j(name: &str) -> usize {
    fit::joint_index(name).unwrap()
}

fn mirror(p: Vec3) -> Vec3 {
    Vec3::new(-p.x, p.y, p.z)
}

/// The body as OBJ text with its vertices moved by `f`.
fn obj_with(f: impl Fn(usize, Vec3) -> Vec3) -> String {
    let text = std::fs::read_to_string(fixture()).unwrap();
    let m = scene::obj::parse_obj(&fixture(), &text).unwrap();
    let mut out = String::new();
    for (i, p) in m.positions.iter().enumerate() {
        let q = f(i, *p);
        out += &format!("v {} {} {}\n", q.x, q.y, q.z);
    }
    for t in &m.triangles {
        out += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    out
}

#[test]
fn joints_of_the_real_body_stand_where_a_body_has_them() {
    let o = fit_file(&fixture(), None, MeshTransform::default());
    let f = &o.fit;
    assert!(f.placed.iter().all(|&p| p));
    let p = &f.joints.positions;
    // Stood on the floor at the origin: the file is centred on its middle, 0.817 m up.
    assert!(
        (o.transform.translation.y - 0.8167).abs() < 1e-3,
        "{:?}",
        o.transform
    );
    let h = f.joints.tips.head.y;
    assert!((1.60..1.70).contains(&h), "height {h}");
    let at = |name: &str| p[j(name)].y / h;
    // Heights as shares of the body's (Drillis and Contini's tables give 0.53, 0.285, 0.039,
    // 0.818 for hip, knee, ankle and shoulder; the bounds allow for a real body's build).
    for (name, lo, hi) in [
        ("thigh_l", 0.48, 0.56),
        ("calf_l", 0.25, 0.31),
        ("foot_l", 0.03, 0.07),
        ("pelvis", 0.51, 0.60),
        ("chest", 0.66, 0.76),
        ("neck", 0.80, 0.88),
        ("head", 0.87, 0.94),
        ("upperarm_l", 0.76, 0.84),
    ] {
        assert!(
            (lo..hi).contains(&at(name)),
            "{name} at {:.3} of the height",
            at(name)
        );
    }
    // The mesh is symmetric, and so is the skeleton, to the millimetre.
    for (l, r) in JOINTS
        .iter()
        .map(|j| j.0)
        .filter(|n| n.ends_with("_l"))
        .map(|n| {
            let r = n.replace("_l", "_r");
            (j(n), j(&r))
        })
    {
        assert!(
            p[l].distance(mirror(p[r])) < 1e-3,
            "{} vs {}",
            JOINTS[l].0,
            JOINTS[r].0
        );
        assert!(p[l].x > 0.05, "{} is on the left (+X)", JOINTS[l].0);
    }
    for c in ["pelvis", "spine", "chest", "neck", "head"] {
        assert!(p[j(c)].x.abs() < 1e-3, "{c} on the midline");
    }
    // Arm: shoulder, elbow, wrist and fingertip go out and down the A-pose arm in order,
    // with a forearm shorter than the upper arm.
    let (sh, el, wr) = (p[j("upperarm_l")], p[j("forearm_l")], p[j("hand_l")]);
    let tip = f.joints.tips.fingers[0];
    assert!(sh.x < el.x && el.x < wr.x && wr.x < tip.x);
    assert!(sh.y > el.y && el.y > wr.y && wr.y > tip.y);
    let (upper, fore) = (sh.distance(el), el.distance(wr));
    assert!((0.17..0.32).contains(&upper), "upper arm {upper}");
    assert!(
        (0.15..0.27).contains(&fore) && fore < upper,
        "forearm {fore}"
    );
    // Leg: the knee between hip and ankle, the thigh a little longer than the shin.
    let (hip, knee, ankle) = (p[j("thigh_l")], p[j("calf_l")], p[j("foot_l")]);
    let (thigh, shin) = (hip.distance(knee), knee.distance(ankle));
    assert!(
        (0.35..0.48).contains(&thigh) && (0.33..0.46).contains(&shin),
        "{thigh} {shin}"
    );
    // Toes ahead of the ankle.
    assert!(f.joints.tips.toes[0].z > ankle.z + 0.08);
}

#[test]
fn ellipsoids_lie_inside_the_skin_and_follow_it() {
    let o = fit_file(&fixture(), None, MeshTransform::default());
    let f = &o.fit;
    // One per bone and one per shoulder, then those added where the skin lay far from them.
    assert!(
        f.ellipsoids.len() > 19 && f.ellipsoids.len() <= 19 + 96,
        "{}",
        f.ellipsoids.len()
    );
    let text = std::fs::read_to_string(fixture()).unwrap();
    let mut m = scene::obj::parse_obj(&fixture(), &text).unwrap();
    for v in &mut m.positions {
        *v += o.transform.translation;
    }
    // Every vertex outside every ellipsoid, but for a few in creases within tolerance.
    let deep = m
        .positions
        .iter()
        .filter(|v| {
            f.ellipsoids
                .iter()
                .map(|e| e.ellipsoid.exact_distance((**v).into()))
                .fold(f32::INFINITY, f32::min)
                < -fit::INSIDE_TOLERANCE_M
        })
        .count();
    assert!(
        deep <= m.positions.len() / 100,
        "{deep} vertices inside an ellipsoid"
    );
    assert_eq!(deep, f.inside);
    for (k, e) in f.ellipsoids.iter().enumerate() {
        assert!(e.ellipsoid.is_valid());
        // Bones' ellipsoids are limb-sized; added ones may be as small as a finger.
        let least = if k < 19 { 0.008 } else { 0.002 };
        assert!(
            e.ellipsoid.radii.min_element() > least,
            "{} collapsed: {:?}",
            e.name,
            e.ellipsoid.radii
        );
        assert!(e.vertices > 0);
        // Limbs and torso follow their skin to a few centimetres on average.
        let bound = if e.name.starts_with("hand") || e.name.starts_with("foot") || e.name == "head"
        {
            0.06
        } else {
            0.035
        };
        // (An added one is measured against the far skin it was fitted to, part of which
        // it could not reach.)
        if k < 19 {
            assert!(e.mean_m < bound, "{}: mean {} m", e.name, e.mean_m);
        }
        assert!(e.max_m >= e.mean_m);
        // Each is carried by its own bone's joint (shoulders by the chest; an added one is
        // named after its bone with a number).
        let carrier = if e.name.starts_with("shoulder") {
            "chest"
        } else if k < 19 {
            e.name.as_str()
        } else {
            e.name.rsplit_once('_').unwrap().0
        };
        assert_eq!(JOINTS[e.joint].0, carrier, "{}", e.name);
    }
    // The report's share, recomputed.
    let near = m
        .positions
        .iter()
        .filter(|v| {
            f.ellipsoids
                .iter()
                .map(|e| e.ellipsoid.exact_distance((**v).into()))
                .fold(f32::INFINITY, f32::min)
                .abs()
                <= 0.01
        })
        .count();
    assert!((near as f32 / m.positions.len() as f32 - f.within_1cm).abs() < 1e-6);
    // The issue's bar: at least 80% of the skin within 1 cm of the ellipsoids.
    assert!(f.within_1cm >= 0.8, "{}", f.within_1cm);
    // The body's own segments: hands and feet are the parts the skin's map leaves geometric.
    let map = drape::scene::fit::skin_map(f);
    let geometric: usize = map
        .runs
        .iter()
        .filter(|r| r.0 == drape::sim::Behaviour::Geometric)
        .map(|r| r.1)
        .sum();
    let ends = f
        .segment
        .iter()
        .filter(|&&b| ["hand_l", "hand_r", "foot_l", "foot_r"].contains(&JOINTS[b as usize].0))
        .count();
    assert_eq!(geometric, ends);
    assert!(ends > 200 && ends < 600, "{ends}");
}

/// The same body with each arm turned about its shoulder to lie along ±X.
fn t_posed(o: &FitOutcome) -> String {
    let f = &o.fit;
    let t = o.transform.translation;
    obj_with(|i, p| {
        let b = f.segment[i] as usize;
        for (k, s) in [(0usize, j("upperarm_l")), (1, j("upperarm_r"))] {
            if (s..=s + 2).contains(&b) {
                let sh = f.joints.positions[s];
                let tip = f.joints.tips.fingers[k];
                let side = if k == 0 { 1.0 } else { -1.0 };
                let q = Quat::from_rotation_arc((tip - sh).normalize(), Vec3::X * side);
                return sh + q * (p + t - sh) - t;
            }
        }
        p
    })
}

#[test]
fn a_t_pose_gives_the_same_skeleton_as_an_a_pose() {
    let a = fit_file(&fixture(), None, MeshTransform::default());
    let dir = tmp("tpose");
    let body = dir.join("t.obj");
    std::fs::write(&body, t_posed(&a)).unwrap();
    let t = fit_file(&body, None, MeshTransform::default());
    // In the file's coordinates: the arms' new bounds move the centring in Z.
    let pa = a.fit.joints.positions.map(|p| p - a.transform.translation);
    let pt = t.fit.joints.positions.map(|p| p - t.transform.translation);
    // Torso and legs do not move.
    for n in ["pelvis", "spine", "thigh_l", "calf_l", "foot_r", "chest"] {
        assert!(
            pa[j(n)].distance(pt[j(n)]) < 0.01,
            "{n}: {} vs {}",
            pa[j(n)],
            pt[j(n)]
        );
    }
    // The arm bones keep their lengths within 2 cm.
    for (x, y) in [
        ("upperarm_l", "forearm_l"),
        ("forearm_l", "hand_l"),
        ("upperarm_r", "forearm_r"),
    ] {
        let la = pa[j(x)].distance(pa[j(y)]);
        let lt = pt[j(x)].distance(pt[j(y)]);
        assert!((la - lt).abs() < 0.02, "{x}–{y}: {la} vs {lt}");
    }
    // And the T-pose arm lies along X.
    let arm = (pt[j("hand_l")] - pt[j("upperarm_l")]).normalize();
    assert!(arm.x > 0.97, "{arm}");
    for e in &t.fit.ellipsoids[..19] {
        assert!(
            e.ellipsoid.radii.min_element() > 0.008,
            "{} collapsed",
            e.name
        );
    }
    assert!(t.fit.within_1cm >= 0.8, "{}", t.fit.within_1cm);
}

#[test]
fn units_and_up_axis_are_undone_before_fitting() {
    let a = fit_file(&fixture(), None, MeshTransform::default());
    let dir = tmp("units");
    // Centimetres, Z up: (x, y, z) m → (100x, -100z, 100y) cm.
    let body = dir.join("cmz.obj");
    std::fs::write(&body, obj_with(|_, p| Vec3::new(p.x, -p.z, p.y) * 100.0)).unwrap();
    let b = fit_file(
        &body,
        None,
        MeshTransform {
            units: Units::Centimetres,
            up: drape::rig::UpAxis::Z,
            ..Default::default()
        },
    );
    for k in 0..JOINTS.len() {
        let (pa, pb) = (a.fit.joints.positions[k], b.fit.joints.positions[k]);
        assert!(pa.distance(pb) < 2e-3, "{}: {pa} vs {pb}", JOINTS[k].0);
    }
    // Without them the body is 165 m tall, which is refused with the likely cause.
    let e = fit_body_file(
        &FsSource,
        &FitRequest {
            body: &body,
            skeleton: None,
            transform: MeshTransform::default(),
        },
    )
    .unwrap_err();
    assert_eq!(e.path, body);
    assert!(
        e.message
            .contains("expected a standing body 0.5 to 2.5 m tall"),
        "{e}"
    );
    assert!(e.message.contains("centimetres"), "{e}");
}

#[test]
fn joints_from_a_file_are_used_as_given() {
    let a = fit_file(&fixture(), None, MeshTransform::default());
    let t = a.transform.translation;
    let dir = tmp("json");
    // Joint centres in the body file's coordinates, as a rig tool writes them, with a
    // Mixamo-style name for the left thigh and one joint the character lacks.
    let mut entries = Vec::new();
    for (k, (name, _)) in JOINTS.iter().enumerate() {
        let p = a.fit.joints.positions[k] - t + Vec3::new(0.0, 0.0, 0.01);
        let name = if *name == "thigh_l" {
            "mixamorig:LeftUpLeg"
        } else {
            name
        };
        entries.push(format!("  \"{name}\": [{}, {}, {}]", p.x, p.y, p.z));
    }
    entries.push("  \"LeftToeBase\": [0.1, -0.8, 0.15]".into());
    let text = format!("{{\n{}\n}}\n", entries.join(",\n"));
    let file = dir.join("joints.json");
    std::fs::write(&file, &text).unwrap();
    let o = fit_file(&fixture(), Some(&file), MeshTransform::default());
    assert!(o.fit.placed.iter().all(|&p| !p));
    for k in 0..JOINTS.len() {
        let want = a.fit.joints.positions[k] + Vec3::new(0.0, 0.0, 0.01);
        assert!(
            o.fit.joints.positions[k].distance(want) < 1e-5,
            "{}",
            JOINTS[k].0
        );
    }
    // The ignored joint is named, at its line and column.
    assert_eq!(o.warnings.len(), 1);
    let w = &o.warnings[0];
    assert_eq!((w.line, w.col), (Some(19), Some(3)));
    assert!(
        w.message
            .contains("`LeftToeBase` is none of the character's joints"),
        "{w}"
    );
    assert!(o
        .skeleton_note
        .as_deref()
        .unwrap()
        .starts_with("17 of 17 joints from"));

    // A partial file: the rest are placed from the mesh.
    let part = dir.join("part.json");
    let knee = a.fit.joints.positions[j("calf_l")] - t + Vec3::new(0.0, 0.02, 0.0);
    std::fs::write(
        &part,
        format!(
            "{{\"joints\": {{\"l_knee\": [{}, {}, {}]}}}}",
            knee.x, knee.y, knee.z
        ),
    )
    .unwrap();
    let o = fit_file(&fixture(), Some(&part), MeshTransform::default());
    assert_eq!(o.fit.placed.iter().filter(|&&p| !p).count(), 1);
    assert!(!o.fit.placed[j("calf_l")]);
    assert!(o.fit.joints.positions[j("calf_l")].distance(knee + t) < 1e-5);
    assert!(
        o.fit.joints.positions[j("calf_r")].distance(a.fit.joints.positions[j("calf_r")]) < 1e-5
    );
}

#[test]
fn joints_from_a_gltf_skeleton_are_used_as_given() {
    // An armature exported alone (no mesh, no skin): a root node scaled from centimetres,
    // joints named as Mixamo names them, translations relative to their parents.
    let a = fit_file(&fixture(), None, MeshTransform::default());
    let t = a.transform.translation;
    let names = MIXAMO;
    let file_pos = |k: usize| a.fit.joints.positions[k] - t + Vec3::new(0.0, 0.0, 0.01);
    let mut nodes =
        vec![r#"{"name": "Armature", "scale": [0.01, 0.01, 0.01], "children": [1]}"#.to_string()];
    for (k, (_, parent)) in JOINTS.iter().enumerate() {
        let from = parent.map_or(Vec3::ZERO, |p| file_pos(j(p)));
        let d = (file_pos(k) - from) * 100.0;
        let children: Vec<String> = JOINTS
            .iter()
            .enumerate()
            .filter(|(_, (_, p))| *p == Some(JOINTS[k].0))
            .map(|(c, _)| (c + 1).to_string())
            .collect();
        nodes.push(format!(
            r#"{{"name": "{}", "translation": [{}, {}, {}], "children": [{}]}}"#,
            names[k],
            d.x,
            d.y,
            d.z,
            children.join(", ")
        ));
    }
    let text = format!(
        r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": [0]}}], "nodes": [{}]}}"#,
        nodes.join(",\n")
    );
    let dir = tmp("gltf-skeleton");
    let file = dir.join("armature.gltf");
    std::fs::write(&file, &text).unwrap();
    let o = fit_file(&fixture(), Some(&file), MeshTransform::default());
    assert!(o.warnings.is_empty(), "{:?}", o.warnings);
    assert!(o.fit.placed.iter().all(|&p| !p));
    for k in 0..JOINTS.len() {
        let want = a.fit.joints.positions[k] + Vec3::new(0.0, 0.0, 0.01);
        assert!(
            o.fit.joints.positions[k].distance(want) < 1e-4,
            "{}: {} vs {want}",
            JOINTS[k].0,
            o.fit.joints.positions[k]
        );
    }
    assert!(o
        .skeleton_note
        .as_deref()
        .unwrap()
        .starts_with("17 of 17 joints from"));

    // A file whose nodes name no humanoid joint is refused, naming the file.
    let bad = dir.join("props.gltf");
    std::fs::write(
        &bad,
        r#"{"asset": {"version": "2.0"}, "nodes": [{"name": "Lamp"}, {"name": "Table"}]}"#,
    )
    .unwrap();
    let e = fit_body_file(
        &FsSource,
        &FitRequest {
            body: &fixture(),
            skeleton: Some(&bad),
            transform: MeshTransform::default(),
        },
    )
    .unwrap_err();
    assert_eq!(e.path, bad);
    assert!(
        e.message
            .contains("1 of its 2 joints are named as humanoid joints: expected a humanoid skeleton with at least 3"),
        "{e}"
    );
}

#[test]
fn bad_joint_files_are_refused_at_their_line_and_column() {
    let p = Path::new("joints.json");
    let e = parse_joint_centres(p, "{\n  \"pelvis\": [0, 1, 0],\n  \"head\" [0, 1.6, 0]\n}")
        .unwrap_err();
    assert_eq!((e.line, e.col), (Some(3), Some(10)));
    assert!(
        e.message
            .contains("expected a JSON object of joint name → [x, y, z]"),
        "{e}"
    );
    let e = parse_joint_centres(
        p,
        "{\n  \"pelvis\": [0, 1, 0],\n  \"head\": [0, \"up\", 0]\n}",
    )
    .unwrap_err();
    assert_eq!((e.line, e.col), (Some(3), Some(3)));
    assert!(
        e.message
            .contains("joint `head`: expected [x, y, z], three numbers within ±10000"),
        "{e}"
    );
    let e = parse_joint_centres(p, "{\"pelvis\": [0, 1e30, 0]}").unwrap_err();
    assert!(e.message.contains("three numbers within ±10000"), "{e}");
    let e = parse_joint_centres(p, "{\"Hips\": [0, 1, 0],\n\"pelvis\": [0, 1, 0]}").unwrap_err();
    assert_eq!((e.line, e.col), (Some(2), Some(1)));
    assert!(
        e.message
            .contains("`Hips` and `pelvis` both stand for the character's `pelvis`"),
        "{e}"
    );
    let e = parse_joint_centres(p, "[[0, 1, 0]]").unwrap_err();
    assert_eq!((e.line, e.col), (Some(1), Some(1)));
    let e = parse_joint_centres(p, "{\"tail\": [0, 1, 0]}").unwrap_err();
    assert!(e.message.contains("no joint the character has"), "{e}");
    // Names as rigs write them.
    let (got, w) = parse_joint_centres(
        p,
        "{\"mixamorig:Hips\": [0,1,0], \"Spine2\": [0,1.3,0], \"Spine1\": [0,1.2,0], \"RightForeArm\": [-0.4,1.2,0], \"Bip01 L Calf\": [0.1,0.5,0]}",
    )
    .unwrap();
    let mut names: Vec<&str> = got.iter().map(|g| JOINTS[g.0].0).collect();
    names.sort_unstable();
    assert_eq!(names, ["calf_l", "chest", "forearm_r", "pelvis"]);
    assert_eq!(w.len(), 1, "Spine1 has no joint here");
    // Joints that coincide with their parents cannot be bones.
    let dir = tmp("coincide");
    let file = dir.join("j.json");
    std::fs::write(&file, "{\"thigh_l\": [0, 0.1, 0], \"calf_l\": [0, 0.1, 0]}").unwrap();
    let e = fit_body_file(
        &FsSource,
        &FitRequest {
            body: &fixture(),
            skeleton: Some(&file),
            transform: MeshTransform::default(),
        },
    )
    .unwrap_err();
    assert_eq!(e.path, file);
    assert!(e.message.contains("joint `calf_l`"), "{e}");
    assert!(
        e.message.contains("coincides with its parent `thigh_l`"),
        "{e}"
    );
}

/// A BVH whose rest pose puts the character's joints at `p` (metres, scene space) in
/// centimetres, Z up, 2 m to one side, with Mixamo-style names.
fn bvh_of(p: &[Vec3; 17]) -> String {
    let names = [
        "Hips",
        "Spine",
        "Spine2",
        "Neck",
        "Head",
        "LeftArm",
        "LeftForeArm",
        "LeftHand",
        "LeftUpLeg",
        "LeftLeg",
        "LeftFoot",
        "RightArm",
        "RightForeArm",
        "RightHand",
        "RightUpLeg",
        "RightLeg",
        "RightFoot",
    ];
    let to_file = |v: Vec3| Vec3::new(v.x, -v.z, v.y) * 100.0;
    let mut out = String::from("HIERARCHY\n");
    fn write(
        out: &mut String,
        k: usize,
        depth: usize,
        p: &[Vec3; 17],
        names: &[&str; 17],
        to_file: &dyn Fn(Vec3) -> Vec3,
    ) {
        let pad = "  ".repeat(depth);
        let parent = JOINTS[k].1.and_then(fit::joint_index);
        let off = match parent {
            Some(q) => to_file(p[k] - p[q]),
            None => to_file(p[k]) + Vec3::new(200.0, 0.0, 0.0),
        };
        let kind = if parent.is_none() { "ROOT" } else { "JOINT" };
        out.push_str(&format!(
            "{pad}{kind} {}\n{pad}{{\n{pad}  OFFSET {} {} {}\n",
            names[k], off.x, off.y, off.z
        ));
        if parent.is_none() {
            out.push_str(&format!(
                "{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
            ));
        } else {
            out.push_str(&format!(
                "{pad}  CHANNELS 3 Zrotation Xrotation Yrotation\n"
            ));
        }
        let children: Vec<usize> = (0..17)
            .filter(|&c| JOINTS[c].1 == Some(JOINTS[k].0))
            .collect();
        if children.is_empty() {
            out.push_str(&format!(
                "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 0 5\n{pad}  }}\n"
            ));
        }
        for c in children {
            write(out, c, depth + 1, p, names, to_file);
        }
        out.push_str(&format!("{pad}}}\n"));
    }
    write(&mut out, 0, 0, p, &names, &to_file);
    out.push_str("MOTION\nFrames: 1\nFrame Time: 0.0333333\n");
    let zeros = vec!["0"; 6 + 16 * 3];
    out.push_str(&zeros.join(" "));
    out.push('\n');
    out
}

#[test]
fn a_bvh_rest_pose_is_scaled_and_moved_onto_the_body() {
    let a = fit_file(&fixture(), None, MeshTransform::default());
    let dir = tmp("bvh");
    // The mesh's own joints, written as a rig in centimetres, Z up, 2 m away: recovered.
    let file = dir.join("rig.bvh");
    std::fs::write(&file, bvh_of(&a.fit.joints.positions)).unwrap();
    let o = fit_file(&fixture(), Some(&file), MeshTransform::default());
    assert!(o.fit.placed.iter().all(|&x| !x));
    for k in 0..17 {
        let (got, want) = (o.fit.joints.positions[k], a.fit.joints.positions[k]);
        assert!(
            got.distance(want) < 1e-3,
            "{}: {got} vs {want}",
            JOINTS[k].0
        );
    }
    let note = o.skeleton_note.unwrap();
    assert!(
        note.contains("17 of 17 joints from the rest pose of"),
        "{note}"
    );
    assert!(note.contains("(× 0.0100)"), "centimetres: {note}");
    // The user's rig puts the knees 3 cm lower than the cross sections do: the fit keeps
    // that (the similarity spreads a little of it over the other joints).
    let mut p = a.fit.joints.positions;
    for k in [j("calf_l"), j("calf_r")] {
        p[k].y -= 0.03;
    }
    std::fs::write(&file, bvh_of(&p)).unwrap();
    let o = fit_file(&fixture(), Some(&file), MeshTransform::default());
    for k in 0..17 {
        let d = o.fit.joints.positions[k].distance(p[k]);
        assert!(
            d < 0.012,
            "{}: {} vs {} ({d})",
            JOINTS[k].0,
            o.fit.joints.positions[k],
            p[k]
        );
    }
    let drop = a.fit.joints.positions[j("calf_l")].y - o.fit.joints.positions[j("calf_l")].y;
    assert!((0.022..0.032).contains(&drop), "{drop}");
}

#[test]
fn the_written_scene_plays_the_body_without_tearing() {
    let dir = tmp("scene");
    let out = Command::new(DRAPE)
        .args(["fit"])
        .arg(fixture())
        .args(["--out"])
        .arg(&dir)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let joints = json["joints"].as_object().unwrap();
    assert_eq!(joints.len(), 17);
    let knee: Vec<f64> = joints["calf_l"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!((0.40..0.52).contains(&knee[1]), "{knee:?}");
    assert!(json["ellipsoids"].as_array().unwrap().len() > 19);
    assert_eq!(json["placed_from_mesh"].as_array().unwrap().len(), 17);
    let share = json["share_within_1cm"].as_f64().unwrap();
    assert!(share > 0.2 && share <= 1.0);
    for f in ["skeleton.ron", "skin.map.ron", "walk.ron", "scene.ron"] {
        assert!(dir.join(f).is_file(), "{f}");
    }
    // The scene loads with no warning (the skin lies on its skeleton), and an hour's first
    // ten seconds hold: the skin stretches no more than the issue's bound.
    let mut s = scene::load_scene(&FsSource, &dir.join("scene.ron")).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let report = drape::soak::soak(
        &mut s.world,
        "fitted",
        &drape::soak::SoakOptions {
            frames: 600,
            window: 600,
        },
        |_| {},
    );
    let skin = report.mesh("skin").unwrap();
    assert_eq!(skin.nonfinite, 0);
    assert!(skin.max_stretch < 1.35, "{}", skin.max_stretch);
    assert!(skin.max_penetration_m < 0.001, "{}", skin.max_penetration_m);

    // A second run does not overwrite what is there.
    let again = Command::new(DRAPE)
        .arg("fit")
        .arg(fixture())
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(again.status.code(), Some(2));
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains("already exist: expected an empty output folder (or --force"),
        "{err}"
    );
    let forced = Command::new(DRAPE)
        .arg("fit")
        .arg(fixture())
        .arg("--out")
        .arg(&dir)
        .arg("--force")
        .output()
        .unwrap();
    assert!(forced.status.success());
    let text = String::from_utf8_lossy(&forced.stdout);
    assert!(
        text.contains("joints: placed from the mesh's cross sections"),
        "{text}"
    );
    assert!(
        text.contains("of the skin's vertices lie within 1 cm of the ellipsoids"),
        "{text}"
    );
}

#[test]
fn bodies_that_cannot_be_fitted_say_why() {
    let dir = tmp("bad");
    // Arms hanging against the body: no T- or A-pose.
    let a = fit_file(&fixture(), None, MeshTransform::default());
    let f = &a.fit;
    let t = a.transform.translation;
    let down = obj_with(|i, p| {
        let b = f.segment[i] as usize;
        for (k, s) in [(0usize, j("upperarm_l")), (1, j("upperarm_r"))] {
            if (s..=s + 2).contains(&b) {
                let sh = f.joints.positions[s];
                let tip = f.joints.tips.fingers[k];
                let q = Quat::from_rotation_arc((tip - sh).normalize(), -Vec3::Y);
                return sh + q * (p + t - sh) - t;
            }
        }
        p
    });
    let body = dir.join("down.obj");
    std::fs::write(&body, down).unwrap();
    let e = fit_body_file(
        &FsSource,
        &FitRequest {
            body: &body,
            skeleton: None,
            transform: MeshTransform::default(),
        },
    )
    .unwrap_err();
    assert!(e.message.contains("hand reaches only"), "{e}");
    assert!(
        e.message
            .contains("expected the arms away from the body in a T- or A-pose"),
        "{e}"
    );
    // A tiny mesh, and a file that is not an OBJ.
    let tiny = dir.join("tiny.obj");
    std::fs::write(&tiny, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let e = fit_body_file(
        &FsSource,
        &FitRequest {
            body: &tiny,
            skeleton: None,
            transform: MeshTransform::default(),
        },
    )
    .unwrap_err();
    assert!(
        e.message
            .contains("the mesh has 3 vertices and 1 triangles"),
        "{e}"
    );
    let e = fit_body_file(
        &FsSource,
        &FitRequest {
            body: Path::new("body.fbx"),
            skeleton: None,
            transform: MeshTransform::default(),
        },
    )
    .unwrap_err();
    assert!(
        e.message.contains(
            "`.fbx` bodies are not read: expected an OBJ (.obj) or glTF (.gltf, .glb) body mesh"
        ),
        "{e}"
    );
    // A missing file is named.
    let out = Command::new(DRAPE)
        .args(["fit", "no/such/body.obj", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such/body.obj"));
}

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for c in bytes.chunks(3) {
        let b = [c[0], *c.get(1).unwrap_or(&0), *c.get(2).unwrap_or(&0)];
        let n = (b[0] as u32) << 16 | (b[1] as u32) << 8 | b[2] as u32;
        for k in 0..4 {
            if k <= c.len() {
                out.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

/// The fixture body as Blender exports a rigged character: an `Armature` node turned from
/// Z up and scaled from centimetres, the mesh in its space skinned to Mixamo-named joints
/// at `joints` (metres, the OBJ's coordinates), each vertex fully on its nearest joint, and
/// one animation that raises the left arm.
fn rigged_gltf(joints: &[Vec3; 17]) -> String {
    let text = std::fs::read_to_string(fixture()).unwrap();
    let m = scene::obj::parse_obj(&fixture(), &text).unwrap();
    let to_file = |v: Vec3| Vec3::new(v.x, -v.z, v.y) * 100.0;
    let names = MIXAMO;
    let mut bin: Vec<u8> = Vec::new();
    let mut views = Vec::new();
    let mut push = |bin: &mut Vec<u8>, bytes: Vec<u8>| -> usize {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        views.push(format!(
            "{{\"buffer\":0,\"byteOffset\":{},\"byteLength\":{}}}",
            bin.len(),
            bytes.len()
        ));
        bin.extend(bytes);
        views.len() - 1
    };
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let pos: Vec<f32> = m
        .positions
        .iter()
        .flat_map(|p| to_file(*p).to_array())
        .collect();
    let (lo, hi) = m
        .positions
        .iter()
        .fold((Vec3::splat(1e9), Vec3::splat(-1e9)), |(l, h), p| {
            (l.min(to_file(*p)), h.max(to_file(*p)))
        });
    let vp = push(&mut bin, f32s(&pos));
    let idx: Vec<u8> = m
        .triangles
        .iter()
        .flat_map(|t| t.iter().flat_map(|i| i.to_le_bytes()))
        .collect();
    let vi = push(&mut bin, idx);
    let nearest: Vec<u8> = m
        .positions
        .iter()
        .flat_map(|p| {
            let j = (0..17)
                .min_by(|&a, &b| p.distance(joints[a]).total_cmp(&p.distance(joints[b])))
                .unwrap();
            [j as u16, 0, 0, 0]
                .into_iter()
                .flat_map(|x| x.to_le_bytes())
        })
        .collect();
    let vj = push(&mut bin, nearest);
    let weights: Vec<f32> = m
        .positions
        .iter()
        .flat_map(|_| [1.0f32, 0.0, 0.0, 0.0])
        .collect();
    let vw = push(&mut bin, f32s(&weights));
    // Inverse bind matrices: each joint's placement in the armature's space, inverted.
    let ibm: Vec<f32> = (0..17)
        .flat_map(|k| {
            glam::Mat4::from_translation(to_file(joints[k]))
                .inverse()
                .to_cols_array()
        })
        .collect();
    let vb = push(&mut bin, f32s(&ibm));
    let times = push(&mut bin, f32s(&[0.0, 1.0]));
    let q = glam::Quat::from_rotation_y(0.5);
    let keys = push(&mut bin, f32s(&[0.0, 0.0, 0.0, 1.0, q.x, q.y, q.z, q.w]));
    let accessors = [
        format!("{{\"bufferView\":{vp},\"componentType\":5126,\"count\":{},\"type\":\"VEC3\",\"min\":[{},{},{}],\"max\":[{},{},{}]}}", m.positions.len(), lo.x, lo.y, lo.z, hi.x, hi.y, hi.z),
        format!("{{\"bufferView\":{vi},\"componentType\":5125,\"count\":{},\"type\":\"SCALAR\"}}", m.triangles.len() * 3),
        format!("{{\"bufferView\":{vj},\"componentType\":5123,\"count\":{},\"type\":\"VEC4\"}}", m.positions.len()),
        format!("{{\"bufferView\":{vw},\"componentType\":5126,\"count\":{},\"type\":\"VEC4\"}}", m.positions.len()),
        format!("{{\"bufferView\":{vb},\"componentType\":5126,\"count\":17,\"type\":\"MAT4\"}}"),
        format!("{{\"bufferView\":{times},\"componentType\":5126,\"count\":2,\"type\":\"SCALAR\",\"min\":[0],\"max\":[1]}}"),
        format!("{{\"bufferView\":{keys},\"componentType\":5126,\"count\":2,\"type\":\"VEC4\"}}"),
    ];
    // Nodes: 0 Armature, 1 the mesh, 2.. the joints in `JOINTS` order.
    let mut nodes = Vec::new();
    let r = glam::Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2);
    nodes.push(format!(
        "{{\"name\":\"Armature\",\"rotation\":[{},{},{},{}],\"scale\":[0.01,0.01,0.01],\"children\":[1,2]}}",
        r.x, r.y, r.z, r.w
    ));
    nodes.push("{\"name\":\"Body\",\"mesh\":0,\"skin\":0}".to_string());
    for k in 0..17 {
        let parent = JOINTS[k].1.and_then(fit::joint_index);
        let t = to_file(joints[k] - parent.map_or(Vec3::ZERO, |p| joints[p]));
        let children: Vec<String> = (0..17)
            .filter(|&c| JOINTS[c].1 == Some(JOINTS[k].0))
            .map(|c| (c + 2).to_string())
            .collect();
        let kids = if children.is_empty() {
            String::new()
        } else {
            format!(",\"children\":[{}]", children.join(","))
        };
        nodes.push(format!(
            "{{\"name\":\"{}\",\"translation\":[{},{},{}]{kids}}}",
            names[k], t.x, t.y, t.z
        ));
    }
    let joint_list: Vec<String> = (0..17).map(|k| (k + 2).to_string()).collect();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    format!(
        "{{\"asset\":{{\"version\":\"2.0\",\"generator\":\"test (Blender-style)\"}},\"scene\":0,\"scenes\":[{{\"nodes\":[0]}}],\
\"nodes\":[{}],\"meshes\":[{{\"name\":\"Body\",\"primitives\":[{{\"attributes\":{{\"POSITION\":0,\"JOINTS_0\":2,\"WEIGHTS_0\":3}},\"indices\":1}}]}}],\
\"skins\":[{{\"joints\":[{}],\"inverseBindMatrices\":4}}],\
\"animations\":[{{\"name\":\"Wave\",\"samplers\":[{{\"input\":5,\"output\":6}}],\"channels\":[{{\"sampler\":0,\"target\":{{\"node\":7,\"path\":\"rotation\"}}}}]}}],\
\"buffers\":[{{\"byteLength\":{},\"uri\":\"data:application/octet-stream;base64,{}\"}}],\"bufferViews\":[{}],\"accessors\":[{}]}}",
        nodes.join(","),
        joint_list.join(","),
        bin.len(),
        base64(&bin),
        views.join(","),
        accessors.join(",")
    )
}

#[test]
fn a_rigged_gltf_body_brings_its_mesh_joints_and_animation() {
    let a = fit_file(&fixture(), None, MeshTransform::default());
    let t = a.transform.translation;
    // The user's rig: joints where the cross sections put them, the knees 2 cm higher.
    let mut joints = a.fit.joints.positions.map(|p| p - t);
    for k in [j("calf_l"), j("calf_r")] {
        joints[k].y += 0.02;
    }
    let dir = tmp("gltf");
    let body = dir.join("rigged.gltf");
    std::fs::write(&body, rigged_gltf(&joints)).unwrap();
    let o = fit_file(&body, None, MeshTransform::default());
    // The mesh comes out in metres, Y up, where the OBJ has it, and the skin's joints are
    // used as given (Mixamo names found by role).
    let mesh = o.converted.as_ref().unwrap();
    let text = std::fs::read_to_string(fixture()).unwrap();
    let obj = scene::obj::parse_obj(&fixture(), &text).unwrap();
    assert_eq!(mesh.positions.len(), obj.positions.len());
    assert_eq!(mesh.triangles, obj.triangles);
    for (p, q) in mesh.positions.iter().zip(&obj.positions) {
        assert!(p.distance(*q) < 1e-5, "{p} vs {q}");
    }
    assert!(o.fit.placed.iter().all(|&p| !p));
    assert!((o.transform.translation - t).length() < 1e-5);
    for k in 0..17 {
        assert!(
            o.fit.joints.positions[k].distance(joints[k] + t) < 1e-4,
            "{}",
            JOINTS[k].0
        );
    }
    assert_eq!(o.animations, 1);
    assert!(o
        .skeleton_note
        .unwrap()
        .starts_with("17 of 17 joints from the skin of"));

    // The command line writes a scene whose skin is the file itself, playing the file's own
    // animation.
    let out = dir.join("out");
    let r = Command::new(DRAPE)
        .arg("fit")
        .arg(&body)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(!out.join("body.obj").exists());
    let scene_text = std::fs::read_to_string(out.join("scene.ron")).unwrap();
    assert!(
        scene_text.contains("obj: \"../rigged.gltf\""),
        "{scene_text}"
    );
    assert!(
        scene_text.contains("clip: \"../rigged.gltf\""),
        "{scene_text}"
    );
    let mut s = scene::load_scene(&FsSource, &out.join("scene.ron")).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    let m = s.motion.as_ref().unwrap();
    assert!(m.mapped.len() >= 16, "{:?}", m.mapped);
    // The skin is carried by the file's weights: each vertex wholly by the joint the file
    // gives it (the nearest joint centre), found by its Mixamo name's role.
    let skin = &s.world.meshes[0];
    assert_eq!(skin.len(), obj.positions.len());
    let sk = &s.world.body.skeleton;
    for (i, p) in obj.positions.iter().enumerate() {
        let near = (0..17)
            .min_by(|&a, &b| p.distance(joints[a]).total_cmp(&p.distance(joints[b])))
            .unwrap();
        let want = sk.find(JOINTS[near].0).unwrap();
        assert_eq!(
            (skin.bones[i][0], skin.bone_weight[i][0]),
            (want, 1.0),
            "vertex {i}"
        );
    }
    // `weights: Derived` gives Drape's own, blended across the joints.
    let derived = scene_text.replacen(
        "obj: \"../rigged.gltf\",",
        "obj: \"../rigged.gltf\", weights: Derived,",
        1,
    );
    assert_ne!(derived, scene_text);
    std::fs::write(out.join("derived.ron"), derived).unwrap();
    let d = scene::load_scene(&FsSource, &out.join("derived.ron")).unwrap();
    let dskin = &d.world.meshes[0];
    assert_eq!(dskin.rest, skin.rest);
    assert!(dskin.bone_weight.iter().any(|w| w[0] < 0.9));
    for _ in 0..120 {
        s.world.step();
    }
    assert!(s.world.meshes[0].pos.iter().all(|p| p.is_finite()));
}

#[test]
fn a_gltf_mesh_split_at_seams_is_joined_with_its_uvs_kept_per_corner() {
    // Two quads side by side, as two primitives (two materials), each with its own copy
    // of the shared edge and its own UV island: what Blender writes for a seam.
    let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
    let quad = |x0: f32| {
        [
            x0,
            0.0,
            0.0,
            x0 + 1.0,
            0.0,
            0.0,
            x0 + 1.0,
            1.0,
            0.0,
            x0,
            1.0,
            0.0,
        ]
    };
    let mut bin = f32s(&quad(0.0));
    bin.extend(f32s(&quad(1.0)));
    bin.extend(f32s(&[0.0, 0.0, 0.5, 0.0, 0.5, 1.0, 0.0, 1.0]));
    bin.extend(f32s(&[0.6, 0.0, 1.0, 0.0, 1.0, 1.0, 0.6, 1.0]));
    bin.extend([0u16, 1, 2, 0, 2, 3].iter().flat_map(|i| i.to_le_bytes()));
    let text = format!(
        r#"{{"asset": {{"version": "2.0"}},
"nodes": [{{"name": "Sheet", "mesh": 0}}],
"meshes": [{{"primitives": [
  {{"attributes": {{"POSITION": 0, "TEXCOORD_0": 2}}, "indices": 4}},
  {{"attributes": {{"POSITION": 1, "TEXCOORD_0": 3}}, "indices": 4}}]}}],
"buffers": [{{"byteLength": {}, "uri": "data:application/octet-stream;base64,{}"}}],
"bufferViews": [
  {{"buffer": 0, "byteOffset": 0, "byteLength": 48}},
  {{"buffer": 0, "byteOffset": 48, "byteLength": 48}},
  {{"buffer": 0, "byteOffset": 96, "byteLength": 32}},
  {{"buffer": 0, "byteOffset": 128, "byteLength": 32}},
  {{"buffer": 0, "byteOffset": 160, "byteLength": 12}}],
"accessors": [
  {{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}},
  {{"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3", "min": [1, 0, 0], "max": [2, 1, 0]}},
  {{"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"}},
  {{"bufferView": 3, "componentType": 5126, "count": 4, "type": "VEC2"}},
  {{"bufferView": 4, "componentType": 5123, "count": 6, "type": "SCALAR"}}]}}"#,
        bin.len(),
        base64(&bin)
    );
    let path = tmp("seams").join("sheet.gltf");
    let g = scene::gltf_motion::load_gltf_body(&FsSource, &path, text.as_bytes()).unwrap();
    let m = &g.mesh;
    assert_eq!(m.positions.len(), 6, "{:?}", m.positions);
    assert_eq!(
        m.triangles,
        vec![[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]]
    );
    assert_eq!(m.positions[4], Vec3::new(2.0, 0.0, 0.0));
    // The seam keeps both islands' UVs, per corner, with v turned up as OBJ has it.
    let uv = |u: f32, v: f32| glam::Vec2::new(u, 1.0 - v);
    assert_eq!(m.corner_uvs.len(), 4);
    assert_eq!(m.corner_uvs[0], [uv(0.0, 0.0), uv(0.5, 0.0), uv(0.5, 1.0)]);
    assert_eq!(m.corner_uvs[2], [uv(0.6, 0.0), uv(1.0, 0.0), uv(1.0, 1.0)]);
    assert_eq!(m.uvs.len(), 6);
    assert!(g.weights.is_empty(), "no skin, no weights");
}

#[test]
fn broken_gltf_bodies_are_refused_where_they_break() {
    let dir = tmp("badgltf");
    let good = rigged_gltf(
        &fit_file(&fixture(), None, MeshTransform::default())
            .fit
            .joints
            .positions,
    );
    for (from, to, want) in [
        (
            "\"indices\":1",
            "\"indices\":9",
            "accessor 9 does not exist",
        ),
        (
            "\"mesh\":0,\"skin\":0",
            "\"mesh\":3,\"skin\":0",
            "node 1 names mesh 3, but the file has 1 meshes",
        ),
        (
            "\"mesh\":0,\"skin\":0",
            "\"mesh\":0,\"skin\":4",
            "node 1 names skin 4, but the file has 1 skins",
        ),
        ("\"POSITION\":0,", "", "has no POSITION"),
    ] {
        assert!(good.contains(from), "{from}");
        let body = dir.join("b.gltf");
        let text = good.replacen(from, to, 1);
        std::fs::write(&body, &text).unwrap();
        let e = fit_body_file(
            &FsSource,
            &FitRequest {
                body: &body,
                skeleton: None,
                transform: MeshTransform::default(),
            },
        )
        .unwrap_err();
        assert_eq!(e.path, body);
        assert!(e.message.contains(want), "{want}: {e}");
        assert_eq!(e.line, Some(1), "{e}");
        assert!(e.col.is_some(), "{e}");
    }
}

/// Tights cut from the body itself: its vertices between the ankles and the waist, away from
/// the arms, 6 mm out along their normals, with the triangles among them.
fn tights_obj() -> String {
    let text = std::fs::read_to_string(fixture()).unwrap();
    let m = scene::obj::parse_obj(&fixture(), &text).unwrap();
    let pos: Vec<glam::Vec3A> = m.positions.iter().map(|p| (*p).into()).collect();
    let mut nrm = vec![glam::Vec3A::Y; pos.len()];
    drape::geometry::compute_normals(&pos, &m.triangles, &mut nrm);
    let (floor, top) = m
        .positions
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), p| {
            (l.min(p.y), h.max(p.y))
        });
    let h = top - floor;
    let keep_v: Vec<bool> = m
        .positions
        .iter()
        .map(|p| (floor + 0.08 * h..=floor + 0.6 * h).contains(&p.y) && p.x.abs() < 0.22)
        .collect();
    let tris: Vec<[u32; 3]> = m
        .triangles
        .iter()
        .copied()
        .filter(|t| t.iter().all(|&i| keep_v[i as usize]))
        .collect();
    let mut index = vec![u32::MAX; pos.len()];
    let mut out = String::from("# tights\n");
    let mut n = 0;
    for t in &tris {
        for &i in t {
            if index[i as usize] == u32::MAX {
                index[i as usize] = n;
                n += 1;
                let p = Vec3::from(pos[i as usize] + nrm[i as usize] * 0.006);
                out += &format!("v {} {} {}\n", p.x, p.y, p.z);
            }
        }
    }
    for t in &tris {
        out += &format!(
            "f {} {} {}\n",
            index[t[0] as usize] + 1,
            index[t[1] as usize] + 1,
            index[t[2] as usize] + 1
        );
    }
    out
}

const TIGHTS: &str = "MeshDesc(name: \"tights\", kind: Garment, obj: \"tights.obj\", behaviour: Free, preset: Some(Pants), \
    params: MeshParams(particle_mass: 0.05, stiffness: 10.0, damping: 0.25, distance_stiffness: 20.0, distance_damping: 0.45, hold: 2.0, collision_offset: 0.01, layer_gap: 0.004, max_stretch: Some(1.08)), \
    material: MaterialDesc(color: (0.06, 0.09, 0.2), double_sided: true, roughness: 0.85), ";

const SKIRT: &str = "MeshDesc(name: \"skirt\", kind: Garment, obj: \"skirt.obj\", behaviour: Free, preset: Some(Skirt), \
    params: MeshParams(particle_mass: 0.01, stiffness: 16.0, damping: 0.1, distance_stiffness: 8.0, distance_damping: 0.15, follow: 0.9, attract: 0.3, hold: 3.0, drag: 2.0, collision_offset: 0.006, layer_gap: 0.012, max_stretch: Some(1.06), projection: Some(All)), \
    material: MaterialDesc(color: (0.75, 0.12, 0.18), double_sided: true, roughness: 0.8), ";

/// `drape fit` of the real body into a fresh folder, the garments' OBJs written beside its
/// scene, and the scene with `garments` (each a `MeshDesc(` opening, its fields, and no
/// transform: it is given the body's, as the garments are in the body file's coordinates)
/// added after the skin; loaded, with no warning.
fn dressed(tag: &str, objs: &[(&str, String)], garments: &[&str]) -> scene::LoadedScene {
    let dir = tmp(tag);
    let out = Command::new(DRAPE)
        .arg("fit")
        .arg(fixture())
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success());
    for (name, text) in objs {
        std::fs::write(dir.join(name), text).unwrap();
    }
    let text = std::fs::read_to_string(dir.join("scene.ron")).unwrap();
    let transform = text[text.find("transform: Some(").unwrap()..]
        .lines()
        .next()
        .unwrap()
        .to_string();
    let end = text.find("        ],\n    ),\n    motion:").unwrap();
    let meshes: String = garments
        .iter()
        .map(|g| format!("            {g}{transform}\n            ),\n"))
        .collect();
    let scene_text = format!("{}{meshes}{}", &text[..end], &text[end..]);
    std::fs::write(dir.join("dressed.ron"), &scene_text).unwrap();
    let s = scene::load_scene(&FsSource, &dir.join("dressed.ron")).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    s
}

/// Soaks `frames` and checks every named mesh against its stretch bound, with no
/// penetration past 1 mm, none behind a layer past 2 mm, and nothing non-finite.
fn soak_within(s: &mut scene::LoadedScene, frames: u64, bounds: &[(&str, f64)]) {
    let report = drape::soak::soak(
        &mut s.world,
        "dressed",
        &drape::soak::SoakOptions {
            frames,
            window: 600,
        },
        |_| {},
    );
    for &(name, bound) in bounds {
        let m = report.mesh(name).unwrap();
        assert_eq!(m.nonfinite, 0, "{name}");
        assert!(m.max_stretch <= bound, "{name}: stretch {}", m.max_stretch);
        assert!(
            m.max_penetration_m <= 0.001,
            "{name}: {}",
            m.max_penetration_m
        );
        assert!(
            m.max_layer_penetration_m <= 0.002,
            "{name}: layer {}",
            m.max_layer_penetration_m
        );
    }
}

#[test]
fn tights_on_the_fitted_body_hold_for_a_minute() {
    // The issue's case: a real body in its own tights. With the fitted ellipsoids the skin
    // neither tears nor shows through.
    let mut s = dressed("tights", &[("tights.obj", tights_obj())], &[TIGHTS]);
    let t = s.world.meshes.iter().find(|m| m.name == "tights").unwrap();
    assert!(t.len() > 200);
    assert!(t
        .requested
        .iter()
        .all(|&b| b == drape::sim::Behaviour::Sticky));
    soak_within(&mut s, 3600, &[("skin", 1.2), ("tights", 1.2)]);
}

/// A skirt with its own topology (16 rings of 48) round the body from the waist to above the
/// knees: each vertex 15 mm outside the body's widest point in its direction at its height
/// (or, below the crotch, at least as far out as the ring above), in the body file's
/// coordinates.
fn skirt_obj() -> String {
    let text = std::fs::read_to_string(fixture()).unwrap();
    let m = scene::obj::parse_obj(&fixture(), &text).unwrap();
    let (floor, top) = m
        .positions
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), p| {
            (l.min(p.y), h.max(p.y))
        });
    let h = top - floor;
    let (rings, segs) = (16usize, 48usize);
    let centre_z = {
        let band: Vec<f32> = m
            .positions
            .iter()
            .filter(|p| (p.y - (floor + 0.58 * h)).abs() < 0.03 && p.x.abs() < 0.2)
            .map(|p| p.z)
            .collect();
        band.iter().sum::<f32>() / band.len() as f32
    };
    let mut out = String::from("# a skirt made round the body\n");
    let mut last = vec![0.0f32; segs];
    for r in 0..rings {
        let y = floor + h * (0.6 - 0.3 * r as f32 / (rings - 1) as f32);
        for s in 0..segs {
            let a = s as f32 / segs as f32 * std::f32::consts::TAU;
            let dir = glam::Vec2::new(a.cos(), a.sin());
            let body = m
                .positions
                .iter()
                .filter(|p| (p.y - y).abs() < 0.03 && p.x.abs() < 0.25)
                .map(|p| glam::Vec2::new(p.x, p.z - centre_z))
                .filter(|q| q.length() > 1e-3 && q.normalize().dot(dir) > 0.97)
                .map(|q| q.length())
                .fold(0.0f32, f32::max);
            let radius = (body + 0.015).max(last[s]);
            last[s] = radius;
            out += &format!("v {} {} {}\n", dir.x * radius, y, centre_z + dir.y * radius);
        }
    }
    for r in 0..rings - 1 {
        for s in 0..segs {
            let (a, b) = (r * segs + s + 1, r * segs + (s + 1) % segs + 1);
            let (c, d) = (a + segs, b + segs);
            out += &format!("f {a} {c} {d}\nf {a} {d} {b}\n");
        }
    }
    out
}

#[test]
fn the_fitted_body_in_tights_and_a_skirt_walks_ten_minutes() {
    let mut s = dressed(
        "dressed",
        &[("tights.obj", tights_obj()), ("skirt.obj", skirt_obj())],
        &[TIGHTS, SKIRT],
    );
    soak_within(
        &mut s,
        36_000,
        &[("skin", 1.35), ("tights", 1.2), ("skirt", 1.2)],
    );
}

#[test]
fn a_body_facing_away_is_warned_and_turned_by_its_yaw() {
    let a = fit_file(&fixture(), None, MeshTransform::default());
    assert!(a.warnings.is_empty(), "{:?}", a.warnings);
    let dir = tmp("away");
    let body = dir.join("away.obj");
    std::fs::write(&body, obj_with(|_, p| Vec3::new(-p.x, p.y, -p.z))).unwrap();
    let o = fit_file(&body, None, MeshTransform::default());
    assert_eq!(o.warnings.len(), 1);
    let w = &o.warnings[0];
    assert_eq!(w.path, body);
    assert!(w.message.contains("the body seems to face -Z"), "{w}");
    assert!(w.message.contains("--yaw 180"), "{w}");
    let turned = fit_file(
        &body,
        None,
        MeshTransform {
            rotation_deg: Vec3::new(0.0, 180.0, 0.0),
            ..Default::default()
        },
    );
    assert!(turned.warnings.is_empty(), "{:?}", turned.warnings);
    for k in 0..17 {
        let (p, q) = (a.fit.joints.positions[k], turned.fit.joints.positions[k]);
        assert!(p.distance(q) < 2e-3, "{}: {p} vs {q}", JOINTS[k].0);
    }
}
