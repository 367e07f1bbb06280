#![allow(clippy::unwrap_used)]
//! Crowds: members that start at the same clip time with the same motion share a
//! simulation, a member's start in the clip and its own motion are its simulation's pose, a
//! soak reports the worst of every simulation, and a bad crowd is refused at its line.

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
    crowd_of(&format!(
        "        CrowdMember(position: Vec3(0.0, 0.0, 0.0)),\n        CrowdMember(position: Vec3(3.0, 0.0, 0.0), heading: 90.0, time_offset: {offset:?}),\n"
    ))
    .unwrap()
}

/// The default scene with the crowd `members` (RON lines), and the text of its scene file.
fn crowd_text(members: &str) -> String {
    let text = std::fs::read_to_string(root().join("assets/scenes/default.ron")).unwrap();
    text.trim_end().trim_end_matches(')').to_string()
        + &format!("    crowd: [\n{members}    ],\n)\n")
}

/// The files of the default character, which every scene here reads.
const CHARACTER: [&str; 5] = [
    "assets/characters/default/skeleton.ron",
    "assets/characters/default/skin.obj",
    "assets/characters/default/pants.obj",
    "assets/characters/default/blouse.obj",
    "assets/characters/default/blouse.map.ron",
];

/// The default scene with the crowd `members`, loaded from memory with every clip shipped.
fn crowd_of(members: &str) -> Result<scene::LoadedScene, scene::LoadError> {
    let mut src = MemorySource::new();
    src.insert("assets/scenes/pair.ron", crowd_text(members));
    for f in CHARACTER.iter().chain(&[
        "assets/motions/walk.ron",
        "assets/motions/idle.ron",
        "assets/motions/squat.ron",
    ]) {
        src.insert(*f, std::fs::read(root().join(f)).unwrap());
    }
    scene::load_scene(&src, Path::new("assets/scenes/pair.ron"))
}

/// The default scene playing `clip` (a shipped clip's file name) alone.
fn alone(clip: &str) -> scene::LoadedScene {
    let text = std::fs::read_to_string(root().join("assets/scenes/default.ron"))
        .unwrap()
        .replace("../motions/walk.ron", &format!("../motions/{clip}"));
    let mut src = MemorySource::new();
    src.insert("assets/scenes/alone.ron", text);
    for f in CHARACTER {
        src.insert(f, std::fs::read(root().join(f)).unwrap());
    }
    src.insert(
        format!("assets/motions/{clip}"),
        std::fs::read(root().join("assets/motions").join(clip)).unwrap(),
    );
    scene::load_scene(&src, Path::new("assets/scenes/alone.ron")).unwrap()
}

/// The angle between two rotations, radians; robust near zero, where `acos` is not.
fn turn(a: glam::Quat, b: glam::Quat) -> f32 {
    2.0 * (a.conjugate() * b).xyz().length().min(1.0).asin()
}

fn rotations(w: &drape::sim::World) -> Vec<glam::Quat> {
    w.joint_world()
        .iter()
        .map(|m| glam::Quat::from_mat3a(&m.matrix3))
        .collect()
}

#[test]
fn a_member_with_its_own_motion_plays_it_in_a_simulation_of_its_own() {
    // Five members: two walking (one naming the scene's own walk), two squatting at the same
    // start, one squatting half a second later at three-quarter speed.
    let mut s = crowd_of(concat!(
        "        CrowdMember(position: Vec3(0.0, 0.0, 0.0)),\n",
        "        CrowdMember(position: Vec3(2.0, 0.0, 0.0), motion: Some(MotionDesc(clip: \"../motions/walk.ron\", speed: 1.0))),\n",
        "        CrowdMember(position: Vec3(4.0, 0.0, 0.0), motion: Some(MotionDesc(clip: \"../motions/squat.ron\"))),\n",
        "        CrowdMember(position: Vec3(6.0, 0.0, 0.0), heading: 45.0, motion: Some(MotionDesc(clip: \"../motions/squat.ron\"))),\n",
        "        CrowdMember(position: Vec3(8.0, 0.0, 0.0), time_offset: 0.5, motion: Some(MotionDesc(clip: \"../motions/squat.ron\", speed: 0.75))),\n",
    ))
    .unwrap();
    let w = &mut s.world;
    assert_eq!(w.crowd.len(), 2, "walk, squat, late slow squat");
    assert_eq!(w.placements.len(), 2);
    assert_eq!(w.crowd[0].placements.len(), 2);
    assert_eq!(w.crowd[1].placements.len(), 1);
    assert_eq!((w.crowd[1].clip_offset, w.crowd[1].clip_speed), (0.5, 0.75));
    let squat = alone("squat.ron");
    assert_eq!(w.crowd[0].clip.frames(), squat.world.clip.frames());
    assert_ne!(w.clip.frames(), squat.world.clip.frames());
    // The squatting simulation poses and moves as the squat played alone.
    let mut squat = squat.world;
    for _ in 0..45 {
        w.step();
        squat.step();
    }
    for (j, (a, b)) in rotations(&w.crowd[0])
        .iter()
        .zip(&rotations(&squat))
        .enumerate()
    {
        assert!(turn(*a, *b) < 1e-5, "joint {j}: {a} against {b}");
    }
    for (m, o) in w.crowd[0].meshes.iter().zip(&squat.meshes) {
        let worst = m
            .pos
            .iter()
            .zip(&o.pos)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-4, "{}: {worst} m from the squat alone", m.name);
    }
    // The late one is in the squat's time: 45 frames at 0.75 from 0.5 s is 1.0625 s.
    let mut probe = alone("squat.ron").world;
    probe.clip_offset = 1.0625 - 45.0 / 60.0;
    probe.pose(45.0 / 60.0);
    for (j, (a, b)) in rotations(&w.crowd[1])
        .iter()
        .zip(&rotations(&probe))
        .enumerate()
    {
        assert!(turn(*a, *b) < 1e-3, "joint {j}: {a} against {b}");
    }
}

