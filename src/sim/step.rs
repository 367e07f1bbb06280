//! The paper's three steps for one particle mesh. Each stage is a function over the mesh's
//! arrays; none allocates.

use glam::{Affine3A, Mat3A, Vec3A};

use super::mesh::ParticleMesh;
use super::params::{Behaviour, DistanceMode, Forces, Integrator, ProjectionMode, SolverParams};
use crate::geometry::ellipsoid::{
    local_closest_point, local_fast_distance, local_level_distance, local_normal,
    local_radial_project,
};
use crate::geometry::EllipsoidFrame;

/// Wind velocity (m/s) at a point and time: the mean wind plus gusts that travel downwind,
/// made of incommensurate sines so they never visibly repeat.
#[inline]
pub fn wind_velocity(forces: &Forces, dir: Vec3A, p: Vec3A, t: f32) -> Vec3A {
    let w = &forces.wind;
    if w.speed <= 0.0 {
        return Vec3A::ZERO;
    }
    let along = dir.dot(p);
    let phase = std::f32::consts::TAU * w.gust_frequency * (t - along / w.speed.max(0.1));
    let gust =
        0.6 * phase.sin() + 0.3 * (1.73 * phase + 0.5).sin() + 0.1 * (3.1 * phase + 1.3).sin();
    dir * (w.speed * (1.0 + w.gust_amplitude * gust)).max(0.0)
}

/// Step (1): moves every particle with the skeleton. Geometric particles land exactly on
/// their target. The others are carried by the rigid motion of their binding from the last
/// frame to this one (free ones by the `follow` fraction of it): the offset the physics gave
/// a particle from its target turns with the bones that carry it, as it would if the
/// particle moved with its ellipsoid, so a particle at rest relative to the body stays at
/// rest relative to it however the body turns. `turns[j]` is bone `j`'s rotation from last
/// frame to this one (see [`bone_turns`]).
pub fn geometric_move(
    mesh: &mut ParticleMesh,
    turns: &[Mat3A],
    skinning: &[Affine3A],
    enabled: bool,
) {
    let follow = mesh.params.follow;
    for i in 0..mesh.len() {
        let t = mesh.skinned(i, skinning);
        let old_target = mesh.target[i];
        mesh.target[i] = t;
        let behaviour = mesh.behaviour[i];
        if behaviour == Behaviour::Geometric {
            mesh.pos[i] = t;
            mesh.vel[i] = Vec3A::ZERO;
            continue;
        }
        if !enabled {
            continue;
        }
        // The offset turns by the blend of the binding bones' turns, as the particle's
        // target is the blend of their transforms.
        let [b0, b1] = mesh.bones[i];
        let w = mesh.bone_weight[i];
        let offset = mesh.pos[i] - old_target;
        let mut turned = turns[b0 as usize] * offset;
        if w < 1.0 {
            turned = turned * w + (turns[b1 as usize] * offset) * (1.0 - w);
        }
        let carried = t + turned;
        mesh.pos[i] = if behaviour == Behaviour::Free {
            let p = mesh.pos[i];
            p + (carried - p) * follow
        } else {
            carried
        };
    }
}

/// Each bone's rotation from the previous frame's skinning to this frame's,
/// `R_now · R_prevᵀ`: skinning matrices are rigid (joints carry no scale), so the inverse
/// of a rotation is its transpose.
pub fn bone_turns(prev: &[Affine3A], now: &[Affine3A], out: &mut [Mat3A]) {
    for ((o, p), n) in out.iter_mut().zip(prev).zip(now) {
        *o = n.matrix3 * p.matrix3.transpose();
    }
}

/// Distance from a particle to an ellipsoid and the outward normal, by the chosen measure.
#[inline]
fn distance_and_normal(e: &EllipsoidFrame, p: Vec3A, mode: DistanceMode) -> (f32, Vec3A) {
    let q = e.to_local(p);
    match mode {
        DistanceMode::Fast => (
            local_level_distance(q, e.radii),
            e.rot * local_normal(q, e.radii),
        ),
        DistanceMode::Exact => {
            let (d, c) = local_closest_point(q, e.radii);
            (d, e.rot * local_normal(c, e.radii))
        }
    }
}

