//! The particle-spring core shared by body meshes ([`crate::sim`]) and the face
//! ([`crate::face`]): spring forces, integration, projection out of an inflated ellipsoid and
//! the blown-up test, as pure functions over structure-of-arrays slices indexed by `u32`.
//! Nothing here allocates. It depends on `glam` and [`crate::geometry`] only, so `sim` and
//! `face` both build on it without depending on each other.

use glam::Vec3A;
use serde::{Deserialize, Serialize};

use crate::geometry::ellipsoid::{local_closest_point, local_normal, local_radial_project};
use crate::geometry::EllipsoidFrame;

/// Time integrator for the spring pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Integrator {
    /// Forward (explicit) Euler, as in the paper: positions advance with the old velocity.
    ExplicitEuler,
    /// Semi-implicit (symplectic) Euler: velocity first, then positions with the new velocity.
    /// Stable for stiffer springs at the same step, so it is the default: a scene that names
    /// no integrator must not blow up.
    #[default]
    SemiImplicitEuler,
}

/// How distance to an ellipsoid is measured for the distance force and projection.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum DistanceMode {
    /// Radial distance along the ray from the centre (one square root, no iteration).
    #[default]
    Fast,
    /// Exact Euclidean distance and closest point (a bracketed root find).
    Exact,
}

/// Farthest a particle may be from its geometric target before it counts as blown up, in
/// metres: a skirt hem swings a metre at most.
pub const MAX_DRIFT_M: f32 = 5.0;
/// Fastest a particle may move before it counts as blown up, in m/s: a sprinter's hand
/// moves at about 20 m/s, cloth in a storm at 50.
pub const MAX_SPEED_M_S: f32 = 200.0;

/// Adds every spring's force to `force` (which the caller clears): Hooke along the axis plus
/// viscous damping of the whole relative velocity of its ends. Damping only along the axis
/// would leave the sideways modes of stretched springs undamped, and forward Euler amplifies
/// every undamped mode; damping the full relative velocity keeps a Gershgorin stability bound
/// (summed stiffness and summed damping per particle) valid for all of them. `rest`,
/// `stiffness` (N/m) and `damping` (N·s/m) hold one value per spring; springs shorter than
/// 1e-10 m have no direction and are skipped.
#[inline]
pub fn accumulate_springs(
    springs: &[[u32; 2]],
    rest: &[f32],
    stiffness: &[f32],
    damping: &[f32],
    pos: &[Vec3A],
    vel: &[Vec3A],
    force: &mut [Vec3A],
) {
    add_spring_forces((springs, rest, stiffness, damping), (pos, vel), 0, force);
}

/// Springs a batch of [`add_spring_forces`] measures together: the square roots and
/// divides of four springs are independent, so they go through the vector unit side by
/// side instead of one long chain after another.
const SPRING_LANES: usize = 4;

/// Springs as the spring passes read them: ends, rest lengths (m), stiffness (N/m) and
/// damping (N·s/m), one entry per spring in each.
pub type Springs<'a> = (&'a [[u32; 2]], &'a [f32], &'a [f32], &'a [f32]);

/// [`accumulate_springs`] onto the particles `first..first + force.len()` alone (a chunk
/// of a mesh split across threads): each spring's force is added to those of its ends in
/// that range, in spring order, so every particle sums the same forces in the same order
/// however the mesh is split, and the same bits as [`spring_force`] one spring at a time.
#[inline]
pub fn add_spring_forces(
    springs: Springs<'_>,
    state: (&[Vec3A], &[Vec3A]),
    first: usize,
    force: &mut [Vec3A],
) {
    add_forces::<true>(springs, state, first, force);
}

/// [`add_spring_forces`] of springs none of which is damped: `damping` is not read (it may
/// be empty), which spares a fifth of the bytes the pass reads per spring. The same bits as
/// [`add_spring_forces`] with all damping zero.
#[inline]
pub fn add_undamped_spring_forces(
    springs: Springs<'_>,
    state: (&[Vec3A], &[Vec3A]),
    first: usize,
    force: &mut [Vec3A],
) {
    add_forces::<false>(springs, state, first, force);
}

