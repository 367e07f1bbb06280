#![allow(clippy::unwrap_used)]
//! Threads never change a result: the default scene (skin, trousers, blouse), the talking
//! face and a crowd stepped whole on one thread, and split in chunks on 1, 2 and 4 threads,
//! give every particle's position and velocity to the bit. Chunks are made small here so
//! every mesh of the character is split (the viewer splits only meshes of thousands of
//! particles).

use std::path::Path;

use drape::geometry::{Ellipsoid, EllipsoidFrame};
use drape::rig::{Body, BoneEllipsoid, Skeleton};
use drape::scene::{self, FsSource};
use drape::sim::{
    step, DistanceMode, MeshParams, ParticleMesh, ProjectionMode, SolverParams, Workers,
};
use glam::{Quat, Vec3};

#[path = "../benches/common/grid.rs"]
mod grid;

fn load(name: &str) -> scene::LoadedScene {
    scene::load_scene(
        &FsSource,
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("assets/scenes")
            .join(name),
    )
    .unwrap()
}

/// Every particle's position and velocity bits, the face's and a crowd's, after `frames`
/// frames.
fn run(name: &str, threads: usize, min_chunk: usize, frames: u32) -> Vec<u32> {
    let mut s = load(name);
    s.world.set_threads(threads);
    s.world.workers.min_chunk = min_chunk;
    assert_eq!(s.world.workers.threads(), threads);
    for _ in 0..frames {
        s.world.step();
    }
    let mut bits = Vec::new();
    for m in &s.world.meshes {
        for v in m.pos.iter().chain(&m.vel) {
            bits.extend(v.to_array().map(f32::to_bits));
        }
    }
    if let Some(f) = &s.world.face {
        for v in &f.sim.pos {
            bits.extend(v.to_array().map(f32::to_bits));
        }
    }
    for w in &s.world.crowd {
        for m in &w.meshes {
            for v in m.pos.iter().chain(&m.vel) {
                bits.extend(v.to_array().map(f32::to_bits));
            }
        }
    }
    bits
}

/// A `min_chunk` no mesh reaches: every mesh in one piece, the spring pass's scatter.
const WHOLE: usize = usize::MAX / 4;

fn first_difference(a: &[u32], b: &[u32]) -> Option<usize> {
    a.iter().zip(b).position(|(x, y)| x != y)
}

#[test]
fn the_default_scene_is_bit_identical_on_1_2_and_4_threads() {
    let one = run("default.ron", 1, WHOLE, 90);
    assert!(!one.is_empty());
    for threads in [1, 2, 4] {
        let many = run("default.ron", threads, 64, 90);
        assert_eq!(one.len(), many.len());
        assert_eq!(
            first_difference(&one, &many),
            None,
            "{threads} threads differ from one"
        );
    }
}

#[test]
fn the_complete_character_with_its_face_is_bit_identical_on_1_2_and_4_threads() {
    let one = run("complete.ron", 1, WHOLE, 60);
    for threads in [1, 2, 4] {
        let many = run("complete.ron", threads, 64, 60);
        assert_eq!(
            first_difference(&one, &many),
            None,
            "{threads} threads differ from one"
        );
    }
}

#[test]
fn the_crowd_is_bit_identical_on_1_2_and_4_threads() {
    let one = run("crowd.ron", 1, WHOLE, 20);
    // 25 simulations of the character: 100 members, four to a starting time.
    assert_eq!(one.len(), 25 * (1927 + 447 + 450) * 6);
    for threads in [1, 2, 4] {
        let many = run("crowd.ron", threads, 64, 20);
        assert_eq!(
            first_difference(&one, &many),
            None,
            "{threads} threads differ from one"
        );
    }
}

