//! Ellipsoids: the anatomical primitives whose union forms the body's distance field.
//!
//! Every query is implemented once in the ellipsoid's local frame (centre at the origin,
//! semi-axes along x, y, z) and wrapped by a world-space version that transforms the point
//! in, answers locally, and transforms the result out.

use glam::{Mat3, Quat, Vec3, Vec3A};

/// An ellipsoid placed in some frame (a bone's frame, or the world).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ellipsoid {
    /// Centre, in metres, in the containing frame.
    pub center: Vec3A,
    /// Orientation of the semi-axes in the containing frame.
    pub rotation: Quat,
    /// Semi-axis lengths along the local x, y and z axes, in metres (all > 0).
    pub radii: Vec3A,
}

impl Ellipsoid {
    /// An ellipsoid with the given centre, orientation and radii.
    pub fn new(center: Vec3, rotation: Quat, radii: Vec3) -> Self {
        Self {
            center: center.into(),
            rotation,
            radii: radii.into(),
        }
    }

    /// Transforms a containing-frame point into the ellipsoid's local frame.
    #[inline]
    pub fn to_local(&self, p: Vec3A) -> Vec3A {
        self.rotation.inverse() * (p - self.center)
    }

    /// Transforms a local point back into the containing frame.
    #[inline]
    pub fn from_local(&self, q: Vec3A) -> Vec3A {
        self.rotation * q + self.center
    }

    /// Matrix whose columns are the rotated semi-axes, so `center + axes * u` maps the unit
    /// sphere onto the surface.
    pub fn axes(&self) -> Mat3 {
        Mat3::from_quat(self.rotation) * Mat3::from_diagonal(self.radii.into())
    }

    /// The implicit level `|q / r| - 1`: negative inside, zero on the surface, positive outside.
    /// This is the paper's cheap field, measured in the ellipsoid's normalised space.
    #[inline]
    pub fn level(&self, p: Vec3A) -> f32 {
        (self.to_local(p) / self.radii).length() - 1.0
    }

    /// Whether `p` lies strictly inside.
    #[inline]
    pub fn contains(&self, p: Vec3A) -> bool {
        (self.to_local(p) / self.radii).length_squared() < 1.0
    }

    /// Signed fast distance in metres: the distance from `p` to the surface point on the ray
    /// from the centre through `p`. Exact for spheres, never smaller than the true distance,
    /// and always of the right sign; one square root and no iteration.
    #[inline]
    pub fn fast_distance(&self, p: Vec3A) -> f32 {
        local_fast_distance(self.to_local(p), self.radii)
    }

    /// The fast projection: the surface point on the ray from the centre through `p`.
    #[inline]
    pub fn fast_project(&self, p: Vec3A) -> Vec3A {
        self.from_local(local_radial_project(self.to_local(p), self.radii))
    }

    /// Signed exact Euclidean distance in metres (negative inside) and the closest surface point.
    pub fn exact_closest(&self, p: Vec3A) -> (f32, Vec3A) {
        let q = self.to_local(p);
        let (d, c) = local_closest_point(q, self.radii);
        (d, self.from_local(c))
    }

    /// Signed exact Euclidean distance in metres (negative inside).
    pub fn exact_distance(&self, p: Vec3A) -> f32 {
        self.exact_closest(p).0
    }

    /// Outward unit normal of the level set through `p` (the gradient of the implicit function).
    /// At the centre, where the gradient vanishes, the shortest axis is returned.
    #[inline]
    pub fn normal(&self, p: Vec3A) -> Vec3A {
        self.rotation * local_normal(self.to_local(p), self.radii)
    }

    /// This ellipsoid with every radius grown by `offset` metres (a cheap stand-in for the
    /// offset surface, used to keep outer garment layers outside inner ones).
    pub fn inflated(&self, offset: f32) -> Self {
        Self {
            radii: self.radii + Vec3A::splat(offset),
            ..*self
        }
    }

    /// Whether the radii are finite and positive.
    pub fn is_valid(&self) -> bool {
        self.radii.is_finite()
            && self.radii.min_element() > 0.0
            && self.center.is_finite()
            && self.rotation.is_finite()
    }
}

