//! The paper's three steps for one particle mesh. Each stage is a function over the mesh's
//! arrays; none allocates.

use glam::{Affine3A, Mat3A, Vec3A};

use super::mesh::ParticleMesh;
use super::params::{Behaviour, DistanceMode, Forces, ProjectionMode, SolverParams};
use super::workers::Workers;
use crate::geometry::ellipsoid::{
    local_closest_point, local_fast_distance, local_level_and_normal, local_normal,
};
use crate::geometry::{field, EllipsoidFrame};
use crate::particles;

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
    // Positions change here: the spring pass measures its boxes anew.
    mesh.bounds_fresh = false;
    let m = &mut *mesh;
    let binding = m.rest.iter().zip(&m.bones).zip(&m.bone_weight);
    let state = m.pos.iter_mut().zip(&mut m.vel).zip(&mut m.target);
    for ((((&r, &b), &w), ((pos, vel), target)), &behaviour) in binding.zip(state).zip(&m.behaviour)
    {
        let t = super::mesh::skin_point(r, b, w, skinning);
        let old_target = std::mem::replace(target, t);
        if behaviour == Behaviour::Geometric {
            *pos = t;
            *vel = Vec3A::ZERO;
            continue;
        }
        if !enabled {
            continue;
        }
        // The offset turns by the blend of the binding bones' turns, as the particle's
        // target is the blend of their transforms.
        let offset = *pos - old_target;
        let mut turned = turns[b[0] as usize] * offset;
        if w[0] < 1.0 {
            turned *= w[0];
            for k in 1..b.len() {
                if w[k] <= 0.0 {
                    break;
                }
                turned += (turns[b[k] as usize] * offset) * w[k];
            }
        }
        let carried = t + turned;
        *pos = if behaviour == Behaviour::Free {
            *pos + (carried - *pos) * follow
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
        DistanceMode::Fast => {
            let (d, n) = local_level_and_normal(q, e.radii, e.inv_radii);
            (d, e.rot * n)
        }
        DistanceMode::Exact => {
            let (d, c) = local_closest_point(q, e.radii);
            (d, e.rot * local_normal(c, e.radii))
        }
    }
}

/// Step (2): accumulates spring, gravity, wind and distance forces and integrates, in
/// `substeps` equal substeps of the frame. A mesh of at least twice `workers.min_chunk`
/// runs in chunks of particles (in parallel across the workers' threads inside
/// [`Workers::install`], in turn on one): each chunk sums the forces of the springs that
/// touch it onto its own particles in spring order, as one thread would, and integrates
/// them from the last state into the next. A frame is therefore the same to the bit
/// however it is split.
pub fn spring_pass(
    mesh: &mut ParticleMesh,
    ellipsoids: &[EllipsoidFrame],
    forces: &Forces,
    solver: &SolverParams,
    (substeps, t): (u32, f32),
    workers: &Workers,
) {
    let n = mesh.len();
    let split = workers.chunk_len(n);
    if let Some(chunk) = split {
        mesh.split(chunk);
    }
    let h = solver.frame_dt / substeps as f32;
    let wind_dir = Vec3A::from(forces.wind.direction).normalize_or_zero();
    for s in 0..substeps {
        let ts = t + s as f32 * h;
        let c = Substep {
            p: &mesh.params,
            forces,
            ellipsoids,
            gravity: Vec3A::from(forces.gravity),
            wind_dir,
            wind: forces.wind.speed > 0.0,
            // Without gusts the wind is the same everywhere: found once.
            steady_wind: (forces.wind.gust_amplitude == 0.0)
                .then(|| wind_velocity(forces, wind_dir, Vec3A::ZERO, ts)),
            distance: solver.distance,
            integrator: solver.integrator,
            h,
            ts,
        };
        let Some(chunk) = split else {
            // One chunk: the springs scattered in spring order, then every particle moved
            // in place (its update reads only its own state and force).
            let mut pos = std::mem::take(&mut mesh.pos);
            let mut vel = std::mem::take(&mut mesh.vel);
            let mut force = std::mem::take(&mut mesh.force);
            for &i in &mesh.dynamic {
                force[i as usize] = Vec3A::ZERO;
            }
            particles::accumulate_springs(
                &mesh.springs,
                &mesh.spring_rest,
                &mesh.spring_k,
                &mesh.spring_c,
                &pos,
                &vel,
                &mut force,
            );
            for &i in &mesh.free {
                let i = i as usize;
                c.free(mesh, i, force[i], &mut pos[i], &mut vel[i]);
            }
            for &i in &mesh.sticky {
                let i = i as usize;
                c.sticky(mesh, i, force[i], &mut pos[i], &mut vel[i]);
            }
            mesh.pos = pos;
            mesh.vel = vel;
            mesh.force = force;
            continue;
        };
        let mut next_pos = std::mem::take(&mut mesh.pos_next);
        let mut next_vel = std::mem::take(&mut mesh.vel_next);
        let mut bounds = std::mem::take(&mut mesh.chunk_bounds);
        let ro: &ParticleMesh = mesh;
        // Each chunk sums its forces in its thread's scratch accumulator.
        let run = |k: usize, (p, v): (&mut [Vec3A], &mut [Vec3A])| {
            workers.with_scratch(p.len(), |f| c.chunk(ro, k * chunk, (f, p, v)))
        };
        if workers.parallel() {
            use rayon::prelude::*;
            workers.install(|| {
                next_pos
                    .par_chunks_mut(chunk)
                    .zip(next_vel.par_chunks_mut(chunk))
                    .zip(bounds.par_iter_mut())
                    .enumerate()
                    .for_each(|(k, ((p, v), b))| *b = run(k, (p, v)))
            });
        } else {
            let chunks = next_pos
                .chunks_mut(chunk)
                .zip(next_vel.chunks_mut(chunk))
                .zip(bounds.iter_mut());
            for (k, ((p, v), b)) in chunks.enumerate() {
                *b = run(k, (p, v));
            }
        }
        // The next state becomes the current one.
        mesh.chunk_bounds = bounds;
        mesh.pos_next = std::mem::replace(&mut mesh.pos, next_pos);
        mesh.vel_next = std::mem::replace(&mut mesh.vel, next_vel);
    }
    // The chunks measured their boxes; one chunk's caller measures its own.
    mesh.bounds_fresh = substeps > 0 && split.is_some();
}

