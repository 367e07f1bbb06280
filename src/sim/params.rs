//! Parameters of the simulation: one struct per concern, units in every field's doc.

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// How a particle moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[repr(u8)]
pub enum Behaviour {
    /// Springs plus a force holding the particle at its rest distance from its parent
    /// ellipsoid; no wind or gravity (the paper's pants and skin).
    #[default]
    Sticky = 0,
    /// Springs plus gravity and wind; no distance force (the paper's blouse and skirt hem).
    Free = 1,
    /// Moves only with the skeleton: no forces, no collision (the paper's hands and feet).
    Geometric = 2,
}

/// Time integrator for the spring pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum Integrator {
    /// Forward (explicit) Euler, as in the paper: positions advance with the old velocity.
    #[default]
    ExplicitEuler,
    /// Semi-implicit (symplectic) Euler: velocity first, then positions with the new velocity.
    /// Stable for stiffer springs at the same step.
    SemiImplicitEuler,
}

/// Which ellipsoids a particle is projected out of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum ProjectionMode {
    /// Only the particle's parent ellipsoid (the paper: one distance evaluation per particle).
    #[default]
    ParentOnly,
    /// Every ellipsoid of the body, for free particles (sticky ones keep to their parent,
    /// whose distance force holds them).
    All,
}

/// How distance to an ellipsoid is measured for the distance force and projection.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum DistanceMode {
    /// Radial distance along the ray from the centre (one square root, no iteration).
    #[default]
    Fast,
    /// Exact Euclidean distance and closest point (a bracketed root find).
    Exact,
}

/// Solver settings shared by every mesh.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverParams {
    /// Frame step in seconds; the simulation always advances by this much per frame.
    pub frame_dt: f32,
    /// Minimum substeps per frame; more are taken when a mesh's stability bound asks for it.
    pub substeps: u32,
    /// Upper limit on substeps, so an impossible stiffness costs bounded time (and shows up
    /// as a warning in `drape check`) instead of stalling the frame.
    pub max_substeps: u32,
    /// Time integrator.
    pub integrator: Integrator,
    /// Projection against the parent ellipsoid only, or against all.
    pub projection: ProjectionMode,
    /// Fast or exact distance.
    pub distance: DistanceMode,
    /// Step (1) of the paper: move particles with the skeleton.
    pub geometric_step: bool,
    /// Step (2): springs, gravity, wind and distance forces.
    pub spring_step: bool,
    /// Step (3): project penetrating particles out of the ellipsoids.
    pub projection_step: bool,
}

impl Default for SolverParams {
    fn default() -> Self {
        Self {
            frame_dt: 1.0 / 60.0,
            substeps: 1,
            max_substeps: 64,
            integrator: Integrator::ExplicitEuler,
            projection: ProjectionMode::ParentOnly,
            distance: DistanceMode::Fast,
            geometric_step: true,
            spring_step: true,
            projection_step: true,
        }
    }
}

/// Wind: a base velocity with travelling gusts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Wind {
    /// Direction the wind blows towards (normalised on use; zero means no wind).
    pub direction: Vec3,
    /// Mean wind speed in m/s.
    pub speed: f32,
    /// Gust strength as a fraction of `speed` (0 = steady wind).
    pub gust_amplitude: f32,
    /// Gust frequency in Hz.
    pub gust_frequency: f32,
}

impl Default for Wind {
    fn default() -> Self {
        Self {
            direction: Vec3::X,
            speed: 0.0,
            gust_amplitude: 0.0,
            gust_frequency: 0.5,
        }
    }
}

/// External forces.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Forces {
    /// Gravitational acceleration in m/s².
    pub gravity: Vec3,
    /// Wind.
    pub wind: Wind,
}

impl Default for Forces {
    fn default() -> Self {
        Self {
            gravity: Vec3::new(0.0, -9.81, 0.0),
            wind: Wind::default(),
        }
    }
}

/// Physical parameters of one particle-spring mesh.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeshParams {
    /// Mass of one particle in kg.
    pub particle_mass: f32,
    /// Stiffness of the structural (edge) springs in N/m.
    pub stiffness: f32,
    /// Viscous damping of each spring on its ends' relative velocity, in N·s/m.
    pub damping: f32,
    /// Whether bend springs join the far vertices of triangles sharing an edge.
    pub bend: bool,
    /// Stiffness of bend springs in N/m.
    pub bend_stiffness: f32,
    /// Stiffness of the force holding sticky particles at their rest distance, in N/m.
    pub distance_stiffness: f32,
    /// Damping of that force along the ellipsoid normal, in N·s/m.
    pub distance_damping: f32,
    /// Added to every sticky particle's rest distance, in metres (loosens or tightens a fit).
    pub rest_offset: f32,
    /// Fraction of the skeleton's motion free particles follow geometrically each frame
    /// (1 = the paper's fully geometric move; lower lets cloth lag and swing).
    pub follow: f32,
    /// Pull towards the particle's geometric target (where the skeleton puts it), in N/m,
    /// like the goal or input-mesh attraction of cloth tools. Zero leaves the garment to its
    /// springs and collisions alone; a little keeps a free blouse from sliding off the body
    /// while it still sags and flaps.
    pub attract: f32,
    /// Pull of sticky particles towards their geometric target, in N/m. The distance force
    /// only acts along the ellipsoid's normal, so a waistband carrying a hanging skirt would
    /// otherwise slide down the body.
    pub hold: f32,
    /// Air drag on free particles in N·s/m (force = drag × relative wind velocity along the
    /// surface normal, plus a tenth of that tangentially).
    pub wind_drag: f32,
    /// Velocity damping of every dynamic particle in 1/s (air resistance, numerical calm).
    pub drag: f32,
    /// Ellipsoids are inflated by this many metres for this mesh's projection, so an outer
    /// garment stays outside the layers beneath it.
    pub collision_offset: f32,
    /// Largest allowed spring stretch (length / rest). Springs past it are shortened after
    /// integration, as in Provot's strain limiting; `None` disables it.
    pub max_stretch: Option<f32>,
    /// Projection for this mesh, overriding the solver's: a free garment that swings across
    /// the body needs every ellipsoid, while skin and sticky garments only need their parent.
    pub projection: Option<ProjectionMode>,
}