/// Fast signed distance of a local point (see [`Ellipsoid::fast_distance`]).
#[inline]
pub fn local_fast_distance(q: Vec3A, radii: Vec3A) -> f32 {
    let len = q.length();
    let scaled = (q / radii).length();
    if scaled <= f32::EPSILON {
        // At the centre the ray is undefined; the nearest surface is the shortest semi-axis.
        return -radii.min_element();
    }
    len - len / scaled
}

/// First-order signed distance of a local point: the implicit level `|q/r| - 1` divided by the
/// length of its gradient. Exact on the surface to first order and with a gradient of length
/// about one near it, so a force proportional to it has the stiffness it is given (the radial
/// fast distance overstates distance changes where the ray meets the surface obliquely).
#[inline]
pub fn local_level_distance(q: Vec3A, radii: Vec3A) -> f32 {
    let scaled = q / radii;
    let s = scaled.length();
    if s <= f32::EPSILON {
        return -radii.min_element();
    }
    let grad = (scaled / radii).length() / s;
    (s - 1.0) / grad
}

/// [`local_level_distance`] and [`local_normal`] of one local point at once, from the
/// ellipsoid's `radii` and their reciprocals `inv_radii`. The two share the gradient
/// `q / r²`, whose length scales the level to a distance and whose direction is the normal,
/// so one square root and one divide serve both, and the radii are multiplied by instead of
/// divided by: the per-particle projection and distance force evaluate this for every part
/// a particle touches, several times a step, and the divides were most of their latency.
/// Agrees with the two functions to rounding (within a few ulps).
#[inline]
pub fn local_level_and_normal(q: Vec3A, radii: Vec3A, inv_radii: Vec3A) -> (f32, Vec3A) {
    let scaled = q * inv_radii;
    let s = scaled.length();
    let g = scaled * inv_radii;
    let len = g.length();
    if s <= f32::EPSILON || len <= f32::EPSILON {
        // At the centre the gradient has no direction; the nearest surface is across the
        // shortest semi-axis.
        return (-radii.min_element(), shortest_axis_point(radii).normalize());
    }
    let inv_len = len.recip();
    ((s - 1.0) * s * inv_len, g * inv_len)
}

/// Radial projection of a local point onto the surface.
#[inline]
pub fn local_radial_project(q: Vec3A, radii: Vec3A) -> Vec3A {
    let scaled = (q / radii).length();
    if scaled <= f32::EPSILON {
        return shortest_axis_point(radii);
    }
    q / scaled
}

/// Outward normal of the level set through a local point.
#[inline]
pub fn local_normal(q: Vec3A, radii: Vec3A) -> Vec3A {
    let g = q / (radii * radii);
    let len = g.length();
    if len <= f32::EPSILON {
        return shortest_axis_point(radii).normalize();
    }
    g / len
}

fn shortest_axis_point(radii: Vec3A) -> Vec3A {
    if radii.x <= radii.y && radii.x <= radii.z {
        Vec3A::new(radii.x, 0.0, 0.0)
    } else if radii.y <= radii.z {
        Vec3A::new(0.0, radii.y, 0.0)
    } else {
        Vec3A::new(0.0, 0.0, radii.z)
    }
}

/// Exact signed distance and closest point of a local point, after Eberly's robust bisection
/// ("Distance from a point to an ellipse, an ellipsoid, or a hyperellipsoid"). The root is
/// bracketed, so it is robust for very flat ellipsoids and for points at or near the centre.
pub fn local_closest_point(q: Vec3A, radii: Vec3A) -> (f32, Vec3A) {
    // Reduce to the first octant with semi-axes sorted in decreasing order.
    let e = [radii.x as f64, radii.y as f64, radii.z as f64];
    let y = [q.x as f64, q.y as f64, q.z as f64];
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| e[b].total_cmp(&e[a]));
    let es = [e[order[0]], e[order[1]], e[order[2]]];
    let ys = [y[order[0]].abs(), y[order[1]].abs(), y[order[2]].abs()];
    let xs = closest_sorted_octant(es, ys);
    let mut x = [0.0f64; 3];
    for k in 0..3 {
        x[order[k]] = xs[k].copysign(y[order[k]]);
    }
    let closest = Vec3A::new(x[0] as f32, x[1] as f32, x[2] as f32);
    let dist = ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt();
    let inside = (y[0] / e[0]).powi(2) + (y[1] / e[1]).powi(2) + (y[2] / e[2]).powi(2) < 1.0;
    let signed = if inside { -dist } else { dist };
    (signed as f32, closest)
}

