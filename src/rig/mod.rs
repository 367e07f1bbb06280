//! The rig: skeleton, motion clips, and the ellipsoids the skeleton carries.

pub mod body;
pub mod clip;
pub mod fit;
pub mod motion;
pub mod retarget;
pub mod skeleton;

pub use body::{Body, BoneEllipsoid};
pub use clip::Clip;
pub use motion::{SourceMotion, UpAxis};
pub use skeleton::{Skeleton, NO_PARENT};
