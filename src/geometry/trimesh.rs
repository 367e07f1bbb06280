//! Triangle meshes as loaded from disk, before they become particle meshes.

use glam::{Vec2, Vec3, Vec3A};

/// An indexed triangle mesh with named triangle groups.
#[derive(Clone, Debug, Default)]
pub struct TriMesh {
    /// Vertex positions in metres.
    pub positions: Vec<Vec3>,
    /// Per-vertex texture coordinates (empty when the file had none).
    pub uvs: Vec<Vec2>,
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
        Some(TriMesh {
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