/// [`add_spring_forces`]; without `DAMPING` every spring's damping is taken as zero
/// unread.
#[inline(always)]
fn add_forces<const DAMPING: bool>(
    (ends, rest, stiffness, damping): Springs<'_>,
    (pos, vel): (&[Vec3A], &[Vec3A]),
    first: usize,
    force: &mut [Vec3A],
) {
    debug_assert!(rest.len() == ends.len() && stiffness.len() == ends.len());
    debug_assert!(!DAMPING || damping.len() == ends.len());
    // The ends' local indices wrap past `len` when they lie outside the range.
    let mut add = |a: usize, b: usize, f: Vec3A| {
        if let Some(fa) = force.get_mut(a.wrapping_sub(first)) {
            *fa += f;
        }
        if let Some(fb) = force.get_mut(b.wrapping_sub(first)) {
            *fb -= f;
        }
    };
    let whole = ends.len() - ends.len() % SPRING_LANES;
    let batches = ends[..whole]
        .chunks_exact(SPRING_LANES)
        .zip(rest[..whole].chunks_exact(SPRING_LANES))
        .zip(stiffness[..whole].chunks_exact(SPRING_LANES));
    for (b, ((e, r), k)) in batches.enumerate() {
        // Undamped springs (cloth whose damping is all drag) need no velocities: half the
        // reads of the pass.
        let c = if DAMPING {
            &damping[b * SPRING_LANES..(b + 1) * SPRING_LANES]
        } else {
            &[]
        };
        if !DAMPING || glam::Vec4::from_slice(c).cmpeq(glam::Vec4::ZERO).all() {
            spring_batch::<false>((e, r, k, c), (pos, vel), &mut add);
        } else {
            spring_batch::<true>((e, r, k, c), (pos, vel), &mut add);
        }
    }
    for (s, &[a, b]) in ends.iter().enumerate().skip(whole) {
        let (r, k) = (rest[s], stiffness[s]);
        let c = if DAMPING { damping[s] } else { 0.0 };
        let (a, b) = (a as usize, b as usize);
        if let Some(f) = spring_force((pos[a], pos[b]), (vel[a], vel[b]), (r, k, c)) {
            add(a, b, f);
        }
    }
}

/// One batch of [`add_spring_forces`]: `SPRING_LANES` springs' forces, their square roots
/// and divides in one register, handed to `add` in spring order. Without `DAMPED` every
/// spring's damping is zero and the velocities are not read (`dv × 0` adds nothing).
#[inline(always)]
fn spring_batch<const DAMPED: bool>(
    (e, r, k, c): Springs<'_>,
    (pos, vel): (&[Vec3A], &[Vec3A]),
    add: &mut impl FnMut(usize, usize, Vec3A),
) {
    let mut d = [Vec3A::ZERO; SPRING_LANES];
    let mut len2 = [0.0f32; SPRING_LANES];
    for l in 0..SPRING_LANES {
        let [a, b] = e[l];
        d[l] = pos[b as usize] - pos[a as usize];
        len2[l] = d[l].length_squared();
    }
    // As `spring_force`, four lanes in one register (each lane's operations the same as
    // one spring's, so the same bits).
    let lanes = glam::Vec4::from_slice;
    let len2v = glam::Vec4::from_array(len2);
    let inv_len = len2v.sqrt().recip();
    let stretch = len2v * inv_len - lanes(r);
    let scale = (lanes(k) * stretch * inv_len).to_array();
    // Springs of no length have no direction (as in `spring_force`, a NaN length is not
    // one of them).
    let short = len2v.cmple(glam::Vec4::splat(1e-20)).bitmask();
    for l in 0..SPRING_LANES {
        if short != 0 && short & (1 << l) != 0 {
            continue;
        }
        let [a, b] = e[l];
        let (a, b) = (a as usize, b as usize);
        let f = if DAMPED {
            d[l] * scale[l] + (vel[b] - vel[a]) * c[l]
        } else {
            d[l] * scale[l]
        };
        add(a, b, f);
    }
}

/// The force of one spring on its first end (its second takes the opposite), from the
/// ends' positions and velocities and its rest length, stiffness and damping (see
/// [`accumulate_springs`]); `None` for a spring shorter than 1e-10 m, which has no
/// direction. Every spring pass computes it here, so a split pass sums the same bits.
#[inline(always)]
pub fn spring_force(
    (pa, pb): (Vec3A, Vec3A),
    (va, vb): (Vec3A, Vec3A),
    (rest, k, c): (f32, f32, f32),
) -> Option<Vec3A> {
    let d = pb - pa;
    let len2 = d.length_squared();
    if len2 <= 1e-20 {
        return None;
    }
    let inv_len = len2.sqrt().recip();
    let stretch = len2 * inv_len - rest;
    Some(d * (k * stretch * inv_len) + (vb - va) * c)
}

