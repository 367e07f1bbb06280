//! How the particle-spring core scales with size and threads: `cargo bench --bench scale`.
//!
//! One job, the same at every size, so it can be run in any other simulator:
//!
//! - **Cloth**: a grid of `rows × cols` particles (464 = 16 × 29, 1,965 = 15 × 131,
//!   10,000 = 100 × 100, 100,000 = 250 × 400, 1,000,000 = 1,000 × 1,000), flat in the plane
//!   y = 0.6 m, spanning x ∈ [−1, 1] m and z ∈ [−1, 1] m, row-major (particle
//!   `r * cols + c` at x = −1 + 2c/(cols − 1), z = −1 + 2r/(rows − 1)). Each grid square is
//!   two triangles split along the diagonal from (r, c) to (r + 1, c + 1); every triangle
//!   edge is a spring (horizontal, vertical and that diagonal: about 3 springs a particle),
//!   at its rest length.
//! - **Mass and springs**: 0.5 kg in all, shared equally; every spring's stiffness is
//!   400 s⁻² × the particle mass (k/m = 400 s⁻²), with no spring damping.
//! - **Forces**: gravity (0, −9.81, 0) m/s²; air drag of 0.5 s⁻¹ on each particle's
//!   velocity (F = −0.5 m v); wind of (2, 0, 0.5) m/s, no gusts, pushing each particle by
//!   0.5 s⁻¹ × m × (the part of the relative wind along the particle's normal + 0.1 × the
//!   rest), with the normals of the flat rest grid (±y) throughout.
//! - **Step**: one semi-implicit (symplectic) Euler step a frame of dt = 1/60 s: velocity
//!   first, then position with the new velocity.
//! - **Ellipsoids**: ellipsoid 0 at (0, 0, 0), radii (0.9, 0.45, 0.7) m, turned 20° about
//!   y, under the cloth's centre; nine more at k = 1…9 at (0.75 cos θ, 0.25, 0.75 sin θ),
//!   θ = 2πk/9, radii (0.15 + 0.02k, 0.15 + 0.01k, 0.35 − 0.02k) m, turned 40k° about y
//!   and 15k° about x.
//! - **Projection**: after the step, every particle inside an ellipsoid is moved out along
//!   its ray from the centre (the radial distance, one square root) onto the surface of the
//!   union of those it is in, and the part of its velocity into the surface is removed.
//!   Ellipsoids whose bounding spheres do not reach the cloth's bounds are skipped.
//!
//! The cloth falls from rest onto the ellipsoids and drapes. Each row first steps 60
//! frames (one second), then times frames 61–120 over and over: after frame 120 the state
//! of frame 60 (positions and velocities, all the job's state) is put back, untimed. So
//! every row, every run and every build times the same second of draping, however fast
//! it is (timed as it went on, a slower build measured earlier frames of the fall). Rows:
//! `grid/N/t1` and `grid/N/t2` for 1 and 2 threads (on two, each frame of a mesh that
//! splits is handed to the threads once, as a world's frame is). After the runs, a table gives
//! milliseconds a frame and particle steps a second.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use drape::geometry::{Ellipsoid, EllipsoidFrame};
use drape::rig::{Body, BoneEllipsoid, Skeleton};
use drape::sim::{
    step, DistanceMode, Forces, MeshParams, ParticleMesh, ProjectionMode, SolverParams, Workers,
};
use glam::{EulerRot, Quat, Vec3};

#[path = "common/grid.rs"]
mod grid;

const SIZES: [(usize, usize); 5] = [(16, 29), (15, 131), (100, 100), (250, 400), (1000, 1000)];
/// Frames stepped before timing, and frames timed before the state is put back.
const SETTLE: u32 = 60;
const TIMED: u32 = 60;

fn body() -> Body {
    let skeleton = Skeleton::new(
        vec!["root".into()],
        vec![u32::MAX],
        vec![Vec3::ZERO],
        vec![Quat::IDENTITY],
    );
    let mut ellipsoids = vec![BoneEllipsoid {
        name: "e0".into(),
        joint: 0,
        rest: Ellipsoid::new(
            Vec3::ZERO,
            Quat::from_rotation_y(20f32.to_radians()),
            Vec3::new(0.9, 0.45, 0.7),
        ),
    }];
    for k in 1..=9 {
        let kf = k as f32;
        let th = std::f32::consts::TAU * kf / 9.0;
        ellipsoids.push(BoneEllipsoid {
            name: format!("e{k}"),
            joint: 0,
            rest: Ellipsoid::new(
                Vec3::new(0.75 * th.cos(), 0.25, 0.75 * th.sin()),
                Quat::from_euler(
                    EulerRot::YXZ,
                    (40.0 * kf).to_radians(),
                    (15.0 * kf).to_radians(),
                    0.0,
                ),
                Vec3::new(0.15 + 0.02 * kf, 0.15 + 0.01 * kf, 0.35 - 0.02 * kf),
            ),
        });
    }
    Body {
        skeleton,
        ellipsoids,
    }
}

