//! The MPEG-4 face (section 4 of the paper): a generic mask with feature points and
//! pseudo-muscles, fitted to a speaker and driven at 60 Hz by tracked feature points, with
//! skull and jaw ellipsoids the skin may not penetrate. Pure: no files, no GPU.

pub mod audio;
pub mod fdp;
pub mod fold;
pub mod landmarks;
pub mod model;
pub mod scan;
pub mod sim;
pub mod speech;

pub use model::{FaceModel, FaceParams, Muscle};
pub use sim::{FaceSim, FitReport, Track};
