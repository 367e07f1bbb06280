//! Drape: interactive preview of clothed, talking characters.
//!
//! Anatomy is approximated by ellipsoids carried by a skeleton; skin and garments are
//! particle-spring meshes moved geometrically, corrected by an explicit-Euler spring pass, and
//! projected out of the ellipsoids (Rudomin and Castillo's hybrid method).

pub mod dump;
pub mod export;
pub mod face;
pub mod geometry;
pub mod gpu;
pub mod particles;
pub mod present;
pub mod range;
pub mod render;
pub mod rig;
pub mod scene;
pub mod sim;
pub mod soak;
pub mod ui;
pub mod view;
