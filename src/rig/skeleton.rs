//! Joint hierarchy and forward kinematics.

use glam::{Affine3A, Quat, Vec3, Vec3A};

/// A joint hierarchy in its rest pose. Joints are stored parents-first, so forward kinematics
/// is one pass in index order.
#[derive(Clone, Debug, Default)]
pub struct Skeleton {
    /// Joint names, unique.
    pub names: Vec<String>,
    /// Parent index per joint; `u32::MAX` for the root(s).
    pub parents: Vec<u32>,
    /// Rest translation of each joint relative to its parent (metres, parent frame).
    pub rest_offsets: Vec<Vec3A>,
    /// Rest rotation of each joint relative to its parent.
    pub rest_rotations: Vec<Quat>,
    /// Rest-pose world transforms, derived once from the above.
    pub rest_world: Vec<Affine3A>,
    /// Inverses of `rest_world`, for skinning.
    pub rest_world_inv: Vec<Affine3A>,
}

/// Marker for "no parent".
pub const NO_PARENT: u32 = u32::MAX;

impl Skeleton {
    /// Builds a skeleton from parents-first joint data and derives the rest transforms.
    /// The caller guarantees every parent index is smaller than its child's index.
    pub fn new(
        names: Vec<String>,
        parents: Vec<u32>,
        rest_offsets: Vec<Vec3>,
        rest_rotations: Vec<Quat>,
    ) -> Self {
        let mut s = Self {
            names,
            parents,
            rest_offsets: rest_offsets.into_iter().map(Vec3A::from).collect(),
            rest_rotations,
            rest_world: Vec::new(),
            rest_world_inv: Vec::new(),
        };
        let mut world = vec![Affine3A::IDENTITY; s.len()];
        s.forward_kinematics(&s.rest_rotations.clone(), Vec3A::ZERO, &mut world);
        s.rest_world_inv = world.iter().map(|m| m.inverse()).collect();
        s.rest_world = world;
        s
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// Whether the skeleton has no joints.
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Index of the joint called `name`.
    pub fn find(&self, name: &str) -> Option<u32> {
        self.names.iter().position(|n| n == name).map(|i| i as u32)
    }

    /// World transforms from local joint rotations; `root_translation` is added to the root's
    /// rest offset. Allocates nothing.
    pub fn forward_kinematics(
        &self,
        local_rotations: &[Quat],
        root_translation: Vec3A,
        world: &mut [Affine3A],
    ) {
        for j in 0..self.len() {
            let parent = self.parents[j];
            let mut offset = self.rest_offsets[j];
            if parent == NO_PARENT {
                offset += root_translation;
            }
            let local = Affine3A::from_rotation_translation(local_rotations[j], offset.into());
            world[j] = if parent == NO_PARENT {
                local
            } else {
                world[parent as usize] * local
            };
        }
    }

    /// Skinning matrices (posed world times inverse rest world) for a set of world transforms.
    pub fn skinning_matrices(&self, world: &[Affine3A], out: &mut [Affine3A]) {
        for j in 0..self.len() {
            out[j] = world[j] * self.rest_world_inv[j];
        }
    }
}