/// Step (2): accumulates spring, gravity, wind and distance forces and integrates, in
/// `substeps` equal substeps of the frame.
pub fn spring_pass(
    mesh: &mut ParticleMesh,
    ellipsoids: &[EllipsoidFrame],
    forces: &Forces,
    solver: &SolverParams,
    substeps: u32,
    t: f32,
) {
    let h = solver.frame_dt / substeps as f32;
    let p = &mesh.params;
    let gravity = Vec3A::from(forces.gravity);
    let wind_dir = Vec3A::from(forces.wind.direction).normalize_or_zero();
    for s in 0..substeps {
        let ts = t + s as f32 * h;
        for &i in &mesh.dynamic {
            mesh.force[i as usize] = Vec3A::ZERO;
        }
        // Springs: Hooke along the axis plus viscous damping of the whole relative velocity.
        // Damping only along the axis would leave the sideways modes of stretched springs
        // undamped, and forward Euler amplifies every undamped mode; damping the full relative
        // velocity keeps the stability bound of `stable_substep` valid for all of them.
        for (k, &[a, b]) in mesh.springs.iter().enumerate() {
            let (a, b) = (a as usize, b as usize);
            let d = mesh.pos[b] - mesh.pos[a];
            let len2 = d.length_squared();
            if len2 <= 1e-20 {
                continue;
            }
            let inv_len = len2.sqrt().recip();
            let stretch = len2 * inv_len - mesh.spring_rest[k];
            let rel = mesh.vel[b] - mesh.vel[a];
            let f = d * (mesh.spring_k[k] * stretch * inv_len) + rel * mesh.spring_c[k];
            mesh.force[a] += f;
            mesh.force[b] -= f;
        }
        for &i in &mesh.dynamic {
            let i = i as usize;
            let v = mesh.vel[i];
            let inv_m = mesh.inv_mass[i];
            let m = mesh.mass[i];
            let mut f = mesh.force[i] - v * (p.drag * m);
            let to_target = mesh.target[i] - mesh.pos[i];
            match mesh.behaviour[i] {
                Behaviour::Free => {
                    f += gravity * m + to_target * p.attract;
                    if forces.wind.speed > 0.0 {
                        let rel = wind_velocity(forces, wind_dir, mesh.pos[i], ts) - v;
                        let n = mesh.normals[i];
                        let normal_part = n * rel.dot(n);
                        f += (normal_part + (rel - normal_part) * 0.1) * p.wind_drag;
                    }
                }
                Behaviour::Sticky => {
                    let e = &ellipsoids[mesh.parent[i] as usize];
                    let (d, n) = distance_and_normal(e, mesh.pos[i], solver.distance);
                    let err = d - (mesh.rest_distance[i] + p.rest_offset);
                    f -= n * (p.distance_stiffness * err + p.distance_damping * v.dot(n));
                    f += to_target * p.hold;
                }
                Behaviour::Geometric => {}
            }
            let a = f * inv_m;
            match solver.integrator {
                Integrator::ExplicitEuler => {
                    mesh.pos[i] += v * h;
                    mesh.vel[i] = v + a * h;
                }
                Integrator::SemiImplicitEuler => {
                    let nv = v + a * h;
                    mesh.vel[i] = nv;
                    mesh.pos[i] += nv * h;
                }
            }
        }
    }
}

