//! What the interactive viewer needs besides pixels and widgets: the orbit camera, the
//! timeline, behaviour painting, debug colourings and the open document (reload and save).
//! None of it touches the GPU or the window, so all of it is tested headless.

pub mod camera;
pub mod document;
pub mod heat;
pub mod joints;
pub mod paint;
pub mod playback;

pub use camera::{project_point, view_ray, OrbitCamera, ViewPreset};
pub use document::{backup_path, write_atomic, Document, Reload, SaveError};
pub use heat::Shading;
pub use joints::JointEdit;
pub use paint::{pick, Brush, Stroke};
pub use playback::Playback;
