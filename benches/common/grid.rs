//! The `scale` benchmark's cloth and forces (see `benches/scale.rs`), shared with the
//! test that steps a cloth like it on several threads (`tests/threads.rs`).

use drape::geometry::{EllipsoidFrame, TriMesh};
use drape::rig::Body;
use drape::sim::{Behaviour, BindOptions, Forces, MeshParams, ParticleMesh, Wind};
use glam::Vec3;

/// A flat grid of `rows × cols` particles at y = 0.6 m over x, z ∈ [−1, 1] m, row-major,
/// each square split along its diagonal from (r, c) to (r + 1, c + 1).
pub fn grid(rows: usize, cols: usize) -> TriMesh {
    let mut positions = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        for c in 0..cols {
            positions.push(Vec3::new(
                -1.0 + 2.0 * c as f32 / (cols - 1) as f32,
                0.6,
                -1.0 + 2.0 * r as f32 / (rows - 1) as f32,
            ));
        }
    }
    let mut triangles = Vec::with_capacity(2 * (rows - 1) * (cols - 1));
    for r in 0..rows - 1 {
        for c in 0..cols - 1 {
            let i = (r * cols + c) as u32;
            let (right, down) = (i + 1, i + cols as u32);
            triangles.push([i, down + 1, right]);
            triangles.push([i, down, down + 1]);
        }
    }
    TriMesh {
        positions,
        triangles,
        ..Default::default()
    }
}

/// Gravity and a steady wind of (2, 0, 0.5) m/s.
pub fn forces() -> Forces {
    Forces {
        gravity: Vec3::new(0.0, -9.81, 0.0),
        wind: Wind {
            direction: Vec3::new(2.0, 0.0, 0.5),
            speed: Vec3::new(2.0, 0.0, 0.5).length(),
            gust_amplitude: 0.0,
            ..Default::default()
        },
    }
}

/// The grid `rows × cols` as cloth of `params`, every particle free, over `body`; and
/// `body`'s parts at rest, which the cloth falls onto.
pub fn free_cloth(
    rows: usize,
    cols: usize,
    params: MeshParams,
    body: &Body,
) -> (ParticleMesh, Vec<EllipsoidFrame>) {
    let mesh = ParticleMesh::build(
        "grid",
        &grid(rows, cols),
        vec![Behaviour::Free; rows * cols],
        params,
        body,
        &BindOptions::default(),
    );
    let frames = body
        .rest_ellipsoids()
        .iter()
        .map(EllipsoidFrame::from)
        .collect();
    (mesh, frames)
}