/// The box around the chunks' boxes.
fn mesh_bounds(chunks: &[[Vec3A; 2]]) -> [Vec3A; 2] {
    chunks.iter().fold(
        [Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)],
        |[lo, hi], [l, h]| [lo.min(*l), hi.max(*h)],
    )
}

/// What every particle's update in one substep of [`spring_pass`] shares.
struct Substep<'a> {
    p: &'a super::params::MeshParams,
    forces: &'a Forces,
    ellipsoids: &'a [EllipsoidFrame],
    gravity: Vec3A,
    wind_dir: Vec3A,
    wind: bool,
    /// The wind's velocity when it has no gusts.
    steady_wind: Option<Vec3A>,
    distance: DistanceMode,
    integrator: particles::Integrator,
    /// Substep length, seconds.
    h: f32,
    /// Time of the substep, seconds (for gusts).
    ts: f32,
}

impl Substep<'_> {
    /// One chunk of the substep: the particles from `first` on, as many as `force` holds.
    /// Sums its springs' forces onto them, then moves each from `mesh`'s state into
    /// `next`. Returns the box around its colliding particles' new positions.
    fn chunk(
        &self,
        mesh: &ParticleMesh,
        first: usize,
        (force, next_pos, next_vel): (&mut [Vec3A], &mut [Vec3A], &mut [Vec3A]),
    ) -> [Vec3A; 2] {
        let k = first / mesh.chunk_len.max(1);
        let springs = mesh.chunk_start[k] as usize..mesh.chunk_start[k + 1] as usize;
        force.fill(Vec3A::ZERO);
        let (pos, vel) = (&mesh.pos, &mesh.vel);
        // Hooke along the axis plus viscous damping of the whole relative velocity, which
        // keeps the stability bound of `stable_substep` valid for every mode; in spring
        // order, onto the ends in this chunk.
        let chunk_springs = (
            &mesh.chunk_ends[springs.clone()],
            &mesh.chunk_rest[springs.clone()],
            &mesh.chunk_k[springs.clone()],
            if mesh.chunk_undamped {
                &[][..]
            } else {
                &mesh.chunk_c[springs]
            },
        );
        if mesh.chunk_undamped {
            particles::add_undamped_spring_forces(chunk_springs, (pos, vel), first, force);
        } else {
            particles::add_spring_forces(chunk_springs, (pos, vel), first, force);
        }
        let mut lo = Vec3A::splat(f32::INFINITY);
        let mut hi = Vec3A::splat(f32::NEG_INFINITY);
        for (j, ((f, p), v)) in force.iter().zip(next_pos).zip(next_vel).enumerate() {
            let i = first + j;
            (*p, *v) = (pos[i], vel[i]);
            self.update(mesh, i, *f, p, v);
            // `collide`: the dynamic particles not buried.
            if mesh.behaviour[i] != Behaviour::Geometric && !mesh.is_buried[i] {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
        }
        [lo, hi]
    }

    /// Integrates particle `i` of `mesh` under its spring force `spring` with the forces of
    /// its behaviour, from `pos` and `vel` (which start as its state in `mesh`).
    #[inline(always)]
    fn update(
        &self,
        mesh: &ParticleMesh,
        i: usize,
        spring: Vec3A,
        pos: &mut Vec3A,
        vel: &mut Vec3A,
    ) {
        match mesh.behaviour[i] {
            Behaviour::Free => self.free(mesh, i, spring, pos, vel),
            Behaviour::Sticky => self.sticky(mesh, i, spring, pos, vel),
            Behaviour::Geometric => {}
        }
    }

    /// [`Substep::update`] of a free particle: gravity, the goal pull and the wind.
    #[inline(always)]
    fn free(&self, mesh: &ParticleMesh, i: usize, spring: Vec3A, pos: &mut Vec3A, vel: &mut Vec3A) {
        let p = self.p;
        let v = *vel;
        let m = mesh.mass[i];
        let mut f = spring - v * (p.drag * m);
        // The goal pull is left out where it is zero, not added as nothing: the target
        // need not be read.
        f += if p.attract != 0.0 {
            self.gravity * m + (mesh.target[i] - *pos) * p.attract
        } else {
            self.gravity * m
        };
        if self.wind {
            let w = match self.steady_wind {
                Some(w) => w,
                None => wind_velocity(self.forces, self.wind_dir, *pos, self.ts),
            };
            let rel = w - v;
            let n = mesh.normals[i];
            let normal_part = n * rel.dot(n);
            f += (normal_part + (rel - normal_part) * 0.1) * p.wind_drag;
        }
        let a = f * mesh.inv_mass[i];
        particles::integrate(self.integrator, pos, vel, a, self.h);
    }

    /// [`Substep::update`] of a sticky particle: the distance force and the hold.
    #[inline(always)]
    fn sticky(
        &self,
        mesh: &ParticleMesh,
        i: usize,
        spring: Vec3A,
        pos: &mut Vec3A,
        vel: &mut Vec3A,
    ) {
        let p = self.p;
        let v = *vel;
        let m = mesh.mass[i];
        let mut f = spring - v * (p.drag * m);
        let to_target = mesh.target[i] - *pos;
        let e = &self.ellipsoids[mesh.parent[i] as usize];
        let (d, n) = distance_and_normal(e, *pos, self.distance);
        let err = d - (mesh.rest_distance[i] + p.rest_offset);
        f -= n * (p.distance_stiffness * err + p.distance_damping * v.dot(n));
        f += hold_force(to_target, v, n, p.hold, m);
        let a = f * mesh.inv_mass[i];
        particles::integrate(self.integrator, pos, vel, a, self.h);
    }
}

