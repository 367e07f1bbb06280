#![allow(clippy::unwrap_used)]
//! Crowds: members that start at the same clip time share a simulation, a member's start
//! in the clip is its simulation's pose, and a bad crowd is refused at its line.

use std::path::Path;

use drape::scene::{self, FsSource, MemorySource};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn the_shipped_crowd_is_100_members_in_25_simulations() {
    let s = scene::load_scene(&FsSource, &root().join("assets/scenes/crowd.ron")).unwrap();
    let w = &s.world;
    assert_eq!(s.file.crowd.len(), 100);
    assert_eq!(w.crowd.len(), 24);
    let members: usize =
        w.placements.len() + w.crowd.iter().map(|c| c.placements.len()).sum::<usize>();
    assert_eq!(members, 100);
    // Four members to a starting time, every starting time its own simulation.
    let mut offsets: Vec<f64> = std::iter::once(w.clip_offset)
        .chain(w.crowd.iter().map(|c| c.clip_offset))
        .collect();
    assert!(std::iter::once(w)
        .chain(&w.crowd)
        .all(|c| c.placements.len() == 4));
    offsets.sort_by(f64::total_cmp);
    offsets.dedup();
    assert_eq!(offsets.len(), 25);
    // The first member is the world itself, placed where the file puts it.
    let first = &s.file.crowd[0];
    let p = w.placements[0].translation;
    assert!((glam::Vec3::from(p) - first.position).length() < 1e-6);
    assert!((w.clip_offset - f64::from(first.time_offset)).abs() < 1e-9);
}

/// The default scene with a crowd of two: `b` starting `offset` seconds into the clip.
fn pair(offset: f32) -> scene::LoadedScene {
    let text = std::fs::read_to_string(root().join("assets/scenes/default.ron")).unwrap();
    let text = text.trim_end().trim_end_matches(')').to_string()
        + &format!(
            "    crowd: [\n        CrowdMember(position: Vec3(0.0, 0.0, 0.0)),\n        CrowdMember(position: Vec3(3.0, 0.0, 0.0), heading: 90.0, time_offset: {offset:?}),\n    ],\n)\n"
        );
    let mut src = MemorySource::new();
    src.insert("assets/scenes/pair.ron", text);
    for f in [
        "assets/characters/default/skeleton.ron",
        "assets/characters/default/skin.obj",
        "assets/characters/default/pants.obj",
        "assets/characters/default/blouse.obj",
        "assets/characters/default/blouse.map.ron",
        "assets/motions/walk.ron",
    ] {
        src.insert(f, std::fs::read(root().join(f)).unwrap());
    }
    scene::load_scene(&src, Path::new("assets/scenes/pair.ron")).unwrap()
}

#[test]
fn a_member_starting_later_in_the_clip_takes_the_pose_the_first_takes_then() {
    // Half a second in: after 30 frames the second member stands as the first does after 60.
    let mut s = pair(0.5);
    let w = &mut s.world;
    assert_eq!(w.crowd.len(), 1);
    assert_eq!(w.crowd[0].clip_offset, 0.5);
    let heading = w.crowd[0].placements[0].matrix3;
    let turned = glam::Mat3A::from_rotation_y(90f32.to_radians());
    assert!((heading.x_axis - turned.x_axis).length() < 1e-6);
    for _ in 0..30 {
        w.step();
    }
    let later: Vec<glam::Quat> = w.crowd[0]
        .joint_world()
        .iter()
        .map(|m| glam::Quat::from_mat3a(&m.matrix3))
        .collect();
    let later_root: glam::Vec3A =
        w.crowd[0].root_position() + glam::Vec3A::from(w.crowd[0].origin.as_vec3());
    for _ in 0..30 {
        w.step();
    }
    let first: Vec<glam::Quat> = w
        .joint_world()
        .iter()
        .map(|m| glam::Quat::from_mat3a(&m.matrix3))
        .collect();
    let first_root: glam::Vec3A = w.root_position() + glam::Vec3A::from(w.origin.as_vec3());
    for (j, (a, b)) in later.iter().zip(&first).enumerate() {
        assert!(a.angle_between(*b) < 1e-3, "joint {j}: {a} against {b}");
    }
    assert!(
        (later_root - first_root).length() < 1e-3,
        "root {later_root} against {first_root}"
    );
    // Both simulations moved: the second's garments are as finite as the first's.
    assert!(w.crowd[0]
        .meshes
        .iter()
        .all(|m| m.pos.iter().all(|p| p.is_finite())));
}

#[test]
fn a_crowd_with_a_face_or_a_bad_member_is_refused_at_its_line() {
    let text = std::fs::read_to_string(root().join("assets/scenes/complete.ron")).unwrap();
    let body = text.trim_end().trim_end_matches(')').to_string();
    let crowd_line = body.lines().count() + 1;
    let with = |crowd: &str| {
        let dir = std::env::temp_dir().join(format!("drape-crowd-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let scenes = root().join("assets/scenes");
        let t = format!("{body}    crowd: [\n{crowd}\n    ],\n)\n")
            .replace("\"../", &format!("\"{}/../", scenes.display()));
        std::fs::write(dir.join("c.ron"), t).unwrap();
        scene::load_scene(&FsSource, &dir.join("c.ron"))
            .err()
            .unwrap()
    };
    let e = with("        CrowdMember(position: Vec3(0.0, 0.0, 0.0)),");
    assert_eq!((e.line, e.col), (Some(crowd_line), Some(5)), "{e}");
    assert!(e.message.contains("a crowd with a `face`"), "{e}");
    // Range errors come from the parser, at the value.
    let e = with("        CrowdMember(position: Vec3(0.0, 0.0, 0.0), heading: 400.0),");
    assert_eq!(e.line, Some(crowd_line + 1), "{e}");
    assert!(e.message.contains("an angle in degrees"), "{e}");
}

#[test]
fn a_crowd_of_more_simulations_than_allowed_is_refused_before_any_is_made() {
    let text = std::fs::read_to_string(root().join("assets/scenes/default.ron")).unwrap();
    let body = text.trim_end().trim_end_matches(')').to_string();
    let members: String = (0..257)
        .map(|k| {
            format!(
                "        CrowdMember(position: Vec3({k}.0, 0.0, 0.0), time_offset: {}.5),\n",
                k
            )
        })
        .collect();
    let dir = std::env::temp_dir().join(format!("drape-crowd-many-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenes = root().join("assets/scenes");
    let t = format!("{body}    crowd: [\n{members}    ],\n)\n")
        .replace("\"../", &format!("\"{}/../", scenes.display()));
    std::fs::write(dir.join("many.ron"), t).unwrap();
    let e = scene::load_scene(&FsSource, &dir.join("many.ron"))
        .err()
        .unwrap();
    assert_eq!(e.line, Some(body.lines().count() + 1), "{e}");
    assert!(
        e.message
            .contains("257 different `time_offset`s: expected at most 256"),
        "{e}"
    );
}
