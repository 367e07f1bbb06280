//! Triangle meshes as loaded from disk, before they become particle meshes.

use glam::{Vec2, Vec3, Vec3A};

/// An indexed triangle mesh with named triangle groups.
#[derive(Clone, Debug, Default)]
pub struct TriMesh {
    /// Vertex positions in metres.
    pub positions: Vec<Vec3>,
    /// Per-vertex texture coordinates (empty when the file had none): one per position,
    /// the last a face gave it, so a UV seam collapses here.
    pub uvs: Vec<Vec2>,
    /// Per triangle, the texture coordinates of its three corners as the file gave them
    /// (empty unless every corner has one): they keep UV seams apart, for writing the mesh
    /// out again.
    pub corner_uvs: Vec<[Vec2; 3]>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// Named groups: a name and the indices of its triangles.
    pub groups: Vec<(String, Vec<u32>)>,
}

impl TriMesh {
    /// Vertices used by the named group, sorted and unique.
    pub fn group_vertices(&self, name: &str) -> Option<Vec<u32>> {
        let (_, tris) = self.groups.iter().find(|(n, _)| n == name)?;
        let mut v: Vec<u32> = tris
            .iter()
            .flat_map(|&t| self.triangles[t as usize])
            .collect();
        v.sort_unstable();
        v.dedup();
        Some(v)
    }

    /// The sub-mesh made of the named group's triangles, with vertices renumbered.
    pub fn extract_group(&self, name: &str) -> Option<TriMesh> {
        let verts = self.group_vertices(name)?;
        let (_, tris) = self.groups.iter().find(|(n, _)| n == name)?;
        let mut remap = vec![u32::MAX; self.positions.len()];
        for (new, &old) in verts.iter().enumerate() {
            remap[old as usize] = new as u32;
        }
        let triangles: Vec<[u32; 3]> = tris
            .iter()
            .map(|&t| self.triangles[t as usize].map(|i| remap[i as usize]))
            .collect();
        let corner_uvs = if self.corner_uvs.len() == self.triangles.len() {
            tris.iter().map(|&t| self.corner_uvs[t as usize]).collect()
        } else {
            Vec::new()
        };
        Some(TriMesh {
            corner_uvs,
            positions: verts.iter().map(|&i| self.positions[i as usize]).collect(),
            uvs: if self.uvs.is_empty() {
                Vec::new()
            } else {
                verts.iter().map(|&i| self.uvs[i as usize]).collect()
            },
            groups: vec![(name.to_string(), (0..triangles.len() as u32).collect())],
            triangles,
        })
    }
}

/// Area-weighted vertex normals of a triangle soup over `positions`, written into `normals`.
/// Allocates nothing.
pub fn compute_normals(positions: &[Vec3A], triangles: &[[u32; 3]], normals: &mut [Vec3A]) {
    normals.fill(Vec3A::ZERO);
    for t in triangles {
        let [a, b, c] = *t;
        let (pa, pb, pc) = (
            positions[a as usize],
            positions[b as usize],
            positions[c as usize],
        );
        // The cross product's length is twice the area, which is the weight we want.
        let n = (pb - pa).cross(pc - pa);
        normals[a as usize] += n;
        normals[b as usize] += n;
        normals[c as usize] += n;
    }
    for n in normals.iter_mut() {
        *n = n.normalize_or(Vec3A::Y);
    }
}

/// The point of triangle `a b c` closest to `p`, as barycentric weights of `a`, `b` and `c`
/// (Ericson, *Real-Time Collision Detection*, 5.1.5: the Voronoi regions of the vertices and
/// edges, then the face). A degenerate triangle gives weights of one of its vertices or edges.
pub fn closest_on_triangle(p: Vec3A, a: Vec3A, b: Vec3A, c: Vec3A) -> [f32; 3] {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return [0.0, 1.0, 0.0];
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return [1.0 - v, v, 0.0];
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return [0.0, 0.0, 1.0];
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return [1.0 - w, 0.0, w];
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && d4 - d3 >= 0.0 && d5 - d6 >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return [0.0, 1.0 - w, w];
    }
    let sum = va + vb + vc;
    if sum.is_nan() || sum <= 0.0 {
        return [1.0, 0.0, 0.0];
    }
    let (v, w) = (vb / sum, vc / sum);
    [1.0 - v - w, v, w]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(w: [f32; 3], a: Vec3A, b: Vec3A, c: Vec3A) -> Vec3A {
        a * w[0] + b * w[1] + c * w[2]
    }

    #[test]
    fn the_closest_point_of_a_triangle_lies_in_the_region_of_the_query() {
        let (a, b, c) = (Vec3A::ZERO, Vec3A::X, Vec3A::Y);
        let cases = [
            // Above the face: straight down.
            (Vec3A::new(0.25, 0.25, 1.0), Vec3A::new(0.25, 0.25, 0.0)),
            // Beyond vertex a, b and c.
            (Vec3A::new(-1.0, -1.0, 0.5), a),
            (Vec3A::new(2.0, -0.5, 0.0), b),
            (Vec3A::new(-0.1, 3.0, -2.0), c),
            // Beside edge ab, ac and bc.
            (Vec3A::new(0.5, -1.0, 0.0), Vec3A::new(0.5, 0.0, 0.0)),
            (Vec3A::new(-2.0, 0.3, 1.0), Vec3A::new(0.0, 0.3, 0.0)),
            (Vec3A::new(1.0, 1.0, 0.0), Vec3A::new(0.5, 0.5, 0.0)),
        ];
        for (p, want) in cases {
            let w = closest_on_triangle(p, a, b, c);
            assert!((w[0] + w[1] + w[2] - 1.0).abs() < 1e-6, "{w:?}");
            let got = at(w, a, b, c);
            assert!(got.distance(want) < 1e-6, "{p:?}: {got:?}, want {want:?}");
        }
    }
}