/// The hold of a sticky particle (newtons): a pull of `hold` N/m towards its skinned
/// target, `to_target` away, and a critically damped brake on its velocity `v` along the
/// body, whose outward normal there is `n`; `m` is its mass (kg). The distance force keeps
/// the particle off the body; the hold keeps it in its place along the body, since with the
/// springs undamped nothing else stops a sticky particle swinging round a limb. It never
/// pulls into the body: the skinned target of a crease (a hip in a deep squat) lies inside
/// it, and a pull towards it there drew the skin and the trousers into the crease, pinching
/// the blouse's hem 5.4 mm behind the trousers. It still lifts a particle towards its place
/// (a blouse's shoulders, whose distance force is weak, sank onto the skin without).
#[inline]
pub fn hold_force(to_target: Vec3A, v: Vec3A, n: Vec3A, hold: f32, m: f32) -> Vec3A {
    let along = v - n * v.dot(n);
    let slip = to_target - n * to_target.dot(n).min(0.0);
    slip * hold - along * (2.0 * (hold * m).sqrt())
}

/// Applies the long-range attachments (see `ParticleMesh::tether_particle`): a tethered
/// particle farther from its anchor than the path between them at rest, stretched by
/// `max_stretch`, is pulled back to that distance, and its velocity away from the anchor is
/// removed. The anchor is held where it is, as the skeleton holds it. The particles moved
/// are left in `touched` (each once: a particle has one tether).
pub fn limit_tethers(mesh: &mut ParticleMesh) {
    mesh.touched.clear();
    let Some(max) = mesh.params.max_stretch else {
        return;
    };
    for k in 0..mesh.tether_particle.len() {
        let i = mesh.tether_particle[k] as usize;
        let a = mesh.tether_anchor[k] as usize;
        let limit = mesh.tether_length[k] * max;
        let d = mesh.pos[i] - mesh.pos[a];
        let len2 = d.length_squared();
        if len2 <= limit * limit {
            continue;
        }
        let len = len2.sqrt();
        let dir = d / len;
        mesh.pos[i] = mesh.pos[a] + dir * limit;
        let away = (mesh.vel[i] - mesh.vel[a]).dot(dir);
        if away > 0.0 {
            mesh.vel[i] -= dir * away;
        }
        mesh.touched.push(i as u32);
    }
}

/// One Gauss-Seidel pass of Provot's strain limiting: each structural spring stretched past
/// `max_stretch` is shortened back to the limit, its ends moving in proportion to their
/// inverse masses (so a pinned end stays put), and the part of their relative velocity that
/// would stretch it again is removed (an inelastic impulse, so limiting only ever takes
/// energy out). Gauss-Seidel rather than Jacobi because a correction reaches the next
/// spring within the same pass.
///
/// With `full`, every structural spring is checked; otherwise only the springs of the
/// particles the previous pass moved, since no other spring can have changed. A frame's
/// passes after the first therefore cost as much as the stretch there is to mend, not the
/// size of the mesh. The particles this pass moves are left in `touched`. Returns how many
/// the square of the worst ratio of length to limit it found (0 when it mended nothing);
/// another pass is called for while that is over [`particles::STRAIN_BUSY2`] and falling.
pub fn limit_strain(mesh: &mut ParticleMesh, full: bool) -> f32 {
    let Some(max) = mesh.params.max_stretch else {
        mesh.touched.clear();
        return 0.0;
    };
    // Stamps mark what this pass has seen without clearing a per-particle array.
    mesh.stamp = mesh.stamp.wrapping_add(2);
    if mesh.stamp < 2 {
        mesh.particle_stamp.fill(0);
        mesh.spring_stamp.fill(0);
        mesh.stamp = 2;
    }
    let (seen, moved) = (mesh.stamp, mesh.stamp + 1);
    let m = &mut *mesh;
    // The particles the last pass moved; this pass fills `touched` anew.
    std::mem::swap(&mut m.todo, &mut m.touched);
    m.touched.clear();
    let mut mender = Mender {
        pos: &mut m.pos,
        vel: &mut m.vel,
        inv_mass: &m.inv_mass,
        stamp: &mut m.particle_stamp,
        touched: &mut m.touched,
        moved,
        max,
        worst: 0.0,
    };
    let (springs, rest) = (&m.springs, &m.spring_rest);
    if full {
        let n = m.structural_springs;
        for (&ends, &r) in springs[..n].iter().zip(&rest[..n]) {
            mender.mend(ends, r);
        }
    } else {
        // The springs of the last pass's particles, each once, mended as they are found.
        let (start, list) = (&m.spring_start[..], &m.particle_springs[..]);
        let ends = &m.particle_spring_ends[..];
        let spring_stamp = &mut m.spring_stamp[..];
        for &i in &m.todo {
            let row = start[i as usize] as usize..start[i as usize + 1] as usize;
            for (&k, &(e, r)) in list[row.clone()].iter().zip(&ends[row]) {
                let k = k as usize;
                if spring_stamp[k] != seen {
                    spring_stamp[k] = seen;
                    mender.mend(e, r);
                }
            }
        }
    }
    mender.worst
}

/// The arrays one strain-limiting pass reads and writes, borrowed apart so the loop keeps
/// them in registers, and the worst squared ratio to the limit it has mended.
struct Mender<'a> {
    pos: &'a mut [Vec3A],
    vel: &'a mut [Vec3A],
    inv_mass: &'a [f32],
    stamp: &'a mut [u32],
    touched: &'a mut Vec<u32>,
    moved: u32,
    max: f32,
    worst: f32,
}

impl Mender<'_> {
    /// Mends the spring between `ends` of rest length `rest` (metres) if it is stretched
    /// past the limit (see [`particles::mend_spring`]).
    #[inline(always)]
    fn mend(&mut self, [a, b]: [u32; 2], rest: f32) {
        let (a, b) = (a as usize, b as usize);
        let over2 =
            particles::mend_spring(self.pos, self.vel, self.inv_mass, (a, b), rest * self.max);
        // Only a mended spring has a ratio (a NaN one is skipped, as `max` would).
        if over2 > 0.0 {
            self.worst = self.worst.max(over2);
            for p in [a, b] {
                if self.stamp[p] != self.moved {
                    self.stamp[p] = self.moved;
                    self.touched.push(p as u32);
                }
            }
        }
    }
}