/// Provot's strain limiting: shortens springs stretched past `max_stretch`, moving each end in
/// proportion to its inverse mass (so pinned ends stay put). One Jacobi pass: corrections are
/// gathered from the current positions into the force scratch and applied together, half
/// strength so a particle pulled by several springs cannot overshoot. Independent iterations
/// pipeline well; a Gauss-Seidel pass would wait on each square root in turn.
pub fn limit_strain(mesh: &mut ParticleMesh) {
    let Some(max) = mesh.params.max_stretch else {
        return;
    };
    for &i in &mesh.dynamic {
        mesh.force[i as usize] = Vec3A::ZERO;
    }
    let max2 = max * max;
    let mut any = false;
    for k in 0..mesh.structural_springs {
        let [a, b] = mesh.springs[k];
        let (a, b) = (a as usize, b as usize);
        let d = mesh.pos[b] - mesh.pos[a];
        let rest = mesh.spring_rest[k];
        let len2 = d.length_squared();
        // Most springs are within the limit; compare squares so they cost no square root.
        if len2 > rest * rest * max2 {
            let wa = mesh.inv_mass[a];
            let wb = mesh.inv_mass[b];
            let wsum = wa + wb;
            if wsum > 0.0 {
                let len = len2.sqrt();
                let corr = d * (0.5 * (len - rest * max) / (len * wsum));
                mesh.force[a] += corr * wa;
                mesh.force[b] -= corr * wb;
                any = true;
            }
        }
    }
    if any {
        for &i in &mesh.dynamic {
            mesh.pos[i as usize] += mesh.force[i as usize];
        }
    }
}

/// Projects a point out of one ellipsoid inflated by `offset`; returns the corrected point and
/// outward normal when it was inside.
#[inline]
fn project_out(
    e: &EllipsoidFrame,
    offset: f32,
    p: Vec3A,
    mode: DistanceMode,
) -> Option<(Vec3A, Vec3A)> {
    let radii = e.radii + Vec3A::splat(offset);
    let q = e.to_local(p);
    if (q / radii).length_squared() >= 1.0 {
        return None;
    }
    let c = match mode {
        DistanceMode::Fast => local_radial_project(q, radii),
        DistanceMode::Exact => local_closest_point(q, radii).1,
    };
    Some((e.from_local(c), e.rot * local_normal(c, radii)))
}

/// Step (3): projects every non-geometric particle that penetrates an ellipsoid back to its
/// surface and removes the inward part of its velocity. With [`ProjectionMode::All`], free
/// particles are tested against every ellipsoid and sticky ones against their parent.
pub fn project(
    mesh: &mut ParticleMesh,
    ellipsoids: &[EllipsoidFrame],
    mode: ProjectionMode,
    distance: DistanceMode,
) {
    let offset = mesh.collision_offset;
    if mode == ProjectionMode::All {
        gather_near(mesh, ellipsoids);
    }
    for &i in &mesh.dynamic {
        let i = i as usize;
        // Sticky particles are held at their distance from the parent by the distance force;
        // pushing them out of neighbouring ellipsoids would fight it at every joint, where
        // skin legitimately lies inside the next part. Only free particles roam the body.
        let all = mode == ProjectionMode::All && mesh.behaviour[i] == Behaviour::Free;
        if !all {
            let e = &ellipsoids[mesh.parent[i] as usize];
            if let Some((c, n)) = project_out(e, offset, mesh.pos[i], distance) {
                mesh.pos[i] = c;
                let vn = mesh.vel[i].dot(n);
                if vn < 0.0 {
                    mesh.vel[i] -= n * vn;
                }
            }
        } else {
            for ((s, &k), &inv_r) in mesh
                .near_spheres
                .iter()
                .zip(&mesh.near_ids)
                .zip(&mesh.near_inv_radii)
            {
                // Cheap rejects: bounding sphere, then the inside test without a divide.
                let p = mesh.pos[i];
                let d = p - Vec3A::from(s.truncate());
                if d.length_squared() >= s.w {
                    continue;
                }
                let e = &ellipsoids[k as usize];
                if (e.to_local(p) * inv_r).length_squared() >= 1.0 {
                    continue;
                }
                if let Some((c, n)) = project_out(e, offset, p, distance) {
                    mesh.pos[i] = c;
                    let vn = mesh.vel[i].dot(n);
                    if vn < 0.0 {
                        mesh.vel[i] -= n * vn;
                    }
                }
            }
        }
    }
}

