//! Motion as a capture file holds it, before retargeting: the file's own skeleton, units and
//! axes. The BVH and glTF importers produce a [`SourceMotion`]; [`super::retarget`] turns it
//! into a [`super::Clip`] for the character's skeleton.

use glam::{Quat, Vec3};

use super::NO_PARENT;

/// Which axis of the source points up.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum UpAxis {
    /// +Y up (BVH from most tools, glTF).
    Y,
    /// +Z up (3ds Max, Blender exports without axis conversion, some SMPL exports).
    Z,
}

/// A source motion: a joint hierarchy with its rest pose, and per-frame local transforms.
///
/// Joints are parents-first (a parent's index is smaller than its child's), so forward
/// kinematics is one pass in index order. Frames are evenly spaced at `fps`; the per-frame
/// arrays are frame-major (`rotations[frame * joints + joint]`).
#[derive(Clone, Debug, Default)]
pub struct SourceMotion {
    /// Joint names as the file spells them (unique).
    pub names: Vec<String>,
    /// Parent per joint; [`NO_PARENT`] for a root.
    pub parents: Vec<u32>,
    /// Rest translation of each joint in its parent's frame, in source units.
    pub offsets: Vec<Vec3>,
    /// Rest rotation of each joint relative to its parent (identity for BVH, whose rest pose
    /// is the zero pose; the node rotation for glTF).
    pub rest_rotations: Vec<Quat>,
    /// Per joint, the offset of its end point in its own frame when the file gives one (a
    /// BVH `End Site`), in source units: it gives a leaf bone (a head, a toe) its direction.
    pub end_sites: Vec<Option<Vec3>>,
    /// Frames per second of the per-frame arrays (> 0).
    pub fps: f64,
    /// Local rotation of every joint in every frame, `frames * joints` long.
    pub rotations: Vec<Quat>,
    /// Local translation of every joint in every frame, `frames * joints` long, in source
    /// units (a joint without position channels keeps its rest offset).
    pub translations: Vec<Vec3>,
    /// Metres per source unit when the file says (glTF is in metres); `None` for BVH, whose
    /// unit is whatever the capture studio chose.
    pub metres_per_unit: Option<f32>,
    /// The up axis when the file says (glTF is Y-up).
    pub up: Option<UpAxis>,
}

impl SourceMotion {
    /// Number of joints.
    pub fn joints(&self) -> usize {
        self.names.len()
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.rotations.len().checked_div(self.joints()).unwrap_or(0)
    }

    /// Index of the joint called `name`.
    pub fn find(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Whether every value is finite and every rotation a unit quaternion (to 1e-3).
    pub fn values_are_sound(&self) -> bool {
        let unit = |q: &Quat| q.is_finite() && (q.length_squared() - 1.0).abs() < 2e-3;
        self.offsets.iter().all(|v| v.is_finite())
            && self.translations.iter().all(|v| v.is_finite())
            && self.end_sites.iter().flatten().all(|v| v.is_finite())
            && self.rest_rotations.iter().all(unit)
            && self.rotations.iter().all(unit)
    }

    /// Whether the arrays agree with each other, the hierarchy is parents-first and the
    /// values are sound ([`Self::values_are_sound`]); the importers guarantee it, and the
    /// retargeter refuses a motion that breaks it.
    pub fn is_consistent(&self) -> bool {
        self.structure_is_consistent() && self.values_are_sound()
    }

    /// Whether the arrays agree with each other and the hierarchy is parents-first.
    pub fn structure_is_consistent(&self) -> bool {
        let n = self.joints();
        n > 0
            && self.parents.len() == n
            && self.offsets.len() == n
            && self.rest_rotations.len() == n
            && self.end_sites.len() == n
            && self.fps.is_finite()
            && self.fps > 0.0
            && self.rotations.len().is_multiple_of(n)
            && self.translations.len() == self.rotations.len()
            && self
                .parents
                .iter()
                .enumerate()
                .all(|(j, &p)| p == NO_PARENT || (p as usize) < j)
    }
}