/// Projects a point out of one ellipsoid inflated by `offset`; returns the corrected point and
/// outward normal when it was inside ([`particles::project_point`]).
#[inline]
fn project_out(
    e: &EllipsoidFrame,
    offset: f32,
    p: Vec3A,
    mode: DistanceMode,
) -> Option<(Vec3A, Vec3A)> {
    particles::project_point(e, offset, p, mode)
}

/// Step (3): projects every non-geometric particle that penetrates an ellipsoid back to its
/// surface and removes the inward part of its velocity. With [`ProjectionMode::All`], out of
/// the body's whole field (see [`ProjectionMode::All`]).
///
/// Split across `workers` like [`spring_pass`]: each particle's projection reads only its
/// own state.
pub fn project(
    mesh: &mut ParticleMesh,
    ellipsoids: &[EllipsoidFrame],
    mode: ProjectionMode,
    distance: DistanceMode,
    workers: &Workers,
) {
    let field = mode == ProjectionMode::All;
    let fresh = std::mem::take(&mut mesh.bounds_fresh);
    if field {
        let bounds = fresh.then(|| mesh_bounds(&mesh.chunk_bounds));
        gather_near(mesh, ellipsoids, bounds);
    }
    let mut pos = std::mem::take(&mut mesh.pos);
    let mut vel = std::mem::take(&mut mesh.vel);
    let ro: &ParticleMesh = mesh;
    // Blocks' boxes only where they pay, whatever the threads: the parts a particle sees
    // must not depend on how the mesh is split.
    let cull = field && pos.len() >= CULL_MIN;
    let blocks = Blocks {
        ellipsoids,
        field,
        cull,
        distance,
    };
    let block =
        |first: usize, pos: &mut [Vec3A], vel: &mut [Vec3A]| blocks.project(ro, first, pos, vel);
    match workers.chunk_len(pos.len()).filter(|_| workers.parallel()) {
        // A mesh too small to be worth blocks: every near part for every particle, from
        // the list of those that collide.
        None if !cull => {
            for &i in &ro.collide {
                let i = i as usize;
                let (p, v) = (&mut pos[i], &mut vel[i]);
                if field {
                    project_field::<false>(
                        ro,
                        i,
                        (p, v),
                        (ellipsoids, u64::MAX),
                        distance,
                        f32::INFINITY,
                    );
                } else {
                    let e = &ellipsoids[ro.parent[i] as usize];
                    project_parent(e, ro.shell[i], distance, p, v);
                }
            }
        }
        None => {
            for (k, (p, v)) in pos
                .chunks_mut(PROJECTION_BLOCK)
                .zip(vel.chunks_mut(PROJECTION_BLOCK))
                .enumerate()
            {
                block(k * PROJECTION_BLOCK, p, v);
            }
        }
        Some(_) => {
            use rayon::prelude::*;
            workers.install(|| {
                pos.par_chunks_mut(PROJECTION_BLOCK)
                    .zip(vel.par_chunks_mut(PROJECTION_BLOCK))
                    .enumerate()
                    .for_each(|(k, (p, v))| block(k * PROJECTION_BLOCK, p, v))
            });
        }
    }
    mesh.pos = pos;
    mesh.vel = vel;
}

/// How [`project`] treats one block of particles.
struct Blocks<'a> {
    ellipsoids: &'a [EllipsoidFrame],
    /// Out of the whole field ([`ProjectionMode::All`]), not the parent alone.
    field: bool,
    /// Each block sees only the near parts that reach its box.
    cull: bool,
    distance: DistanceMode,
}

impl Blocks<'_> {
    /// Projects the block of `mesh`'s particles from `first` on, whose positions and
    /// velocities are `pos` and `vel`.
    #[inline]
    fn project(&self, ro: &ParticleMesh, first: usize, pos: &mut [Vec3A], vel: &mut [Vec3A]) {
        let (ellipsoids, distance, cull) = (self.ellipsoids, self.distance, self.cull);
        let collides = |i: usize| ro.behaviour[i] != Behaviour::Geometric && !ro.is_buried[i];
        // Blocks of nearby particles (a mesh's vertices are numbered along its surface) see
        // only the parts that can reach their box.
        let mask = if cull {
            let mut lo = Vec3A::splat(f32::INFINITY);
            let mut hi = Vec3A::splat(f32::NEG_INFINITY);
            for (j, p) in pos.iter().enumerate() {
                if collides(first + j) {
                    lo = lo.min(*p);
                    hi = hi.max(*p);
                }
            }
            near_mask(ro, lo, hi)
        } else {
            u64::MAX
        };
        // No part reaches the block's box (cloth hanging clear of the body): no particle
        // in it can be inside.
        if cull && mask == 0 {
            return;
        }
        for (j, (p, v)) in pos.iter_mut().zip(vel.iter_mut()).enumerate() {
            let i = first + j;
            if !collides(i) {
                continue;
            }
            // A particle no sphere of the box's parts holds is not projected: passed over
            // before anything else of it is read.
            if cull && held_spheres(ro, *p) & mask == 0 {
                continue;
            }
            if self.field {
                project_field::<true>(ro, i, (p, v), (ellipsoids, mask), distance, f32::INFINITY);
            } else {
                let e = &ellipsoids[ro.parent[i] as usize];
                project_parent(e, ro.shell[i], distance, p, v);
            }
        }
    }
}

/// Particles a block of the projection's broad phase holds.
const PROJECTION_BLOCK: usize = 256;
/// Fewest particles a mesh is projected in blocks for: a garment's parts are all near all
/// of it, and the blocks' boxes would cost more than they save. Below it the parts are
/// every near part, as a split mesh never is (it has at least twice `min_chunk`).
const CULL_MIN: usize = 2048;

