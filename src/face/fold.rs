//! How much the mask creases: per frame, the largest change of dihedral angle across any
//! interior edge from the fitted neutral, and how many triangles turn more than
//! [`TURNED_DEG`] from their neutral orientation. A fold (a lip or brow line doubling, a
//! jaw line buckling) shows as a large change across a few edges long before it shows as
//! stretch.

use glam::Vec3A;

/// A triangle whose normal turns more than this from its neutral one has folded over.
pub const TURNED_DEG: f32 = 60.0;

/// The interior edges of a mask and their dihedral angles at neutral.
#[derive(Clone, Debug, Default)]
pub struct Folds {
    /// Per interior edge: its two ends, and the triangle on each side (the first has the
    /// edge running from the first end to the second).
    edges: Vec<([u32; 2], [u32; 2])>,
    /// Signed dihedral angle of each edge at neutral, radians (positive: convex).
    rest: Vec<f32>,
    /// Each triangle's unit normal at neutral.
    rest_normals: Vec<Vec3A>,
}

/// One frame's measure.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Fold {
    /// Largest change of dihedral angle across an interior edge from neutral, degrees.
    pub max_fold_deg: f32,
    /// Triangles whose normal turned more than [`TURNED_DEG`] from neutral.
    pub turned: u32,
}

fn normal(pos: &[Vec3A], t: [u32; 3]) -> Vec3A {
    let [a, b, c] = t.map(|i| pos.get(i as usize).copied().unwrap_or(Vec3A::ZERO));
    (b - a).cross(c - a).normalize_or_zero()
}

/// Signed angle between the normals of the triangles on either side of edge `a → b`.
fn dihedral(pos: &[Vec3A], [a, b]: [u32; 2], na: Vec3A, nb: Vec3A) -> f32 {
    let e = (pos[b as usize] - pos[a as usize]).normalize_or_zero();
    na.cross(nb).dot(e).atan2(na.dot(nb))
}

impl Folds {
    /// The folds of `triangles` with `neutral` as their rest: every edge with exactly two
    /// triangles, consistently wound, is interior.
    pub fn new(neutral: &[Vec3A], triangles: &[[u32; 3]]) -> Self {
        let n = neutral.len();
        // Each directed edge's triangle; an edge's twin runs the other way.
        let mut directed: std::collections::HashMap<(u32, u32), (u32, u32)> =
            std::collections::HashMap::with_capacity(triangles.len() * 3);
        for (k, t) in triangles.iter().enumerate() {
            if t.iter().any(|&v| v as usize >= n) {
                continue;
            }
            for i in 0..3 {
                let e = (t[i], t[(i + 1) % 3]);
                // Count how often a directed edge appears: more than once is non-manifold.
                directed
                    .entry(e)
                    .and_modify(|c| c.1 += 1)
                    .or_insert((k as u32, 1));
            }
        }
        let mut edges = Vec::new();
        let mut keys: Vec<&(u32, u32)> = directed.keys().collect();
        keys.sort_unstable();
        for &&(a, b) in &keys {
            if a > b {
                continue;
            }
            let (Some(&(ta, 1)), Some(&(tb, 1))) = (directed.get(&(a, b)), directed.get(&(b, a)))
            else {
                continue;
            };
            edges.push(([a, b], [ta, tb]));
        }
        let rest_normals: Vec<Vec3A> = triangles.iter().map(|t| normal(neutral, *t)).collect();
        let rest = edges
            .iter()
            .map(|&(e, [ta, tb])| {
                dihedral(
                    neutral,
                    e,
                    rest_normals[ta as usize],
                    rest_normals[tb as usize],
                )
            })
            .collect();
        Self {
            edges,
            rest,
            rest_normals,
        }
    }

    /// Interior edges measured.
    pub fn edges(&self) -> usize {
        self.edges.len()
    }

    /// The measure of the mask at `pos` (the same vertices and triangles as at set-up).
    /// Allocates nothing.
    pub fn measure(&self, pos: &[Vec3A], triangles: &[[u32; 3]]) -> Fold {
        let mut max = 0.0f32;
        for (&(e, [ta, tb]), &r) in self.edges.iter().zip(&self.rest) {
            let na = normal(pos, triangles[ta as usize]);
            let nb = normal(pos, triangles[tb as usize]);
            let d = dihedral(pos, e, na, nb) - r;
            // The change as an angle, whichever way round it went.
            let d =
                (d + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI;
            max = max.max(d.abs());
        }
        let cos_turned = TURNED_DEG.to_radians().cos();
        let turned = triangles
            .iter()
            .zip(&self.rest_normals)
            .filter(|(t, r)| normal(pos, **t).dot(**r) < cos_turned)
            .count() as u32;
        Fold {
            max_fold_deg: max.to_degrees(),
            turned,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 5 × 5 grid in the xy plane, two triangles a cell.
    fn grid() -> (Vec<Vec3A>, Vec<[u32; 3]>) {
        let pos: Vec<Vec3A> = (0..25)
            .map(|i| Vec3A::new((i % 5) as f32, (i / 5) as f32, 0.0))
            .collect();
        let mut tris = Vec::new();
        for r in 0..4u32 {
            for c in 0..4u32 {
                let a = r * 5 + c;
                tris.push([a, a + 1, a + 6]);
                tris.push([a, a + 6, a + 5]);
            }
        }
        (pos, tris)
    }

    #[test]
    fn a_crease_is_measured_by_its_angle_and_a_flip_by_its_triangles() {
        let (pos, tris) = grid();
        let f = Folds::new(&pos, &tris);
        // 4×4 cells: 3 inner vertical + 3 inner horizontal lines of 4 edges, and 16 diagonals.
        assert_eq!(f.edges(), 40);
        assert_eq!(f.measure(&pos, &tris), Fold::default());
        // Bend the grid 30° along the line x = 2 (the right half turns about it).
        let mut bent = pos.clone();
        let (s, c) = 30f32.to_radians().sin_cos();
        for p in bent.iter_mut().filter(|p| p.x > 2.0) {
            let d = p.x - 2.0;
            *p = Vec3A::new(2.0 + d * c, p.y, d * s);
        }
        let m = f.measure(&bent, &tris);
        assert!((m.max_fold_deg - 30.0).abs() < 1e-3, "{m:?}");
        assert_eq!(m.turned, 0);
        // A rigid turn of the whole mask folds nothing.
        let turned: Vec<Vec3A> = pos
            .iter()
            .map(|p| glam::Quat::from_rotation_y(0.3) * *p)
            .collect();
        assert!(f.measure(&turned, &tris).max_fold_deg < 1e-3);
        // Fold the last column right over (180°): its 8 triangles face the other way.
        let mut over = pos.clone();
        for p in over.iter_mut().filter(|p| p.x > 3.0) {
            p.x = 3.0 - (p.x - 3.0);
            p.z = 0.01;
        }
        let m = f.measure(&over, &tris);
        assert_eq!(m.turned, 8);
        assert!(m.max_fold_deg > 170.0, "{m:?}");
    }
}