impl Default for MeshParams {
    fn default() -> Self {
        Self {
            particle_mass: 0.02,
            stiffness: 20.0,
            damping: 0.15,
            bend: false,
            bend_stiffness: 2.0,
            distance_stiffness: 30.0,
            distance_damping: 0.4,
            rest_offset: 0.0,
            follow: 1.0,
            attract: 0.0,
            hold: 0.0,
            wind_drag: 0.002,
            drag: 0.5,
            collision_offset: 0.0,
            max_stretch: None,
            projection: None,
        }
    }
}

impl MeshParams {
    /// Checks ranges; returns the name and a description of the first bad field.
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        let finite_nonneg = |v: f32| v.is_finite() && v >= 0.0;
        if !(self.particle_mass.is_finite() && self.particle_mass > 0.0) {
            return Err(("particle_mass", "a positive mass in kg"));
        }
        if !finite_nonneg(self.stiffness) {
            return Err(("stiffness", "a non-negative stiffness in N/m"));
        }
        if !finite_nonneg(self.damping) {
            return Err(("damping", "a non-negative damping in N·s/m"));
        }
        if !finite_nonneg(self.bend_stiffness) {
            return Err(("bend_stiffness", "a non-negative stiffness in N/m"));
        }
        if !finite_nonneg(self.distance_stiffness) {
            return Err(("distance_stiffness", "a non-negative stiffness in N/m"));
        }
        if !finite_nonneg(self.distance_damping) {
            return Err(("distance_damping", "a non-negative damping in N·s/m"));
        }
        if !self.rest_offset.is_finite() {
            return Err(("rest_offset", "a finite offset in metres"));
        }
        if !(self.follow.is_finite() && (0.0..=1.0).contains(&self.follow)) {
            return Err(("follow", "a fraction between 0 and 1"));
        }
        if !finite_nonneg(self.hold) {
            return Err(("hold", "a non-negative stiffness in N/m"));
        }
        if !finite_nonneg(self.attract) {
            return Err(("attract", "a non-negative stiffness in N/m"));
        }
        if !finite_nonneg(self.wind_drag) || !finite_nonneg(self.drag) {
            return Err(("drag", "non-negative drag coefficients"));
        }
        if !finite_nonneg(self.collision_offset) {
            return Err(("collision_offset", "a non-negative offset in metres"));
        }
        if let Some(s) = self.max_stretch {
            if !(s.is_finite() && s >= 1.0) {
                return Err(("max_stretch", "a stretch ratio of at least 1.0"));
            }
        }
        Ok(())
    }
}

impl SolverParams {
    /// Checks ranges; returns the name and a description of the first bad field.
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        if !(self.frame_dt.is_finite() && self.frame_dt > 0.0 && self.frame_dt <= 0.1) {
            return Err((
                "frame_dt",
                "a frame step in seconds, above 0 and at most 0.1",
            ));
        }
        if self.substeps == 0 || self.substeps > self.max_substeps {
            return Err(("substeps", "at least 1 and at most max_substeps"));
        }
        if self.max_substeps == 0 || self.max_substeps > 4096 {
            return Err(("max_substeps", "between 1 and 4096"));
        }
        Ok(())
    }
}

impl Forces {
    /// Checks ranges; returns the name and a description of the first bad field.
    pub fn validate(&self) -> Result<(), (&'static str, &'static str)> {
        if !self.gravity.is_finite() {
            return Err(("gravity", "a finite acceleration in m/s²"));
        }
        let w = &self.wind;
        if !(w.direction.is_finite() && w.speed.is_finite() && w.speed >= 0.0) {
            return Err(("wind", "a finite direction and a non-negative speed in m/s"));
        }
        if !(w.gust_amplitude.is_finite()
            && w.gust_amplitude >= 0.0
            && w.gust_frequency.is_finite()
            && w.gust_frequency >= 0.0)
        {
            return Err(("wind", "non-negative gust amplitude and frequency"));
        }
        Ok(())
    }
}