/// Square of the fraction over its limit a spring may be before the strain limit mends it:
/// chasing the last 1% would keep every pass busy correcting corrections, for no difference
/// anyone can see.
pub const STRAIN_SLACK2: f32 = 1.01 * 1.01;

/// Square of the fraction over its limit that calls for another strain-limiting pass.
pub const STRAIN_BUSY2: f32 = 1.03 * 1.03;

/// Provot's strain limit for the spring `a`–`b`: if it is longer than `limit` metres (by
/// more than [`STRAIN_SLACK2`]), it is shortened back to `limit`, its ends moving in
/// proportion to their inverse masses (a pinned end stays put), and the part of their
/// relative velocity that would stretch it again is removed (an inelastic impulse, so the
/// limit only ever takes energy out). Returns the squared ratio of its length to the limit
/// when it was mended, 0 when it was left alone.
#[inline(always)]
pub fn mend_spring(
    pos: &mut [Vec3A],
    vel: &mut [Vec3A],
    inv_mass: &[f32],
    (a, b): (usize, usize),
    limit: f32,
) -> f32 {
    let d = pos[b] - pos[a];
    let len2 = d.length_squared();
    // Most springs are within the limit; squares cost no root.
    let limit2 = limit * limit;
    if len2 <= limit2 * STRAIN_SLACK2 {
        return 0.0;
    }
    let (wa, wb) = (inv_mass[a], inv_mass[b]);
    let wsum = wa + wb;
    if wsum <= 0.0 {
        return 0.0;
    }
    let len = len2.sqrt();
    let dir = d / len;
    let corr = dir * ((len - limit) / wsum);
    pos[a] += corr * wa;
    pos[b] -= corr * wb;
    let sep = (vel[b] - vel[a]).dot(dir);
    if sep > 0.0 {
        let j = dir * (sep / wsum);
        vel[a] += j * wa;
        vel[b] -= j * wb;
    }
    len2 / limit2
}

/// Squared ratio to its limit from which a spring counts as at the limit in [`share_strain`].
const AT_LIMIT2: f32 = 0.999 * 0.999;

/// Jacobi passes of the strain limit that share what cannot be met: each spring longer than
/// `max` times its rest length asks its ends to close the excess in proportion to their
/// inverse masses, and each particle moves by the average of what its springs ask, weighted
/// by their inverse rest lengths. Gauss-Seidel passes leave the whole excess on whichever
/// spring they mend last where no position meets every limit (a free vertex between two
/// pinned ones the input pulls apart); these passes settle where the springs share it in
/// equal ratios. Positions only: the Gauss-Seidel passes before have taken the stretching
/// velocity out. `corr` and `weight` are per-particle scratch. Returns the squared worst
/// ratio of length to limit of the last pass (0 when nothing was over).
pub fn share_strain(
    (pos, inv_mass): (&mut [Vec3A], &[f32]),
    (springs, rest): (&[[u32; 2]], &[f32]),
    max: f32,
    (corr, weight): (&mut [Vec3A], &mut [f32]),
    passes: u32,
) -> f32 {
    let mut worst = 0.0f32;
    for _ in 0..passes {
        corr.fill(Vec3A::ZERO);
        weight.fill(0.0);
        worst = 0.0;
        for (&[a, b], &r) in springs.iter().zip(rest) {
            let (a, b) = (a as usize, b as usize);
            let limit = r * max;
            let d = pos[b] - pos[a];
            let len2 = d.length_squared();
            let limit2 = limit * limit;
            // Springs the passes before left at their limit take part with nothing to
            // close: they hold their ends back from being moved onto them.
            if len2 < limit2 * AT_LIMIT2 || r <= 0.0 {
                continue;
            }
            let (wa, wb) = (inv_mass[a], inv_mass[b]);
            let wsum = wa + wb;
            if wsum <= 0.0 {
                continue;
            }
            if len2 > limit2 * STRAIN_SLACK2 {
                worst = worst.max(len2 / limit2);
            }
            let len = len2.sqrt();
            let w = 1.0 / r;
            let c = d * ((len - limit).max(0.0) / (len * wsum) * w);
            corr[a] += c * wa;
            weight[a] += w;
            corr[b] -= c * wb;
            weight[b] += w;
        }
        if worst == 0.0 {
            break;
        }
        for ((p, &c), &w) in pos.iter_mut().zip(corr.iter()).zip(weight.iter()) {
            if w > 0.0 {
                *p += c / w;
            }
        }
    }
    worst
}

