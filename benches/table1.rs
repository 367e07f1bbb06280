//! The paper's table 1, one benchmark per row: simulation time per frame of each mesh on the
//! default walk (pose, geometric move, spring pass, projection and the constraints; normals
//! are the renderer's). `cargo bench -- table1/body` runs one row. Each row's budget is
//! 1/100 of the paper's notebook (PC2) figure.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use drape::geometry::TriMesh;
use drape::scene::{self, MeshDesc};
use drape::sim::{BindOptions, ParticleMesh, World};

/// (id, paper vertices, paper PC2 seconds, meshes of the default character it simulates)
const ROWS: &[(&str, usize, f64, &[&str])] = &[
    ("pants", 464, 0.003, &["pants"]),
    ("blouse", 454, 0.003, &["blouse"]),
    ("both", 918, 0.006, &["pants", "blouse"]),
    ("skirt", 312, 0.002, &["skirt"]),
    ("body", 1965, 0.012, &["skin"]),
    ("torso", 511, 0.004, &["skin:torso"]),
    ("arm", 225, 0.002, &["skin:arm_l"]),
    ("leg", 215, 0.002, &["skin:leg_l"]),
];

fn mesh(name: &str, skirt: &scene::LoadedScene, default: &scene::LoadedScene) -> ParticleMesh {
    let (mesh_name, group) = name
        .split_once(':')
        .map_or((name, None), |(m, g)| (m, Some(g)));
    let src = if mesh_name == "skirt" { skirt } else { default };
    let k = src
        .file
        .character
        .meshes
        .iter()
        .position(|m| m.name == mesh_name)
        .unwrap_or(0);
    let desc: &MeshDesc = &src.file.character.meshes[k];
    let full = &src.world.meshes[k];
    let Some(group) = group else {
        return full.clone();
    };
    let tri: &TriMesh = &src.trimeshes[k];
    let part = tri.extract_group(group).unwrap_or_default();
    let verts = tri.group_vertices(group).unwrap_or_default();
    let behaviour = verts.iter().map(|&v| full.behaviour[v as usize]).collect();
    let joints = desc
        .bind_joints
        .iter()
        .filter_map(|j| src.world.body.skeleton.find(j))
        .collect();
    ParticleMesh::build(
        &format!("{mesh_name}:{group}"),
        &part,
        behaviour,
        desc.params.clone(),
        &src.world.body,
        &BindOptions {
            joints,
            skin: desc.kind == scene::MeshKind::Skin,
            ..Default::default()
        },
    )
}

fn table1(c: &mut Criterion) {
    let root = env!("CARGO_MANIFEST_DIR");
    let load = |s: &str| scene::load_scene(&scene::FsSource, &std::path::Path::new(root).join(s));
    let (Ok(default), Ok(skirt)) = (
        load("assets/scenes/default.ron"),
        load("assets/scenes/walk_skirt.ron").or_else(|_| load("assets/scenes/skirt.ron")),
    ) else {
        eprintln!("table1: cannot load the shipped scenes");
        return;
    };
    let mut group = c.benchmark_group("table1");
    group
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
        .sample_size(30);
    let mut report = Vec::new();
    // The complete character: skin, trousers and blouse as the rows above, and the talking
    // face of `complete.ron` on its head (the paper's 1,965 + 464 + 454 + 526 vertices), on
    // one thread. Its budget, 50 µs, is Drape's own goal for the whole character on one
    // core (written below as a 5 ms "paper" figure over 100).
    if let Ok(complete) = load("assets/scenes/complete.ron") {
        let meshes: Vec<ParticleMesh> = ["skin", "pants", "blouse"]
            .iter()
            .map(|p| mesh(p, &skirt, &default))
            .collect();
        let mut world = World::layered(
            default.world.body.clone(),
            default.world.clip.clone(),
            meshes,
            default.world.forces.clone(),
            default.world.solver.clone(),
            &[],
            complete.world.face.clone(),
        );
        world.diagnostics = false;
        for _ in 0..30 {
            world.step();
        }
        let particles = world.particle_count();
        let mut frames = 0u64;
        let start = std::time::Instant::now();
        group.bench_function("complete", |b| {
            b.iter(|| {
                frames += 1;
                black_box(world.step())
            })
        });
        let per_frame = start.elapsed().as_secs_f64() / frames.max(1) as f64;
        report.push((
            "complete",
            1965 + 464 + 454 + 526,
            particles,
            0.005,
            per_frame,
        ));
    }
    for &(id, paper_vertices, paper_s, parts) in ROWS {
        let meshes: Vec<ParticleMesh> = parts.iter().map(|p| mesh(p, &skirt, &default)).collect();
        let particles: usize = meshes.iter().map(|m| m.len()).sum();
        let mut world = World::new(
            default.world.body.clone(),
            default.world.clip.clone(),
            meshes,
            default.world.forces.clone(),
            default.world.solver.clone(),
        );
        world.diagnostics = false;
        // Settle past the first frames so the measurement is of the steady walk.
        for _ in 0..30 {
            world.step();
        }
        let mut frames = 0u64;
        let start = std::time::Instant::now();
        group.bench_function(id, |b| {
            b.iter(|| {
                frames += 1;
                black_box(world.step())
            })
        });
        let per_frame = start.elapsed().as_secs_f64() / frames.max(1) as f64;
        report.push((id, paper_vertices, particles, paper_s, per_frame));
    }
    group.finish();
    println!("\ntable1: simulation time per frame (mean over all iterations, including warm-up)");
    println!(
        "{:<8} {:>6} {:>6} {:>10} {:>10} {:>10} {:>12}",
        "row", "paper", "ours", "paper PC2", "budget", "measured", "of 16.7 ms"
    );
    for (id, pv, n, paper, t) in report {
        let budget = paper / 100.0;
        println!(
            "{id:<8} {pv:>6} {n:>6} {:>8.0}µs {:>8.0}µs {:>8.1}µs {:>10.2}% {}",
            paper * 1e6,
            budget * 1e6,
            t * 1e6,
            100.0 * t / (1.0 / 60.0),
            if t <= budget {
                "within budget"
            } else {
                "OVER BUDGET"
            }
        );
    }
}

criterion_group!(benches, table1);
criterion_main!(benches);