/// The near-list entries (bit `j` for entry `j`; entries past 63 share bit 63) whose
/// spheres reach the box `lo..hi`: no particle in the box is reached by any other.
fn near_mask(mesh: &ParticleMesh, lo: Vec3A, hi: Vec3A) -> u64 {
    let mut mask = 0u64;
    for (j, s) in mesh.near_spheres.iter().enumerate() {
        let c = Vec3A::from(s.truncate());
        let gap = (lo - c).max(c - hi).max(Vec3A::ZERO);
        if gap.length_squared() < s.w {
            mask |= 1u64 << j.min(63);
        }
    }
    mask
}

/// Projects the particles the last strain-limiting pass moved (see [`limit_strain`]),
/// against the ellipsoids the frame's [`project`] gathered.
/// Each particle's shell is cut to `max_shell` metres (0 projects onto the surfaces alone).
pub fn project_touched(
    mesh: &mut ParticleMesh,
    ellipsoids: &[EllipsoidFrame],
    mode: ProjectionMode,
    distance: DistanceMode,
    max_shell: f32,
) {
    if mode != ProjectionMode::All {
        for &i in &mesh.touched {
            let i = i as usize;
            if mesh.inv_mass[i] > 0.0 && !mesh.is_buried[i] {
                let e = &ellipsoids[mesh.parent[i] as usize];
                let offset = mesh.shell[i].min(max_shell);
                project_parent(e, offset, distance, &mut mesh.pos[i], &mut mesh.vel[i]);
            }
        }
        return;
    }
    let mut pos = std::mem::take(&mut mesh.pos);
    let mut vel = std::mem::take(&mut mesh.vel);
    for &i in &mesh.touched {
        let i = i as usize;
        if mesh.inv_mass[i] > 0.0 && !mesh.is_buried[i] {
            project_field::<false>(
                mesh,
                i,
                (&mut pos[i], &mut vel[i]),
                (ellipsoids, u64::MAX),
                distance,
                max_shell,
            );
        }
    }
    mesh.pos = pos;
    mesh.vel = vel;
}

/// Projection of a particle at `pos` moving at `vel` out of its parent ellipsoid `e` alone,
/// inflated by `offset` metres: moved onto its surface, and the inward part of its velocity
/// removed.
#[inline(always)]
fn project_parent(
    e: &EllipsoidFrame,
    offset: f32,
    distance: DistanceMode,
    pos: &mut Vec3A,
    vel: &mut Vec3A,
) {
    if let Some((c, n)) = project_out(e, offset, *pos, distance) {
        *pos = c;
        let vn = vel.dot(n);
        if vn < 0.0 {
            *vel -= n * vn;
        }
    }
}

/// Projection of colliding particle `i`, at `pos` moving at `vel` (held outside `mesh`),
/// out of the body's whole field ([`ProjectionMode::All`]), with its field shell cut to
/// `max_shell` metres.
#[inline]
fn project_field<const CULL: bool>(
    mesh: &ParticleMesh,
    i: usize,
    (pos, vel): (&mut Vec3A, &mut Vec3A),
    (ellipsoids, mask): (&[EllipsoidFrame], u64),
    distance: DistanceMode,
    max_shell: f32,
) {
    let offset = mesh.field_shell[i].min(max_shell);
    // Sticky particles too are kept out of every part, except those they lie in at rest
    // (skin at a joint lies inside the next part, and the distance force holds it there):
    // a waistband held off the pelvis must not sink into the belly.
    let sticky = mesh.behaviour[i] != Behaviour::Free;
    // Out of the smooth union of the near parts (see `geometry::field`), by Newton
    // steps along its gradient: the level distance is first-order, so a step lands within
    // a fraction of a millimetre of the surface and a second one on it.
    let parent = mesh.parent[i];
    let start = *pos;
    // The first evaluation looks only at the parts whose spheres hold the particle; after a
    // step, at every near part that reaches its block (`mask`).
    let mut spheres = touches_field::<CULL>(mesh, i, start, (ellipsoids, mask), sticky, parent);
    if spheres == 0 {
        return;
    }
    let mut p = start;
    // The best point reached: a step that goes deeper (cloth in a gap between two parts
    // that do not meet at a joint, a hand against the hip, has no way out) is taken back,
    // and the cloth stays pinched there, as real cloth does.
    let mut best = (f32::NEG_INFINITY, start, Vec3A::ZERO);
    let (mut converged, mut deeper) = (false, false);
    for _ in 0..FIELD_STEPS {
        let (f, n) = field_at(mesh, i, p, ellipsoids, (distance, spheres), sticky, parent);
        // After a step, every part that can reach the block (a step is a few millimetres).
        spheres = if CULL { mask } else { u64::MAX };
        if f <= best.0 {
            deeper = true;
            break;
        }
        best = (f, p, n);
        let depth = offset - f;
        if depth.is_nan() || depth <= FIELD_TOLERANCE_M {
            converged = true;
            break;
        }
        p += n * depth;
    }
    let (_, mut p, mut n) = best;
    // Not out, it is at least kept out of the part it lies on, whatever else is there, with
    // its own shell (not the one cut to the field). Pinched (a step went deeper), from
    // where it was, as the steps through the pinch lead nowhere: taken from where they left
    // it, a hem particle pinched between thigh and belly in the forward-Euler squat ended
    // 5 mm inside the thigh and tore its spring to 1.57. Out of steps, from the best point.
    if !converged {
        if deeper {
            (p, n) = (start, Vec3A::ZERO);
        }
        let own = mesh.shell[i].min(max_shell);
        if let Some((c, cn)) = project_out(&ellipsoids[parent as usize], own, p, distance) {
            (p, n) = (c, cn);
        }
    }
    if p != start {
        *pos = p;
        let vn = vel.dot(n);
        if vn < 0.0 {
            *vel -= n * vn;
        }
    }
}

