//! The particle-spring simulation: meshes, the paper's three steps, and the whole world.

pub mod cache;
pub mod layers;
pub mod mesh;
pub mod params;
pub mod preset;
pub mod press;
pub mod step;
pub mod workers;
pub mod world;

pub use cache::{seek, FrameCache};
pub use mesh::{BindOptions, ParticleMesh};
pub use params::{
    Behaviour, DistanceMode, Forces, Integrator, MeshParams, ProjectionMode, SolverParams, Wind,
};
pub use preset::{preset_behaviour, GarmentPreset};
pub use workers::Workers;
pub use world::{AttachedFace, FrameStats, StageTimes, World};
