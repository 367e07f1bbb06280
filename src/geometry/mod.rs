//! Pure geometry: ellipsoids, the distance field they form, and triangle meshes.

pub mod ellipsoid;
pub mod field;
pub mod trimesh;

pub use ellipsoid::{Ellipsoid, EllipsoidFrame};
pub use trimesh::{closest_on_triangle, compute_normals, TriMesh};