/// Advances one particle by `h` seconds under acceleration `accel` (its force times its
/// inverse mass) with the chosen integrator.
#[inline]
pub fn integrate(integrator: Integrator, pos: &mut Vec3A, vel: &mut Vec3A, accel: Vec3A, h: f32) {
    let v = *vel;
    match integrator {
        Integrator::ExplicitEuler => {
            *pos += v * h;
            *vel = v + accel * h;
        }
        Integrator::SemiImplicitEuler => {
            let nv = v + accel * h;
            *vel = nv;
            *pos += nv * h;
        }
    }
}

/// Projects point `p` out of ellipsoid `e` inflated by `offset` (metres), measuring by
/// `mode`; returns the point on the inflated surface and the outward normal there when `p`
/// was inside, `None` otherwise.
#[inline]
pub fn project_point(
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

/// Moves a particle inside ellipsoid `e` inflated by `offset` to its surface (see
/// [`project_point`]) and removes the inward part of its velocity; returns whether it was
/// inside.
#[inline]
pub fn project_particle(
    e: &EllipsoidFrame,
    offset: f32,
    mode: DistanceMode,
    pos: &mut Vec3A,
    vel: &mut Vec3A,
) -> bool {
    let Some((c, n)) = project_point(e, offset, *pos, mode) else {
        return false;
    };
    *pos = c;
    remove_inward(vel, n);
    true
}

/// Removes the part of `vel` along `-n` (into a surface with outward normal `n`).
#[inline]
pub fn remove_inward(vel: &mut Vec3A, n: Vec3A) {
    let vn = vel.dot(n);
    if vn < 0.0 {
        *vel -= n * vn;
    }
}

/// Whether a particle must be repaired: a non-finite position or velocity, or a blown-up one,
/// farther than [`MAX_DRIFT_M`] from `target` (where the skeleton or the feature points put
/// it) or faster than [`MAX_SPEED_M_S`]. A huge finite value is as broken as a NaN: cloth or
/// skin metres away from where it belongs, or faster than anything a body does, has blown up,
/// and left alone it would reach infinity a few frames later.
#[inline]
pub fn needs_repair(pos: Vec3A, vel: Vec3A, target: Vec3A) -> bool {
    let ok = pos.is_finite()
        && vel.is_finite()
        && pos.distance_squared(target) <= MAX_DRIFT_M * MAX_DRIFT_M
        && vel.length_squared() <= MAX_SPEED_M_S * MAX_SPEED_M_S;
    !ok
}

/// Unique undirected edges of a triangle list, sorted: the structural springs of a mesh.
/// (Set-up only; it allocates the result.)
pub fn unique_edges(triangles: &[[u32; 3]]) -> Vec<[u32; 2]> {
    let mut edges: Vec<[u32; 2]> = Vec::with_capacity(triangles.len() * 3);
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edges.push([a.min(b), a.max(b)]);
        }
    }
    edges.sort_unstable();
    edges.dedup();
    edges
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Ellipsoid;
    use glam::{Quat, Vec3};

    #[test]
    fn batched_springs_on_a_range_sum_the_bits_of_one_spring_at_a_time() {
        // 11 springs (two batches of four and three left over) among 6 particles, one of
        // them of zero length, with every kind of value the pass meets.
        let pos: Vec<Vec3A> = (0..6)
            .map(|i| Vec3A::new(0.1 * i as f32, (i * i) as f32 * 0.013, -0.07 * i as f32))
            .chain([Vec3A::new(0.2, 0.052, -0.14)])
            .collect();
        let vel: Vec<Vec3A> = (0..7)
            .map(|i| Vec3A::new(0.3 - 0.1 * i as f32, 0.02 * i as f32, 0.5))
            .collect();
        let ends = [
            [0u32, 1],
            [1, 2],
            [2, 6],
            [0, 3],
            [3, 4],
            [4, 5],
            [5, 0],
            [1, 4],
            [2, 5],
            [6, 3],
            [0, 6],
        ];
        let rest: Vec<f32> = (0..ends.len()).map(|k| 0.05 + 0.01 * k as f32).collect();
        let k: Vec<f32> = (0..ends.len()).map(|k| 10.0 + k as f32).collect();
        // Damped springs, and undamped ones (whose batches skip the velocities).
        let damped: Vec<f32> = (0..ends.len()).map(|k| 0.1 * k as f32).collect();
        let undamped = vec![0.0; ends.len()];
        let cases = [(0usize, 7usize), (2, 3), (6, 1)];
        for ((first, len), c) in cases
            .into_iter()
            .flat_map(|r| [(r, &damped), (r, &undamped)])
        {
            let mut batched = vec![Vec3A::ZERO; len];
            add_spring_forces((&ends, &rest, &k, c), (&pos, &vel), first, &mut batched);
            let mut one = vec![Vec3A::ZERO; len];
            for s in 0..ends.len() {
                let [a, b] = ends[s].map(|e| e as usize);
                let Some(f) =
                    spring_force((pos[a], pos[b]), (vel[a], vel[b]), (rest[s], k[s], c[s]))
                else {
                    continue;
                };
                if (first..first + len).contains(&a) {
                    one[a - first] += f;
                }
                if (first..first + len).contains(&b) {
                    one[b - first] -= f;
                }
            }
            let bits = |v: &[Vec3A]| -> Vec<u32> {
                v.iter()
                    .flat_map(|p| p.to_array().map(f32::to_bits))
                    .collect()
            };
            assert_eq!(bits(&batched), bits(&one), "range {first}..{}", first + len);
            assert!(batched.iter().any(|f| f.length() > 0.0));
            // Undamped springs through the pass that does not read their damping.
            if c.iter().all(|&c| c == 0.0) {
                let mut unread = vec![Vec3A::ZERO; len];
                let springs = (&ends[..], &rest[..], &k[..], &[][..]);
                add_undamped_spring_forces(springs, (&pos, &vel), first, &mut unread);
                assert_eq!(bits(&unread), bits(&one), "range {first}..{}", first + len);
            }
        }
    }

    #[test]
    fn a_spring_pulls_its_ends_together_and_damps_sideways_motion() {
        let springs = [[0u32, 1]];
        let pos = [Vec3A::ZERO, Vec3A::new(2.0, 0.0, 0.0)];
        // End 1 moves sideways: axis-only damping would ignore it.
        let vel = [Vec3A::ZERO, Vec3A::new(0.0, 1.0, 0.0)];
        let mut force = [Vec3A::ZERO; 2];
        accumulate_springs(&springs, &[1.0], &[10.0], &[0.5], &pos, &vel, &mut force);
        assert_eq!(force[0], Vec3A::new(10.0, 0.5, 0.0));
        assert_eq!(force[1], -force[0]);
    }

    #[test]
    fn a_free_particle_between_pinned_ones_pulled_apart_shares_the_stretch() {
        // Rest lengths 1 and 2 along x; the pinned ends are pulled to 4.5 apart, 1.5 times
        // the rest path, where a limit of 1.25 cannot hold.
        let springs = [[0u32, 1], [1, 2]];
        let rest = [1.0, 2.0];
        let inv_mass = [0.0, 1.0, 0.0];
        let mut pos = [
            Vec3A::ZERO,
            Vec3A::new(1.0, 0.0, 0.0),
            Vec3A::new(4.5, 0.0, 0.0),
        ];
        let mut vel = [Vec3A::ZERO; 3];
        for _ in 0..8 {
            for (k, &[a, b]) in springs.iter().enumerate() {
                mend_spring(
                    &mut pos,
                    &mut vel,
                    &inv_mass,
                    (a as usize, b as usize),
                    rest[k] * 1.25,
                );
            }
        }
        // Gauss-Seidel meets the spring it mends last and leaves the first at 2.25.
        assert!((pos[1].x - 2.0).abs() < 1e-5, "{:?}", pos[1]);
        let mut corr = [Vec3A::ZERO; 3];
        let mut weight = [0.0; 3];
        share_strain(
            (&mut pos, &inv_mass),
            (&springs, &rest),
            1.25,
            (&mut corr, &mut weight),
            4,
        );
        // Both at 1.5 of their rest length.
        assert!((pos[1].x - 1.5).abs() < 1e-4, "{:?}", pos[1]);
        assert_eq!((pos[0], pos[2]), (Vec3A::ZERO, Vec3A::new(4.5, 0.0, 0.0)));
    }

    #[test]
    fn the_integrators_differ_in_which_velocity_moves_the_particle() {
        let (mut p, mut v) = (Vec3A::ZERO, Vec3A::X);
        integrate(Integrator::ExplicitEuler, &mut p, &mut v, Vec3A::X, 0.5);
        assert_eq!(
            (p, v),
            (Vec3A::new(0.5, 0.0, 0.0), Vec3A::new(1.5, 0.0, 0.0))
        );
        let (mut p, mut v) = (Vec3A::ZERO, Vec3A::X);
        integrate(Integrator::SemiImplicitEuler, &mut p, &mut v, Vec3A::X, 0.5);
        assert_eq!(
            (p, v),
            (Vec3A::new(0.75, 0.0, 0.0), Vec3A::new(1.5, 0.0, 0.0))
        );
    }

    #[test]
    fn projection_reaches_the_inflated_surface_and_keeps_only_outward_velocity() {
        let e = EllipsoidFrame::from(&Ellipsoid::new(
            Vec3::ZERO,
            Quat::IDENTITY,
            Vec3::new(1.0, 2.0, 3.0),
        ));
        for mode in [DistanceMode::Fast, DistanceMode::Exact] {
            let (mut p, mut v) = (Vec3A::new(0.5, 0.0, 0.0), Vec3A::new(-1.0, 1.0, 0.0));
            assert!(project_particle(&e, 0.1, mode, &mut p, &mut v));
            assert!((p.x - 1.1).abs() < 1e-5, "{p}");
            assert!(v.x.abs() < 1e-6 && (v.y - 1.0).abs() < 1e-6, "{v}");
            let (mut q, mut w) = (Vec3A::new(2.0, 0.0, 0.0), Vec3A::NEG_X);
            assert!(!project_particle(&e, 0.1, mode, &mut q, &mut w));
            assert_eq!((q, w), (Vec3A::new(2.0, 0.0, 0.0), Vec3A::NEG_X));
        }
    }

    #[test]
    fn blown_up_and_non_finite_particles_need_repair() {
        let t = Vec3A::ZERO;
        assert!(!needs_repair(Vec3A::ONE, Vec3A::ONE, t));
        assert!(needs_repair(Vec3A::splat(f32::NAN), Vec3A::ZERO, t));
        assert!(needs_repair(Vec3A::ZERO, Vec3A::splat(f32::INFINITY), t));
        assert!(needs_repair(
            Vec3A::new(MAX_DRIFT_M * 1.01, 0.0, 0.0),
            Vec3A::ZERO,
            t
        ));
        assert!(needs_repair(
            Vec3A::ZERO,
            Vec3A::new(0.0, MAX_SPEED_M_S * 1.01, 0.0),
            t
        ));
    }

    #[test]
    fn edges_are_unique_and_sorted() {
        let e = unique_edges(&[[0, 1, 2], [2, 1, 3]]);
        assert_eq!(e, vec![[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]]);
    }

    #[test]
    fn a_mended_spring_is_at_its_limit_with_its_pinned_end_in_place() {
        let mut pos = [Vec3A::ZERO, Vec3A::new(0.15, 0.0, 0.0)];
        let mut vel = [Vec3A::ZERO, Vec3A::new(2.0, 1.0, 0.0)];
        let inv_mass = [0.0, 10.0];
        let over2 = mend_spring(&mut pos, &mut vel, &inv_mass, (0, 1), 0.1);
        assert!((over2 - 2.25).abs() < 1e-5, "{over2}");
        assert_eq!(pos[0], Vec3A::ZERO);
        assert!((pos[1].x - 0.1).abs() < 1e-6, "{}", pos[1]);
        // The separating velocity is gone, the sliding one kept.
        assert!(
            vel[1].x.abs() < 1e-6 && (vel[1].y - 1.0).abs() < 1e-6,
            "{}",
            vel[1]
        );
        // Within the 1% slack: left alone.
        let mut pos = [Vec3A::ZERO, Vec3A::new(0.1005, 0.0, 0.0)];
        assert_eq!(mend_spring(&mut pos, &mut vel, &inv_mass, (0, 1), 0.1), 0.0);
        assert_eq!(pos[1].x, 0.1005);
    }
}
