//! Resolution-independent cloth: the same panel meshed at 529 and at 5,329 vertices, given
//! per area and per strain (`params.cloth`), hangs and swings alike; given per particle and
//! per spring (the paper's way), it does not.

#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;

use drape::scene::{self, BehaviourMapFile};
use drape::sim::Behaviour;

/// A 0.6 m square panel of `n` × `n` vertices hanging from its top edge 0.6 m in front of
/// the chest, tilted 30° forward so that it swings when let go.
fn panel(n: usize) -> String {
    let mut out = String::from("# a panel of cloth\n");
    let tilt = 30f32.to_radians();
    for r in 0..n {
        let d = 0.6 * r as f32 / (n - 1) as f32;
        for c in 0..n {
            let x = -0.3 + 0.6 * c as f32 / (n - 1) as f32;
            out += &format!("v {x} {} {}\n", 1.5 - d * tilt.cos(), 0.6 + d * tilt.sin());
        }
    }
    for r in 0..n - 1 {
        for c in 0..n - 1 {
            let (a, b) = (r * n + c + 1, r * n + c + 2);
            let (d, e) = (a + n, b + n);
            out += &format!("f {a} {d} {e}\nf {a} {e} {b}\n");
        }
    }
    out
}

/// The top row pinned (moves with the chest), the rest free.
fn top_pinned(n: usize) -> String {
    let mut map = vec![Behaviour::Free; n * n];
    for b in map.iter_mut().take(n) {
        *b = Behaviour::Geometric;
    }
    scene::to_ron(&BehaviourMapFile::encode(&map)).unwrap()
}

/// Mean (y, z) of the bottom row every frame for 240 frames, and the substeps used.
fn swing(n: usize, params: &str) -> (Vec<(f32, f32)>, u32) {
    let scene_text = format!(
        r#"SceneFile(
    name: "panel",
    character: CharacterDesc(
        skeleton: "../characters/default/skeleton.ron",
        meshes: [
            MeshDesc(
                name: "panel",
                kind: Garment,
                obj: "../characters/default/panel.obj",
                behaviour: Free,
                behaviour_map: Some("../characters/default/panel.map.ron"),
                bind_joints: ["chest"],
                params: {params},
            ),
        ],
    ),
    motion: MotionDesc(clip: "../motions/idle.ron"),
    solver: SolverParams(settle_frames: 0, max_substeps: 64),
)"#
    );
    let mut src = common::shipped(&common::DEFAULT_SCENE_DIRS);
    src.insert("assets/characters/default/panel.obj", panel(n).into_bytes());
    src.insert(
        "assets/characters/default/panel.map.ron",
        top_pinned(n).into_bytes(),
    );
    src.insert("assets/scenes/panel.ron", scene_text.into_bytes());
    let mut s = scene::load_scene(&src, Path::new("assets/scenes/panel.ron")).unwrap();
    let bottom: Vec<usize> = (n * (n - 1)..n * n).collect();
    let mut track = Vec::new();
    let mut substeps = 0;
    for _ in 0..240 {
        s.world.step();
        substeps = substeps.max(s.world.mesh_substeps.iter().copied().max().unwrap_or(1));
        let m = &s.world.meshes[0];
        let (y, z) = bottom
            .iter()
            .fold((0.0, 0.0), |(y, z), &i| (y + m.pos[i].y, z + m.pos[i].z));
        let root = s.world.root_position();
        track.push((y / n as f32 - root.y, z / n as f32 - root.z));
    }
    (track, substeps)
}

/// Largest difference of two tracks, and of their last 60 frames' means (where it hangs).
fn compare(a: &[(f32, f32)], b: &[(f32, f32)]) -> (f32, f32) {
    let worst = a
        .iter()
        .zip(b)
        .map(|(p, q)| (p.0 - q.0).abs().max((p.1 - q.1).abs()))
        .fold(0.0f32, f32::max);
    let mean = |t: &[(f32, f32)]| t[180..].iter().map(|p| p.0).sum::<f32>() / 60.0;
    (worst, (mean(a) - mean(b)).abs())
}

#[test]
fn a_cloth_given_per_area_moves_alike_at_any_resolution() {
    let cloth = "MeshParams(drag: 0.5, collision_offset: 0.0, cloth: Some(ClothMaterial(density: 0.12, stretch: 60.0, damping_ratio: 0.0, stretch_damping: 0.005, wind_drag: 0.0)))";
    let (coarse, sc) = swing(23, cloth);
    let (fine, sf) = swing(73, cloth);
    // The fine mesh's lighter particles on its shorter springs need more substeps, taken
    // from the stability bound.
    assert!(sf > sc, "substeps {sf} vs {sc}");
    // It swings back from 30° (the bottom row's mean moves by half a metre) ...
    let travel = coarse.iter().map(|p| p.1).fold(f32::NEG_INFINITY, f32::max)
        - coarse.iter().map(|p| p.1).fold(f32::INFINITY, f32::min);
    assert!(travel > 0.2, "travel {travel}");
    // ... and the two meshes follow the same path within 1 cm and hang within 2 mm.
    let (worst, hang) = compare(&coarse, &fine);
    assert!(worst < 0.01, "paths differ by {worst} m");
    assert!(hang < 0.002, "hangs differ by {hang} m");

    // Per particle and per spring, the fine panel is ten times as heavy on springs as stiff
    // as the coarse one's: it sags and swings differently.
    let per_particle = "MeshParams(particle_mass: 0.0005, stiffness: 20.0, damping: 0.01, drag: 0.5, collision_offset: 0.0, wind_drag: 0.0)";
    let (coarse_p, _) = swing(23, per_particle);
    let (fine_p, _) = swing(73, per_particle);
    let (worst_p, hang_p) = compare(&coarse_p, &fine_p);
    eprintln!(
        "substeps {sc} / {sf}; per area: paths within {worst} m, hangs within {hang} m; per particle: {worst_p} m, {hang_p} m"
    );
    assert!(
        worst_p > 2.0 * worst && hang_p > 2.0 * hang,
        "per particle: {worst_p} {hang_p}; per area: {worst} {hang}"
    );
}

#[test]
fn cloth_values_out_of_range_are_refused_at_their_field() {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/default.ron"),
    )
    .unwrap();
    let line = "max_stretch: Some(1.06), projection: Some(All))";
    assert!(text.contains(line));
    let bad = text.replacen(
        line,
        "max_stretch: Some(1.06), projection: Some(All), cloth: Some(ClothMaterial(density: 500.0)))",
        1,
    );
    let mut src = common::shipped(&common::DEFAULT_SCENE_DIRS);
    src.insert("assets/scenes/bad.ron", bad.clone().into_bytes());
    let e = scene::load_scene(&src, Path::new("assets/scenes/bad.ron")).unwrap_err();
    let at = bad.find("500.0").unwrap();
    let line_no = bad[..at].matches('\n').count() + 1;
    let col = at - bad[..at].rfind('\n').unwrap();
    assert_eq!((e.line, e.col), (Some(line_no), Some(col)), "{e}");
    assert!(
        e.message
            .contains("expected an areal density in kg/m² from 0.005 to 100"),
        "{e}"
    );
}