/// Whether particle `i` at `p` lies where the field can be below its shell: inside some
/// near part scaled by its `touch` radius (see `near_entry`). Most particles of a garment
/// are not, and this costs what a plain inside test does. Returns the near-list entries
/// whose bounding spheres hold the particle (bit `j` for entry `j`; entries past 63 share
/// bit 63), or 0 when it does not touch the field.
#[inline]
fn touches_field<const CULL: bool>(
    mesh: &ParticleMesh,
    i: usize,
    p: Vec3A,
    (ellipsoids, mask): (&[EllipsoidFrame], u64),
    sticky: bool,
    parent: u32,
) -> u64 {
    let mut spheres = 0u64;
    let mut touch = false;
    // Outside the mask (the box of the particle's block), no sphere can hold it.
    let candidates = held_spheres(mesh, p) & if CULL { mask } else { u64::MAX };
    for j in entries(candidates, mesh.near_ids.len()) {
        let (s, k, inv_r) = (
            &mesh.near_spheres[j],
            mesh.near_ids[j],
            mesh.near_inv_radii[j],
        );
        if !reaches(mesh, i, p, (s, k), sticky, parent) {
            continue;
        }
        spheres |= 1u64 << j.min(63);
        if !touch {
            let q = ellipsoids[k as usize].to_local(p);
            touch = (q * Vec3A::from(inv_r.truncate())).length_squared() < inv_r.w;
        }
    }
    if touch {
        spheres
    } else {
        0
    }
}

/// The near-list entries (of `len`) that `mask` holds, in order: entry `j` for bit `j`,
/// and every entry past 63 for bit 63, which they share.
#[inline(always)]
fn entries(mask: u64, len: usize) -> impl Iterator<Item = usize> {
    let (low, tail) = if len > 64 {
        let tail = if mask >> 63 != 0 { 63..len } else { 0..0 };
        (mask & !(1u64 << 63), tail)
    } else {
        let within = if len == 64 {
            u64::MAX
        } else {
            (1u64 << len) - 1
        };
        (mask & within, 0..0)
    };
    let mut bits = low;
    std::iter::from_fn(move || {
        (bits != 0).then(|| {
            let j = bits.trailing_zeros() as usize;
            bits &= bits - 1;
            j
        })
    })
    .chain(tail)
}

/// Whether near part `k`, of bounding sphere `s` (centre, squared radius of its reach),
/// can reach particle `i` at `p`: the sphere holds it, and it is not, for a sticky
/// particle, a part other than its parent that it lay in at rest.
#[inline(always)]
fn reaches(
    mesh: &ParticleMesh,
    i: usize,
    p: Vec3A,
    (s, k): (&glam::Vec4, u32),
    sticky: bool,
    parent: u32,
) -> bool {
    (p - Vec3A::from(s.truncate())).length_squared() < s.w
        && !(sticky && k != parent && k < 64 && mesh.rest_inside[i] & (1 << k) != 0)
}

/// The body's field at `p` as particle `i` meets it, and its outward unit normal: the
/// smooth union of the near parts (see [`crate::geometry::field`]), blended only where two
/// parts meet at a joint; parts that merely lie close (a forearm beside the hip) keep the
/// hard minimum, or the blend would fill the gap between them. A sticky particle ignores
/// the parts it lay in at rest, other than its parent.
#[inline]
fn field_at(
    mesh: &ParticleMesh,
    i: usize,
    p: Vec3A,
    ellipsoids: &[EllipsoidFrame],
    (distance, spheres): (DistanceMode, u64),
    sticky: bool,
    parent: u32,
) -> (f32, Vec3A) {
    let mut acc = (f32::INFINITY, Vec3A::ZERO);
    let mut near = 0u64;
    let mut nearest = f32::INFINITY;
    let held = held_spheres(mesh, p);
    for j in entries(spheres & held, mesh.near_ids.len()) {
        let (s, k, inv_r) = (
            &mesh.near_spheres[j],
            mesh.near_ids[j],
            mesh.near_inv_radii[j],
        );
        // Cheap rejects: the sphere of the part's reach (its test above, four spheres at a
        // time, leaves only those that hold the point), then the scaled inside test
        // without a divide.
        if !reaches(mesh, i, p, (s, k), sticky, parent) {
            continue;
        }
        let e = &ellipsoids[k as usize];
        let q = e.to_local(p);
        if (q * Vec3A::from(inv_r.truncate())).length_squared() >= 1.0 {
            continue;
        }
        let (dk, nk) = match distance {
            DistanceMode::Fast => local_level_and_normal(q, e.radii, e.inv_radii),
            DistanceMode::Exact => {
                let (d, c) = local_closest_point(q, e.radii);
                (d, local_normal(c, e.radii))
            }
        };
        let nk = e.rot * nk;
        nearest = nearest.min(dk);
        let (own, neighbours) = mesh.crease[k as usize];
        if near & own != 0 {
            acc = field::smooth_union(acc, dk, nk, FIELD_BLEND_M);
        } else if dk < acc.0 {
            acc = (dk, nk);
        }
        if dk <= acc.0 + 0.25 * FIELD_BLEND_M {
            near = neighbours;
        }
    }
    // Where three parts meet (chest, shoulder and upper arm) the blends add up; the fillet
    // is kept within `FIELD_DEPTH` of the nearest part.
    (
        acc.0.max(nearest - FIELD_DEPTH * FIELD_BLEND_M),
        acc.1.normalize_or_zero(),
    )
}

/// How far below the nearest part the field may lie, as a share of the blend: two parts
/// meeting at a joint bring it a quarter of the blend below, three up to a half.
const FIELD_DEPTH: f32 = 0.5;

/// Blend radius (metres) of the smooth union that `ProjectionMode::All` projects out of.
pub const FIELD_BLEND_M: f32 = 0.02;
/// Newton steps of a projection onto the smooth union, and the depth (metres) it stops at.
const FIELD_STEPS: usize = 4;
const FIELD_TOLERANCE_M: f32 = 1e-5;