#[test]
fn a_member_motion_that_cannot_be_read_is_refused_at_its_line() {
    let members = concat!(
        "        CrowdMember(position: Vec3(0.0, 0.0, 0.0)),\n",
        "        CrowdMember(position: Vec3(2.0, 0.0, 0.0), motion: Some(MotionDesc(clip: \"../motions/nowhere.bvh\"))),\n",
    );
    let e = crowd_of(members).err().unwrap();
    let line = crowd_text(members)
        .lines()
        .position(|l| l.contains("nowhere.bvh"))
        .unwrap()
        + 1;
    assert_eq!(e.line, Some(line), "{e}");
    assert!(e.message.contains("nowhere.bvh"), "{e}");
}

#[test]
fn a_soak_of_a_crowd_reports_the_worst_of_every_simulation() {
    let frames = 90;
    let opts = drape::soak::SoakOptions { frames, window: 0 };
    let soak = |w: &mut drape::sim::World| drape::soak::soak(w, "s", &opts, |_| {});
    let mut both = crowd_of(concat!(
        "        CrowdMember(position: Vec3(0.0, 0.0, 0.0)),\n",
        "        CrowdMember(position: Vec3(3.0, 0.0, 0.0), motion: Some(MotionDesc(clip: \"../motions/squat.ron\"))),\n",
    ))
    .unwrap();
    let crowd = soak(&mut both.world);
    assert_eq!(crowd.simulations, 2);
    let walk = soak(&mut alone("walk.ron").world);
    let squat = soak(&mut alone("squat.ron").world);
    assert_eq!(walk.simulations, 1);
    for name in ["skin", "pants", "blouse"] {
        let (c, a, b) = (
            crowd.mesh(name).unwrap(),
            walk.mesh(name).unwrap(),
            squat.mesh(name).unwrap(),
        );
        // Each copy steps as it does alone, so the worst is the worse of the two.
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-6 * y.abs().max(1e-3);
        assert!(
            close(c.max_stretch, a.max_stretch.max(b.max_stretch)),
            "{name}: stretch {} against {} and {}",
            c.max_stretch,
            a.max_stretch,
            b.max_stretch
        );
        assert!(
            close(
                c.max_penetration_m,
                a.max_penetration_m.max(b.max_penetration_m)
            ),
            "{name}: penetration {} against {} and {}",
            c.max_penetration_m,
            a.max_penetration_m,
            b.max_penetration_m
        );
    }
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
            .contains("more than 256 different starts (`time_offset` and `motion`)"),
        "{e}"
    );
}

#[test]
fn an_edit_reaches_every_simulation_of_a_crowd() {
    let mut s = pair(0.5);
    let w = &mut s.world;
    let k = w.meshes.iter().position(|m| m.name == "blouse").unwrap();
    // A blouse that follows the body less, all of it free: every copy takes it.
    let mut p = w.meshes[k].params.clone();
    p.follow = 0.25;
    p.drag = 1.0;
    let free = vec![drape::sim::Behaviour::Free; w.meshes[k].len()];
    w.reconfigure_mesh(k, &p, &free);
    let substeps = w.mesh_substeps[k];
    for sim in std::iter::once(&*w).chain(&w.crowd) {
        assert_eq!(sim.meshes[k].params, p);
        assert_eq!(sim.meshes[k].behaviour_counts(), [0, free.len(), 0]);
        assert_eq!(sim.mesh_substeps[k], substeps);
    }
    let mut solver = w.solver.clone();
    solver.substeps = 9;
    solver.max_substeps = 64;
    w.set_solver(&solver);
    let mut forces = w.forces.clone();
    forces.wind.speed = 3.0;
    w.set_forces(&forces);
    for sim in std::iter::once(&*w).chain(&w.crowd) {
        assert_eq!(sim.solver, solver);
        assert_eq!(sim.forces, forces);
        assert!(sim.mesh_substeps.iter().all(|&n| n >= 9));
    }
    // The copies go on stepping as one: the same start, the same state.
    let mut alone = pair(0.5);
    alone.world.reconfigure_mesh(k, &p, &free);
    alone.world.set_solver(&solver);
    alone.world.set_forces(&forces);
    for _ in 0..10 {
        w.step();
        alone.world.step();
    }
    assert_eq!(w.crowd[0].meshes[k].pos, alone.world.crowd[0].meshes[k].pos);
}
