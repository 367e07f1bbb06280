//! Ellipsoids carried by the skeleton, and their world placement each frame.

use glam::{Affine3A, Quat, Vec3, Vec3A};

use super::skeleton::Skeleton;
use crate::geometry::Ellipsoid;

/// An ellipsoid fixed in a joint's frame.
#[derive(Clone, Debug)]
pub struct BoneEllipsoid {
    /// Name, unique within the body.
    pub name: String,
    /// Joint whose frame carries the ellipsoid.
    pub joint: u32,
    /// The ellipsoid in the joint's rest-relative frame: its placement is given in world rest
    /// space and carried by the joint's skinning transform.
    pub rest: Ellipsoid,
}

/// A skeleton with its ellipsoids: the character's anatomy.
#[derive(Clone, Debug)]
pub struct Body {
    /// The joint hierarchy.
    pub skeleton: Skeleton,
    /// Ellipsoids in rest (world) space, each carried by one joint.
    pub ellipsoids: Vec<BoneEllipsoid>,
}

impl Body {
    /// Index of the ellipsoid called `name`.
    pub fn find_ellipsoid(&self, name: &str) -> Option<u32> {
        self.ellipsoids
            .iter()
            .position(|e| e.name == name)
            .map(|i| i as u32)
    }

    /// Places every ellipsoid in the world for the given skinning matrices.
    pub fn pose_ellipsoids(&self, skinning: &[Affine3A], out: &mut [Ellipsoid]) {
        for (e, o) in self.ellipsoids.iter().zip(out.iter_mut()) {
            let m = skinning[e.joint as usize];
            // Skinning matrices are rigid (rotation + translation), so the rotation part is a
            // pure rotation and radii are unchanged.
            let rot = Quat::from_mat3a(&m.matrix3);
            *o = Ellipsoid {
                center: m.transform_point3a(e.rest.center),
                rotation: (rot * e.rest.rotation).normalize(),
                radii: e.rest.radii,
            };
        }
    }

    /// Rest-pose ellipsoids in world space.
    pub fn rest_ellipsoids(&self) -> Vec<Ellipsoid> {
        self.ellipsoids.iter().map(|e| e.rest).collect()
    }
}

/// The body's distance field: the minimum over ellipsoids of the fast signed distance.
pub fn field_min_distance(ellipsoids: &[Ellipsoid], p: Vec3A) -> (f32, u32) {
    let mut best = (f32::INFINITY, 0u32);
    for (i, e) in ellipsoids.iter().enumerate() {
        let d = e.fast_distance(p);
        if d < best.0 {
            best = (d, i as u32);
        }
    }
    best
}

/// Centre of mass of a set of ellipsoids weighted by volume (used to frame the camera).
pub fn ellipsoid_centroid(ellipsoids: &[Ellipsoid]) -> Vec3 {
    let mut sum = Vec3A::ZERO;
    let mut w = 0.0;
    for e in ellipsoids {
        let v = e.radii.x * e.radii.y * e.radii.z;
        sum += e.center * v;
        w += v;
    }
    if w > 0.0 {
        (sum / w).into()
    } else {
        Vec3::ZERO
    }
}