/// Broad phase for projection against every ellipsoid: keeps the ellipsoids whose inflated
/// bounding spheres overlap the box around the mesh's dynamic particles, as compact spheres
/// the per-particle loop can reject against quickly.
fn gather_near(mesh: &mut ParticleMesh, ellipsoids: &[EllipsoidFrame], bounds: Option<[Vec3A; 2]>) {
    // The box around the colliding particles: the spring pass's, or measured here.
    let [lo, hi] = bounds.unwrap_or_else(|| {
        mesh.collide.iter().fold(
            [Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY)],
            |[lo, hi], &i| {
                let p = mesh.pos[i as usize];
                [lo.min(p), hi.max(p)]
            },
        )
    });
    mesh.near_spheres.clear();
    mesh.near_ids.clear();
    mesh.near_inv_radii.clear();
    for (k, e) in ellipsoids.iter().enumerate() {
        let (sphere, inv_radii) = near_entry(e, mesh.collision_offset);
        // Distance from the sphere's centre to the box, per axis.
        let gap = (lo - e.center).max(e.center - hi).max(Vec3A::ZERO);
        if gap.length_squared() < sphere.w {
            mesh.near_spheres.push(sphere);
            mesh.near_ids.push(k as u32);
            mesh.near_inv_radii.push(inv_radii);
        }
    }
    sphere_lanes(&mesh.near_spheres, &mut mesh.near_lanes);
}

/// The near-list entries whose bounding spheres hold `p` (bit `j` for entry `j`), four
/// spheres at a time from `near_lanes` (see [`lanes_holding`]). With more than 64 entries
/// every bit is set, and the per-entry test decides.
#[inline(always)]
fn held_spheres(mesh: &ParticleMesh, p: Vec3A) -> u64 {
    if mesh.near_spheres.len() > 64 {
        return u64::MAX;
    }
    lanes_holding(&mesh.near_lanes, p)
}

/// The spheres of `lanes` (see [`sphere_lanes`]; at most 64) that hold `p`, bit `j` for
/// sphere `j`: the same comparisons, to the bit, as `(p - centre).length_squared() < r²`
/// one sphere at a time.
#[inline(always)]
fn lanes_holding(lanes: &[[glam::Vec4; 4]], p: Vec3A) -> u64 {
    use glam::Vec4;
    let (x, y, z) = (Vec4::splat(p.x), Vec4::splat(p.y), Vec4::splat(p.z));
    let mut held = 0u64;
    for (g, [cx, cy, cz, r2]) in lanes.iter().enumerate().take(16) {
        let (dx, dy, dz) = (x - *cx, y - *cy, z - *cz);
        // As `length_squared`: (x² + y²) + z².
        let d2 = dx * dx + dy * dy + dz * dz;
        held |= u64::from(d2.cmplt(*r2).bitmask()) << (4 * g);
    }
    held
}

/// `spheres` (centre, squared radius) four to a group in `lanes`, as the centres' x, y, z
/// and the squared radii; the lanes past the last sphere hold no point (a squared radius
/// of −∞).
fn sphere_lanes(spheres: &[glam::Vec4], lanes: &mut Vec<[glam::Vec4; 4]>) {
    use glam::Vec4;
    lanes.clear();
    for group in spheres.chunks(4) {
        let mut g = [Vec4::ZERO, Vec4::ZERO, Vec4::ZERO, Vec4::NEG_INFINITY];
        for (l, s) in group.iter().enumerate() {
            g[0][l] = s.x;
            g[1][l] = s.y;
            g[2][l] = s.z;
            g[3][l] = s.w;
        }
        lanes.push(g);
    }
}

/// The broad-phase entry of one ellipsoid for a mesh of collision offset `offset`: its
/// bounding sphere (centre, squared radius: the part's reach, its shell and the blend) and
/// reciprocal radii for the inside test. Every point within the shell and the blend of the
/// part lies inside the part scaled by `grow` (its shortest semi-axis grown by that much).
/// The reciprocal radii's `w` is the square of the scaled radius, on the same scale, within
/// which the part can bring the field below the shell at all (the field lies at most
/// `FIELD_DEPTH` of the blend below the nearest part): outside it for every part, a particle
/// is not pushed, and the field need not be evaluated.
fn near_entry(e: &EllipsoidFrame, offset: f32) -> (glam::Vec4, glam::Vec4) {
    let offset = offset.max(0.0);
    let grow = 1.0 + (offset + FIELD_BLEND_M) / e.radii.min_element();
    let touch = (1.0 + (offset + FIELD_DEPTH * FIELD_BLEND_M) / e.radii.min_element()) / grow;
    // Every point truly within the reach of the part lies in this sphere. (The level
    // distance can be below the true one far from the surface, so a point outside it can
    // have a level distance within the reach; the part is rightly left out there.)
    let r = e.max_radius + offset + FIELD_BLEND_M;
    (
        e.center.extend(r * r),
        (Vec3A::ONE / (e.radii * grow)).extend(touch * touch),
    )
}

/// The field at each particle's rest position as [`project`] meets it with
/// [`ProjectionMode::All`] (a sticky particle by its own rules), given the ellipsoids at
/// rest, with the fast distance whatever the solver's. A particle in a crease lies up to
/// `FIELD_DEPTH` of the blend inside the smooth union, and its shell is cut to this so the
/// first projection does not throw it out.
pub fn rest_field(mesh: &mut ParticleMesh, ellipsoids: &[EllipsoidFrame]) -> Vec<f32> {
    mesh.near_spheres.clear();
    mesh.near_ids.clear();
    mesh.near_inv_radii.clear();
    for (k, e) in ellipsoids.iter().enumerate() {
        let (sphere, inv_radii) = near_entry(e, mesh.collision_offset);
        mesh.near_spheres.push(sphere);
        mesh.near_ids.push(k as u32);
        mesh.near_inv_radii.push(inv_radii);
    }
    sphere_lanes(&mesh.near_spheres, &mut mesh.near_lanes);
    (0..mesh.len())
        .map(|i| {
            let sticky = mesh.requested[i] == Behaviour::Sticky;
            let p = mesh.rest[i];
            let parent = mesh.parent[i];
            field_at(
                mesh,
                i,
                p,
                ellipsoids,
                (DistanceMode::Fast, u64::MAX),
                sticky,
                parent,
            )
            .0
        })
        .collect()
}