const MAX_BISECTIONS: usize = 160;

fn robust_length<const N: usize>(v: &[f64; N]) -> f64 {
    let m = v.iter().fold(0.0f64, |a, &b| a.max(b.abs()));
    if m == 0.0 {
        return 0.0;
    }
    v.iter().map(|&x| (x / m) * (x / m)).sum::<f64>().sqrt() * m
}

/// Bisection for the root of `sum (r_i z_i / (s + r_i))^2 - 1` (the Lagrange condition).
fn get_root<const N: usize>(r: [f64; N], z: [f64; N], g: f64) -> f64 {
    let mut n = [0.0f64; N];
    for k in 0..N {
        n[k] = r[k] * z[k];
    }
    let last = N - 1;
    let mut s0 = z[last] - 1.0;
    let mut s1 = if g < 0.0 {
        0.0
    } else {
        robust_length(&n) - 1.0
    };
    let mut s = 0.0;
    for _ in 0..MAX_BISECTIONS {
        s = 0.5 * (s0 + s1);
        if s == s0 || s == s1 {
            break;
        }
        let gs: f64 = n
            .iter()
            .zip(r.iter())
            .map(|(ni, ri)| {
                let t = ni / (s + ri);
                t * t
            })
            .sum::<f64>()
            - 1.0;
        if gs > 0.0 {
            s0 = s;
        } else if gs < 0.0 {
            s1 = s;
        } else {
            break;
        }
    }
    s
}

/// Closest point on an ellipse with e0 >= e1 > 0 to (y0, y1) with y >= 0.
fn closest_ellipse(e0: f64, e1: f64, y0: f64, y1: f64) -> [f64; 2] {
    if y1 > 0.0 {
        if y0 > 0.0 {
            let z0 = y0 / e0;
            let z1 = y1 / e1;
            let g = z0 * z0 + z1 * z1 - 1.0;
            if g != 0.0 {
                let r0 = (e0 / e1) * (e0 / e1);
                let s = get_root([r0, 1.0], [z0, z1], g);
                [r0 * y0 / (s + r0), y1 / (s + 1.0)]
            } else {
                [y0, y1]
            }
        } else {
            [0.0, e1]
        }
    } else {
        let numer0 = e0 * y0;
        let denom0 = e0 * e0 - e1 * e1;
        if numer0 < denom0 {
            let xde0 = numer0 / denom0;
            [e0 * xde0, e1 * (1.0 - xde0 * xde0).max(0.0).sqrt()]
        } else {
            [e0, 0.0]
        }
    }
}