/// Broad phase for projection against every ellipsoid: keeps the ellipsoids whose inflated
/// bounding spheres overlap the box around the mesh's dynamic particles, as compact spheres
/// the per-particle loop can reject against quickly.
fn gather_near(mesh: &mut ParticleMesh, ellipsoids: &[EllipsoidFrame]) {
    let mut lo = Vec3A::splat(f32::INFINITY);
    let mut hi = Vec3A::splat(f32::NEG_INFINITY);
    for &i in &mesh.dynamic {
        let p = mesh.pos[i as usize];
        lo = lo.min(p);
        hi = hi.max(p);
    }
    mesh.near_spheres.clear();
    mesh.near_ids.clear();
    mesh.near_inv_radii.clear();
    let offset = mesh.collision_offset;
    for (k, e) in ellipsoids.iter().enumerate() {
        let r = e.max_radius + offset;
        // Distance from the sphere's centre to the box, per axis.
        let gap = (lo - e.center).max(e.center - hi).max(Vec3A::ZERO);
        if gap.length_squared() < r * r {
            mesh.near_spheres.push(e.center.extend(r * r));
            mesh.near_ids.push(k as u32);
            mesh.near_inv_radii
                .push(Vec3A::ONE / (e.radii + Vec3A::splat(offset)));
        }
    }
}

/// Farthest a particle may be from its geometric target before it counts as blown up, in
/// metres: a skirt hem swings a metre at most.
pub const MAX_DRIFT_M: f32 = 5.0;
/// Fastest a particle may move before it counts as blown up, in m/s: a sprinter's hand
/// moves at about 20 m/s, cloth in a storm at 50.
pub const MAX_SPEED_M_S: f32 = 200.0;

/// Replaces non-finite or blown-up particles (farther than [`MAX_DRIFT_M`] from their target
/// or faster than [`MAX_SPEED_M_S`]) by their geometric target at rest, so one bad value
/// cannot spread through the springs. Returns how many were replaced.
pub fn repair_nonfinite(mesh: &mut ParticleMesh) -> u32 {
    let mut bad = 0;
    let far2 = MAX_DRIFT_M * MAX_DRIFT_M;
    let fast2 = MAX_SPEED_M_S * MAX_SPEED_M_S;
    for i in 0..mesh.len() {
        // A huge finite value is as broken as a NaN: cloth or skin metres away from where
        // the skeleton puts it, or faster than anything a body does, has blown up, and left
        // alone it would reach infinity a few frames later.
        let ok = mesh.pos[i].is_finite()
            && mesh.vel[i].is_finite()
            && mesh.pos[i].distance_squared(mesh.target[i]) <= far2
            && mesh.vel[i].length_squared() <= fast2;
        if !ok {
            mesh.pos[i] = mesh.target[i];
            mesh.vel[i] = Vec3A::ZERO;
            bad += 1;
        }
    }
    bad
}

/// Largest penetration (metres) of a non-geometric particle into its parent ellipsoid.
pub fn max_penetration(mesh: &ParticleMesh, ellipsoids: &[EllipsoidFrame]) -> f32 {
    let mut worst = 0.0f32;
    for &i in &mesh.dynamic {
        let e = &ellipsoids[mesh.parent[i as usize] as usize];
        let d = local_fast_distance(e.to_local(mesh.pos[i as usize]), e.radii);
        worst = worst.max(-d);
    }
    worst
}

/// Largest structural spring stretch ratio (length / rest).
pub fn max_stretch(mesh: &ParticleMesh) -> f32 {
    let mut worst = 0.0f32;
    for k in 0..mesh.structural_springs {
        let [a, b] = mesh.springs[k];
        let rest = mesh.spring_rest[k];
        if rest > 0.0 {
            worst = worst.max(mesh.pos[a as usize].distance(mesh.pos[b as usize]) / rest);
        }
    }
    worst
}