pub use crate::particles::{MAX_DRIFT_M, MAX_SPEED_M_S};

/// Replaces non-finite or blown-up particles (farther than [`MAX_DRIFT_M`] from their target
/// or faster than [`MAX_SPEED_M_S`]) by their geometric target at rest, so one bad value
/// cannot spread through the springs. Returns how many were replaced.
pub fn repair_nonfinite(mesh: &mut ParticleMesh) -> u32 {
    let mut bad = 0;
    for i in 0..mesh.len() {
        if particles::needs_repair(mesh.pos[i], mesh.vel[i], mesh.target[i]) {
            mesh.pos[i] = mesh.target[i];
            mesh.vel[i] = Vec3A::ZERO;
            bad += 1;
        }
    }
    bad
}

/// Largest penetration (metres) of a colliding particle (dynamic and not buried, see
/// [`ParticleMesh::collide`]) into its parent ellipsoid, beyond the depth it was modelled
/// at: a particle made a millimetre inside the body is not a collision that failed.
pub fn max_penetration(mesh: &ParticleMesh, ellipsoids: &[EllipsoidFrame]) -> f32 {
    let mut worst = 0.0f32;
    for &i in &mesh.collide {
        let i = i as usize;
        let e = &ellipsoids[mesh.parent[i] as usize];
        // The surface it was modelled on: the ellipsoid, shrunk by a negative shell.
        let radii = e.radii + Vec3A::splat(mesh.shell[i].min(0.0));
        worst = worst.max(-local_fast_distance(e.to_local(mesh.pos[i]), radii));
    }
    worst
}

/// Largest structural spring stretch ratio (length / rest), of the springs with a dynamic
/// end: one between two geometric particles stretches as the skinning does, whatever the
/// simulation.
pub fn max_stretch(mesh: &ParticleMesh) -> f32 {
    let mut worst = 0.0f32;
    for k in 0..mesh.structural_springs {
        let [a, b] = mesh.springs[k];
        let rest = mesh.spring_rest[k];
        if rest > 0.0 && mesh.inv_mass[a as usize] + mesh.inv_mass[b as usize] > 0.0 {
            worst = worst.max(mesh.pos[a as usize].distance(mesh.pos[b as usize]) / rest);
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3A, b: Vec3A) -> bool {
        a.distance(b) < 1e-6
    }

    /// Spheres tested four at a time give the bits of testing them one at a time, for
    /// every count up to 64 (padded groups among them), with points on and near the
    /// spheres' surfaces, where the rounding decides.
    #[test]
    fn spheres_tested_four_at_a_time_hold_what_one_at_a_time_do() {
        let mut seed = 3u32;
        let mut next = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32 - 0.5
        };
        let mut lanes = Vec::new();
        for count in 1..=64usize {
            let spheres: Vec<glam::Vec4> = (0..count)
                .map(|_| glam::Vec4::new(next(), next(), next(), 0.01 + next().abs() * 0.1))
                .collect();
            sphere_lanes(&spheres, &mut lanes);
            assert_eq!(lanes.len(), count.div_ceil(4));
            let mut held_some = false;
            for k in 0..200 {
                // Half the points on a sphere's surface, as near as f32 rounding puts them.
                let s = spheres[k % count];
                let dir = Vec3A::new(next(), next(), next()).normalize_or(Vec3A::X);
                let p = if k % 2 == 0 {
                    Vec3A::from(s.truncate()) + dir * s.w.sqrt()
                } else {
                    Vec3A::new(next(), next(), next())
                };
                let one: u64 = spheres
                    .iter()
                    .enumerate()
                    .filter(|(_, s)| (p - Vec3A::from(s.truncate())).length_squared() < s.w)
                    .map(|(j, _)| 1u64 << j)
                    .sum();
                assert_eq!(lanes_holding(&lanes, p), one, "{count} spheres, point {p}");
                held_some |= one != 0;
            }
            assert!(held_some);
        }
    }

    #[test]
    fn the_hold_lifts_a_particle_but_never_pulls_it_into_the_body() {
        let n = Vec3A::Y;
        let (hold, m) = (2.0, 0.05);
        // At rest, target 1 cm inside the body and 2 cm along it: the slip alone, no inward pull.
        let f = hold_force(Vec3A::new(0.02, -0.01, 0.0), Vec3A::ZERO, n, hold, m);
        assert!(close(f, Vec3A::new(0.04, 0.0, 0.0)), "{f}");
        // Target 1 cm out and 2 cm along: pulled both ways, 2 N/m.
        let f = hold_force(Vec3A::new(0.02, 0.01, 0.0), Vec3A::ZERO, n, hold, m);
        assert!(close(f, Vec3A::new(0.04, 0.02, 0.0)), "{f}");
        // Moving along the body at 0.1 m/s on its target: braked by 2√(2·0.05) = 0.632 N·s/m;
        // moving outwards: not braked (the distance force has its own damping).
        let f = hold_force(Vec3A::ZERO, Vec3A::new(0.0, 0.0, 0.1), n, hold, m);
        assert!(
            close(f, Vec3A::new(0.0, 0.0, -0.1 * 2.0 * 0.1f32.sqrt())),
            "{f}"
        );
        let f = hold_force(Vec3A::ZERO, Vec3A::new(0.0, 0.1, 0.0), n, hold, m);
        assert!(close(f, Vec3A::ZERO), "{f}");
        // On a slanted body the same holds along its own normal.
        let n = Vec3A::new(1.0, 1.0, 0.0).normalize();
        let f = hold_force(-n * 0.01, Vec3A::ZERO, n, hold, m);
        assert!(close(f, Vec3A::ZERO), "{f}");
        // No hold, no force.
        let f = hold_force(Vec3A::new(0.3, -0.2, 0.1), Vec3A::ONE, n, 0.0, m);
        assert!(close(f, Vec3A::ZERO), "{f}");
    }
}
