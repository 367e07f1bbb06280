//! The body's distance field as cloth meets it: the smooth union of its ellipsoids.
//!
//! A union of ellipsoids has creases where two parts meet (an armpit, a hip in a squat, a
//! shoulder under a raised arm). Pushed out of each part on its own, cloth in a crease is
//! thrown out of one part into the next, and two neighbours pushed out of different parts
//! cross over each other and tear the spring between them. The smooth union fills each
//! crease with a fillet of about the blend radius, so its gradient turns continuously from
//! one part to the next and neighbours leave a crease the same way, as cloth bridges it.

use glam::Vec3A;

/// Folds one surface at signed distance `d` with outward unit normal `n` into a running
/// smooth minimum `acc` (start from `(f32::INFINITY, Vec3A::ZERO)`). The blend is the
/// quadratic one: surfaces more than `blend` metres apart in distance keep the plain
/// minimum, and where two are equal the union lies `blend / 4` outside both. The normal is
/// the gradient of the blend (a weighted mean of the two normals, not unit length).
#[inline]
pub fn smooth_union(acc: (f32, Vec3A), d: f32, n: Vec3A, blend: f32) -> (f32, Vec3A) {
    let (a, na) = acc;
    let gap = (a - d).abs();
    if gap >= blend {
        return if d < a { (d, n) } else { acc };
    }
    let h = (blend - gap) / blend;
    let (lo, n_lo, n_hi) = if d < a { (d, n, na) } else { (a, na, n) };
    (
        lo - 0.25 * blend * h * h,
        n_lo * (1.0 - 0.5 * h) + n_hi * (0.5 * h),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Spheres (centre, radius): signed distance and outward normal.
    type Sphere = (Vec3A, f32);

    /// The smooth union of `parts` at `p`, folded in order, with a unit normal.
    fn union_distance(parts: &[Sphere], p: Vec3A, blend: f32) -> (f32, Vec3A) {
        let mut acc = (f32::INFINITY, Vec3A::ZERO);
        for &(c, r) in parts {
            acc = smooth_union(acc, (p - c).length() - r, (p - c).normalize(), blend);
        }
        (acc.0, acc.1.normalize_or_zero())
    }

    fn sphere(c: [f32; 3], r: f32) -> Sphere {
        (Vec3A::from(c), r)
    }

    #[test]
    fn far_apart_parts_keep_the_plain_minimum() {
        let parts = [sphere([0.0; 3], 0.1), sphere([1.0, 0.0, 0.0], 0.1)];
        let (d, n) = union_distance(&parts, Vec3A::new(0.15, 0.0, 0.0), 0.02);
        assert!((d - 0.05).abs() < 1e-6, "{d}");
        assert!((n - Vec3A::X).length() < 1e-6);
    }

    #[test]
    fn a_crease_is_filled_and_its_normal_turns_smoothly() {
        // Two spheres of 0.1 m overlapping along x; the crease ring lies at x = 0.
        let parts = [
            sphere([-0.08, 0.0, 0.0], 0.1),
            sphere([0.08, 0.0, 0.0], 0.1),
        ];
        let blend = 0.02;
        // On the crease both distances are equal: the union lies blend/4 outside them.
        let y = (0.1f32 * 0.1 - 0.08 * 0.08).sqrt();
        let (d, n) = union_distance(&parts, Vec3A::new(0.0, y, 0.0), blend);
        assert!((d + 0.25 * blend).abs() < 1e-4, "{d}");
        assert!((n - Vec3A::Y).length() < 1e-4, "{n}");
        // Crossing the crease the normal turns through the blend, with no jump.
        let mut last = None::<Vec3A>;
        for s in -20..=20 {
            let p = Vec3A::new(s as f32 * 0.001, y + 0.002, 0.0);
            let (_, n) = union_distance(&parts, p, blend);
            if let Some(l) = last {
                assert!(l.angle_between(n) < 0.1, "jump at x = {}", p.x);
            }
            last = Some(n);
        }
    }

    #[test]
    fn the_blend_is_order_free_for_two_parts() {
        let a = (0.013, Vec3A::X);
        let b = (0.004, Vec3A::Y);
        let ab = smooth_union(
            smooth_union((f32::INFINITY, Vec3A::ZERO), a.0, a.1, 0.02),
            b.0,
            b.1,
            0.02,
        );
        let ba = smooth_union(
            smooth_union((f32::INFINITY, Vec3A::ZERO), b.0, b.1, 0.02),
            a.0,
            a.1,
            0.02,
        );
        assert!((ab.0 - ba.0).abs() < 1e-7);
        assert!((ab.1 - ba.1).length() < 1e-6);
        // h = (0.02 - 0.009) / 0.02 = 0.55: 0.004 - 0.005 * 0.3025.
        assert!((ab.0 - (0.004 - 0.005 * 0.3025)).abs() < 1e-6, "{}", ab.0);
    }
}