/// A hanging cloth of `rows × cols` particles, flat at y = 0.6 m over x, z ∈ [−1, 1] m,
/// dropped on a broad ellipsoid under its middle and three small ones around it, as the
/// `scale` benchmark's job: large enough to be projected in blocks that see only the parts
/// near them, which no character mesh is.
fn cloth(rows: usize, cols: usize, damped: bool) -> (ParticleMesh, Vec<EllipsoidFrame>) {
    let part = |name: &str, center: Vec3, turn: f32, radii: Vec3| BoneEllipsoid {
        name: name.into(),
        joint: 0,
        rest: Ellipsoid::new(center, Quat::from_rotation_y(turn), radii),
    };
    let body = Body {
        skeleton: Skeleton::new(
            vec!["root".into()],
            vec![u32::MAX],
            vec![Vec3::ZERO],
            vec![Quat::IDENTITY],
        ),
        ellipsoids: vec![
            part("under", Vec3::ZERO, 0.35, Vec3::new(0.9, 0.45, 0.7)),
            part(
                "a",
                Vec3::new(0.7, 0.25, 0.2),
                0.7,
                Vec3::new(0.2, 0.18, 0.3),
            ),
            part(
                "b",
                Vec3::new(-0.6, 0.3, 0.4),
                1.4,
                Vec3::new(0.25, 0.2, 0.2),
            ),
            part(
                "c",
                Vec3::new(0.1, 0.2, -0.8),
                2.1,
                Vec3::new(0.3, 0.15, 0.18),
            ),
        ],
    };
    let n = rows * cols;
    let m = 0.5 / n as f32;
    let params = MeshParams {
        particle_mass: m,
        stiffness: 400.0 * m,
        damping: if damped { 0.02 * m } else { 0.0 },
        drag: 0.5,
        wind_drag: 0.5 * m,
        projection: Some(ProjectionMode::All),
        ..Default::default()
    };
    grid::free_cloth(rows, cols, params, &body)
}

/// The cloth's positions and velocities after `frames` frames on `threads` threads, its
/// springs `damped` or not (a split mesh of undamped springs reads no damping).
fn drop_cloth(
    threads: usize,
    min_chunk: usize,
    frames: u32,
    damped: bool,
) -> (ParticleMesh, Vec<u32>) {
    let (mut mesh, ellipsoids) = cloth(60, 80, damped);
    let mut workers = Workers::new(threads);
    workers.min_chunk = min_chunk;
    let forces = grid::forces();
    let solver = SolverParams {
        frame_dt: 1.0 / 60.0,
        ..Default::default()
    };
    for f in 0..frames {
        let t = f as f32 * solver.frame_dt;
        step::spring_pass(&mut mesh, &ellipsoids, &forces, &solver, (1, t), &workers);
        step::project(
            &mut mesh,
            &ellipsoids,
            ProjectionMode::All,
            DistanceMode::Fast,
            &workers,
        );
    }
    let bits = (mesh.pos.iter().chain(&mesh.vel))
        .flat_map(|v| v.to_array().map(f32::to_bits))
        .collect();
    (mesh, bits)
}

#[test]
fn a_cloth_projected_in_blocks_is_bit_identical_on_1_2_and_4_threads() {
    for damped in [true, false] {
        let (mesh, one) = drop_cloth(1, WHOLE, 50, damped);
        // It lies on the broad part: the particle that started over its top is on its
        // surface (within a millimetre), though the wind has blown it along.
        let broad = Ellipsoid::new(
            Vec3::ZERO,
            Quat::from_rotation_y(0.35),
            Vec3::new(0.9, 0.45, 0.7),
        );
        let top = mesh.pos[30 * 80 + 40];
        let d = broad.exact_distance(top);
        assert!(
            top.y > 0.3 && d.abs() < 1e-3,
            "the middle is at {top}, {d} m from the part (damped: {damped})"
        );
        for threads in [1, 2, 4] {
            let (split, many) = drop_cloth(threads, 512, 50, damped);
            assert_eq!(split.chunk_undamped, !damped);
            assert_eq!(
                first_difference(&one, &many),
                None,
                "{threads} threads differ from one (damped: {damped})"
            );
        }
    }
}