/// The job's cloth, forces and settings at `rows × cols`.
fn job(rows: usize, cols: usize) -> (ParticleMesh, Vec<EllipsoidFrame>, Forces, SolverParams) {
    let n = rows * cols;
    let m = 0.5 / n as f32;
    let body = body();
    let params = MeshParams {
        particle_mass: m,
        stiffness: 400.0 * m,
        damping: 0.0,
        drag: 0.5,
        wind_drag: 0.5 * m,
        projection: Some(ProjectionMode::All),
        ..Default::default()
    };
    let (mesh, frames) = grid::free_cloth(rows, cols, params, &body);
    let forces = grid::forces();
    let solver = SolverParams {
        frame_dt: 1.0 / 60.0,
        substeps: 1,
        projection: ProjectionMode::All,
        distance: DistanceMode::Fast,
        ..Default::default()
    };
    (mesh, frames, forces, solver)
}

/// One frame of the job.
fn frame(
    mesh: &mut ParticleMesh,
    frames: &[EllipsoidFrame],
    forces: &Forces,
    solver: &SolverParams,
    workers: &Workers,
    t: f32,
) {
    // As `World::step` does, the frame goes to the threads in one hand-off, inside which
    // both passes share out their chunks; a mesh too small to split stays on the calling
    // thread (a hand-off costs a thread's wake-up).
    let passes = |mesh: &mut ParticleMesh| {
        step::spring_pass(mesh, frames, forces, solver, (1, t), workers);
        step::project(
            mesh,
            frames,
            ProjectionMode::All,
            DistanceMode::Fast,
            workers,
        );
    };
    if workers.chunk_len(mesh.len()).is_some() {
        workers.install(|| passes(mesh));
    } else {
        passes(mesh);
    }
}

fn scale(c: &mut Criterion) {
    let mut group = c.benchmark_group("scale");
    group
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4))
        .sample_size(10);
    let mut report = Vec::new();
    for (rows, cols) in SIZES {
        let n = rows * cols;
        let (base, frames, forces, solver) = job(rows, cols);
        for threads in [1usize, 2] {
            let workers = Workers::new(threads);
            let mut mesh = base.clone();
            let mut t = 0.0f32;
            for _ in 0..SETTLE {
                frame(&mut mesh, &frames, &forces, &solver, &workers, t);
                t += solver.frame_dt;
            }
            let (settled_pos, settled_vel, settled_t) = (mesh.pos.clone(), mesh.vel.clone(), t);
            let mut since = 0u32;
            let (mut count, mut spent) = (0u64, Duration::ZERO);
            group.bench_function(BenchmarkId::new("grid", format!("{n}/t{threads}")), |b| {
                b.iter_custom(|iters| {
                    let mut timed = Duration::ZERO;
                    for _ in 0..iters {
                        if since == TIMED {
                            mesh.pos.copy_from_slice(&settled_pos);
                            mesh.vel.copy_from_slice(&settled_vel);
                            (t, since) = (settled_t, 0);
                        }
                        let s = Instant::now();
                        frame(&mut mesh, &frames, &forces, &solver, &workers, t);
                        timed += s.elapsed();
                        t += solver.frame_dt;
                        since += 1;
                        black_box(mesh.pos[0]);
                    }
                    spent += timed;
                    count += iters;
                    timed
                })
            });
            let per_frame = spent.as_secs_f64() / count.max(1) as f64;
            report.push((n, threads, per_frame));
        }
    }
    group.finish();
    println!("\nscale: the grid job (see benches/scale.rs), mean over every timed frame");
    println!(
        "{:>9} {:>7} {:>11} {:>22}",
        "particles", "threads", "ms a frame", "M particle-steps/s"
    );
    for (n, threads, s) in report {
        println!(
            "{n:>9} {threads:>7} {:>11.3} {:>22.1}",
            s * 1e3,
            n as f64 / s / 1e6
        );
    }
}

criterion_group!(benches, scale);
criterion_main!(benches);