fn closest_sorted_octant(e: [f64; 3], y: [f64; 3]) -> [f64; 3] {
    let [e0, e1, e2] = e;
    let [y0, y1, y2] = y;
    if y2 > 0.0 {
        if y1 > 0.0 {
            if y0 > 0.0 {
                let z = [y0 / e0, y1 / e1, y2 / e2];
                let g = z[0] * z[0] + z[1] * z[1] + z[2] * z[2] - 1.0;
                if g != 0.0 {
                    let r0 = (e0 / e2) * (e0 / e2);
                    let r1 = (e1 / e2) * (e1 / e2);
                    let s = get_root([r0, r1, 1.0], z, g);
                    [r0 * y0 / (s + r0), r1 * y1 / (s + r1), y2 / (s + 1.0)]
                } else {
                    [y0, y1, y2]
                }
            } else {
                let [x1, x2] = closest_ellipse(e1, e2, y1, y2);
                [0.0, x1, x2]
            }
        } else if y0 > 0.0 {
            let [x0, x2] = closest_ellipse(e0, e2, y0, y2);
            [x0, 0.0, x2]
        } else {
            [0.0, 0.0, e2]
        }
    } else {
        let denom0 = e0 * e0 - e2 * e2;
        let denom1 = e1 * e1 - e2 * e2;
        let numer0 = e0 * y0;
        let numer1 = e1 * y1;
        if numer0 < denom0 && numer1 < denom1 {
            let xde0 = numer0 / denom0;
            let xde1 = numer1 / denom1;
            let discr = 1.0 - xde0 * xde0 - xde1 * xde1;
            if discr > 0.0 {
                return [e0 * xde0, e1 * xde1, e2 * discr.sqrt()];
            }
        }
        let [x0, x1] = closest_ellipse(e0, e1, y0, y1);
        [x0, x1, 0.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f32 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 40) as f32) / ((1u64 << 24) as f32)
    }

    fn sample_ellipsoids() -> Vec<Ellipsoid> {
        vec![
            Ellipsoid::new(Vec3::ZERO, Quat::IDENTITY, Vec3::new(0.1, 0.2, 0.3)),
            Ellipsoid::new(
                Vec3::new(0.3, 1.0, -0.2),
                Quat::from_euler(glam::EulerRot::XYZ, 0.3, -0.7, 1.1),
                Vec3::new(0.05, 0.25, 0.12),
            ),
            // Very flat: a disc.
            Ellipsoid::new(
                Vec3::new(-0.5, 0.2, 0.1),
                Quat::from_rotation_y(0.4),
                Vec3::new(0.3, 0.001, 0.2),
            ),
            Ellipsoid::new(Vec3::ZERO, Quat::IDENTITY, Vec3::splat(0.2)),
        ]
    }

    fn random_point(seed: &mut u64, e: &Ellipsoid, spread: f32) -> Vec3A {
        let v = Vec3A::new(lcg(seed), lcg(seed), lcg(seed)) * 2.0 - Vec3A::ONE;
        e.center + v * spread * e.radii.max_element()
    }

    /// The fused level distance and normal against the two functions it stands for, at
    /// points inside, near and far from each sample (the flat disc among them), and at
    /// the centre, where both fall back on the shortest semi-axis.
    #[test]
    fn level_and_normal_agree_with_level_distance_and_normal() {
        let mut seed = 11;
        for e in sample_ellipsoids() {
            let inv = e.radii.recip();
            for k in 0..2000 {
                let q = if k == 0 {
                    Vec3A::ZERO
                } else {
                    let p = random_point(&mut seed, &e, 1.5);
                    e.rotation.inverse() * (p - e.center)
                };
                let (d, n) = local_level_and_normal(q, e.radii, inv);
                let (d0, n0) = (local_level_distance(q, e.radii), local_normal(q, e.radii));
                assert!(
                    (d - d0).abs() <= 1e-6 * d0.abs().max(e.radii.min_element()),
                    "{q}: distance {d} against {d0}"
                );
                assert!((n - n0).length() < 1e-5, "{q}: normal {n} against {n0}");
                assert!((n.length() - 1.0).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn projections_land_on_the_surface() {
        let mut seed = 7;
        for e in sample_ellipsoids() {
            for _ in 0..500 {
                let p = random_point(&mut seed, &e, 2.0);
                let fast = e.fast_project(p);
                assert!(e.level(fast).abs() < 1e-4, "fast projection off surface");
                let (_, exact) = e.exact_closest(p);
                assert!(
                    e.level(exact).abs() < 1e-3,
                    "exact projection off surface: {}",
                    e.level(exact)
                );
            }
        }
    }

    #[test]
    fn fast_and_exact_distances_agree_in_sign() {
        let mut seed = 11;
        for e in sample_ellipsoids() {
            for _ in 0..1000 {
                let p = random_point(&mut seed, &e, 1.6);
                let fast = e.fast_distance(p);
                let exact = e.exact_distance(p);
                if exact.abs() > 1e-5 {
                    assert_eq!(
                        fast.signum(),
                        exact.signum(),
                        "p={p:?} fast={fast} exact={exact}"
                    );
                    assert!(
                        fast.abs() + 1e-5 >= exact.abs(),
                        "fast distance shorter than exact"
                    );
                }
                assert_eq!(
                    e.contains(p),
                    exact < 0.0 || (exact == 0.0 && e.level(p) < 0.0)
                );
            }
        }
    }

    #[test]
    fn exact_distance_matches_brute_force() {
        let mut seed = 3;
        for e in sample_ellipsoids() {
            // Dense surface sampling as the reference.
            let n = 400;
            let mut surface = Vec::with_capacity(n * n);
            for i in 0..n {
                let theta = std::f32::consts::PI * (i as f32 + 0.5) / n as f32;
                for j in 0..n {
                    let phi = std::f32::consts::TAU * j as f32 / n as f32;
                    let u = Vec3A::new(
                        theta.sin() * phi.cos(),
                        theta.sin() * phi.sin(),
                        theta.cos(),
                    );
                    surface.push(e.from_local(u * e.radii));
                }
            }
            let spacing = e.radii.max_element() * std::f32::consts::PI / n as f32;
            for _ in 0..60 {
                let p = random_point(&mut seed, &e, 1.8);
                let brute = surface
                    .iter()
                    .map(|s| s.distance(p))
                    .fold(f32::INFINITY, f32::min);
                let exact = e.exact_distance(p).abs();
                assert!(
                    exact <= brute + 1e-5,
                    "exact {exact} longer than a sampled point {brute}"
                );
                assert!(brute - exact < spacing, "exact {exact} vs brute {brute}");
            }
        }
    }

    #[test]
    fn centre_and_axis_points_are_handled() {
        let e = Ellipsoid::new(Vec3::ZERO, Quat::IDENTITY, Vec3::new(0.3, 0.1, 0.2));
        let (d, c) = e.exact_closest(Vec3A::ZERO);
        assert!((d + 0.1).abs() < 1e-6);
        assert!((c.y.abs() - 0.1).abs() < 1e-6);
        assert!((e.fast_distance(Vec3A::ZERO) + 0.1).abs() < 1e-6);
        let n = e.normal(Vec3A::new(0.0, 0.5, 0.0));
        assert!((n - Vec3A::Y).length() < 1e-6);
        assert!(e.contains(Vec3A::new(0.0, 0.09, 0.0)));
        assert!(!e.contains(Vec3A::new(0.0, 0.11, 0.0)));
    }
}

/// An ellipsoid prepared for many queries in one frame: rotation as matrices and inverse radii,
/// so the per-particle hot loops do a matrix product instead of a quaternion rotation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EllipsoidFrame {
    /// Centre in metres.
    pub center: Vec3A,
    /// Local-to-world rotation.
    pub rot: glam::Mat3A,
    /// World-to-local rotation (the transpose of `rot`).
    pub inv_rot: glam::Mat3A,
    /// Semi-axes in metres.
    pub radii: Vec3A,
    /// Reciprocals of the semi-axes, 1/m.
    pub inv_radii: Vec3A,
    /// Largest semi-axis, for bounding-sphere rejection.
    pub max_radius: f32,
}

impl From<&Ellipsoid> for EllipsoidFrame {
    fn from(e: &Ellipsoid) -> Self {
        let rot = glam::Mat3A::from_quat(e.rotation);
        Self {
            center: e.center,
            rot,
            inv_rot: rot.transpose(),
            radii: e.radii,
            inv_radii: e.radii.recip(),
            max_radius: e.radii.max_element(),
        }
    }
}

impl EllipsoidFrame {
    /// World point to local coordinates.
    #[inline]
    pub fn to_local(&self, p: Vec3A) -> Vec3A {
        self.inv_rot * (p - self.center)
    }

    /// Local point to world coordinates.
    #[inline]
    pub fn from_local(&self, q: Vec3A) -> Vec3A {
        self.rot * q + self.center
    }
}
