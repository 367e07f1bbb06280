//! Parameters of the simulation: one struct per concern, units in every field's doc.

use glam::Vec3;
use serde::{Deserialize, Serialize};

/// The integrator and distance measure belong to the particle core the face shares.
pub use crate::particles::{DistanceMode, Integrator};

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

/// Which ellipsoids a particle is projected out of.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum ProjectionMode {
    /// Only the particle's parent ellipsoid (the paper: one distance evaluation per particle).
    #[default]
    ParentOnly,
    /// The body's whole field: the union of every ellipsoid, smoothed where two parts meet
    /// at a joint so cloth bridges the crease (see `geometry::field`). A sticky particle
    /// ignores the parts other than its parent that it lay in at rest (skin at a joint
    /// lies inside the next part, and its distance force holds it there).
    All,
}

/// Solver settings shared by every mesh.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverParams {
    /// Frame step in seconds; the simulation always advances by this much per frame.
    #[serde(deserialize_with = "crate::range::de::frame_dt")]
    pub frame_dt: f32,
    /// Minimum substeps per frame; more are taken when a mesh's stability bound asks for it.
    #[serde(deserialize_with = "crate::range::de::substeps")]
    pub substeps: u32,
    /// Upper limit on substeps, so an impossible stiffness costs bounded time (and shows up
    /// as a warning in `drape check`) instead of stalling the frame.
    #[serde(deserialize_with = "crate::range::de::substeps")]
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
    /// Frames simulated in the first pose before frame 1, with the collision shells growing
    /// from nothing to their full offset over the first half, so garments that start inside
    /// their shells are eased out instead of thrown out (the pre-roll of cloth tools).
    #[serde(deserialize_with = "crate::range::de::settle_frames")]
    pub settle_frames: u32,
    /// Most Gauss-Seidel passes of strain limiting per frame, after the projection: each
    /// pass shortens the structural springs stretched past their mesh's `max_stretch`, and
    /// the passes stop as soon as none is more than 3% over, so a calm frame takes one or
    /// two and a violent one (a squat, a gust) as many as it needs up to this. Up to eight more,
    /// projecting onto the surfaces alone, follow. 0 turns limiting off.
    #[serde(deserialize_with = "crate::range::de::constraint_iterations")]
    pub constraint_iterations: u32,
}

impl Default for SolverParams {
    fn default() -> Self {
        Self {
            frame_dt: 1.0 / 60.0,
            substeps: 1,
            max_substeps: 64,
            integrator: Integrator::SemiImplicitEuler,
            projection: ProjectionMode::ParentOnly,
            distance: DistanceMode::Fast,
            geometric_step: true,
            spring_step: true,
            projection_step: true,
            settle_frames: 90,
            constraint_iterations: 32,
        }
    }
}

/// Wind: a base velocity with travelling gusts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Wind {
    /// Direction the wind blows towards (normalised on use; zero means no wind).
    #[serde(deserialize_with = "crate::range::de::wind_direction")]
    pub direction: Vec3,
    /// Mean wind speed in m/s.
    #[serde(deserialize_with = "crate::range::de::wind_speed")]
    pub speed: f32,
    /// Gust strength as a fraction of `speed` (0 = steady wind).
    #[serde(deserialize_with = "crate::range::de::gust_amplitude")]
    pub gust_amplitude: f32,
    /// Gust frequency in Hz.
    #[serde(deserialize_with = "crate::range::de::gust_frequency")]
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
    #[serde(deserialize_with = "crate::range::de::gravity")]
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
    #[serde(deserialize_with = "crate::range::de::particle_mass")]
    pub particle_mass: f32,
    /// Stiffness of the structural (edge) springs in N/m.
    #[serde(deserialize_with = "crate::range::de::stiffness")]
    pub stiffness: f32,
    /// Viscous damping of each spring on its ends' relative velocity, in N·s/m.
    #[serde(deserialize_with = "crate::range::de::spring_damping")]
    pub damping: f32,
    /// Whether bend springs join the far vertices of triangles sharing an edge.
    pub bend: bool,
    /// Stiffness of bend springs in N/m.
    #[serde(deserialize_with = "crate::range::de::stiffness")]
    pub bend_stiffness: f32,
    /// Stiffness of the force holding sticky particles at their rest distance, in N/m.
    #[serde(deserialize_with = "crate::range::de::stiffness")]
    pub distance_stiffness: f32,
    /// Damping of that force along the ellipsoid normal, in N·s/m.
    #[serde(deserialize_with = "crate::range::de::distance_damping")]
    pub distance_damping: f32,
    /// Added to every sticky particle's rest distance, in metres (loosens or tightens a fit).
    #[serde(deserialize_with = "crate::range::de::rest_offset")]
    pub rest_offset: f32,
    /// Fraction of the skeleton's motion free particles follow geometrically each frame
    /// (1 = the paper's fully geometric move; lower lets cloth lag and swing).
    #[serde(deserialize_with = "crate::range::de::fraction")]
    pub follow: f32,
    /// Pull towards the particle's geometric target (where the skeleton puts it), in N/m,
    /// like the goal or input-mesh attraction of cloth tools. Zero leaves the garment to its
    /// springs and collisions alone; a little keeps a free blouse from sliding off the body
    /// while it still sags and flaps.
    #[serde(deserialize_with = "crate::range::de::stiffness")]
    pub attract: f32,
    /// Pull of sticky particles towards their geometric target along the body's surface, in
    /// N/m, critically damped. The distance force only acts along the ellipsoid's normal, so
    /// a waistband carrying a hanging skirt would otherwise slide down the body, and with
    /// the springs undamped skin would drift round a limb.
    #[serde(deserialize_with = "crate::range::de::stiffness")]
    pub hold: f32,
    /// Air drag on free particles in N·s/m (force = drag × relative wind velocity along the
    /// surface normal, plus a tenth of that tangentially).
    #[serde(deserialize_with = "crate::range::de::wind_drag")]
    pub wind_drag: f32,
    /// Velocity damping of every dynamic particle in 1/s (air resistance, numerical calm).
    #[serde(deserialize_with = "crate::range::de::drag")]
    pub drag: f32,
    /// Ellipsoids are inflated by this many metres for this mesh's projection (never more
    /// than a particle's own gap from them at rest, see `ParticleMesh::shell`). A rough
    /// stand-in for the layers beneath; the layer backstop (`layer_gap`) keeps a garment
    /// outside the actual skin and inner garments.
    #[serde(deserialize_with = "crate::range::de::collision_offset")]
    pub collision_offset: f32,
    /// Least distance (metres) kept between this mesh and the surface of every inner layer
    /// (the skin, the garments beneath), measured along the inner surface's normal.
    #[serde(deserialize_with = "crate::range::de::layer_gap")]
    pub layer_gap: f32,
    /// Largest allowed spring stretch (length / rest). Springs past it are shortened after
    /// integration, as in Provot's strain limiting; `None` disables it.
    #[serde(deserialize_with = "crate::range::de::max_stretch")]
    pub max_stretch: Option<f32>,
    /// Projection for this mesh, overriding the solver's: a free garment that swings across
    /// the body needs every ellipsoid, while skin and sticky garments only need their parent.
    pub projection: Option<ProjectionMode>,
    /// A cloth given per area and per strain: when present, the per-particle masses,
    /// per-spring stiffness and damping and the per-particle forces above are derived from
    /// it and the mesh's rest areas at build (and shown in their fields), so the same cloth
    /// meshed finely or coarsely hangs and swings alike.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cloth: Option<ClothMaterial>,
}

/// A cloth's physical properties per area and per strain, independent of its mesh.
///
/// A spring between two particles stands for the strip of cloth around its edge: one third
/// of the area of each triangle beside it, `A`. Its stiffness is `stretch × A / L²` (L its
/// rest length), which makes a regular mesh's membrane stiffness `stretch` whatever its
/// resolution; its damping is `damping_ratio` of its critical damping plus
/// `stretch_damping × A / L²`. A particle's mass is
/// `density ×` its third of the triangles around it. The per-particle forces (the sticky
/// distance force, goal pulls, air drag) scale with the mesh's mean particle area.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClothMaterial {
    /// Areal density in kg/m² (cotton shirting about 0.12, denim about 0.4).
    #[serde(deserialize_with = "crate::range::de::areal_density")]
    pub density: f32,
    /// Stretch stiffness in N/m: the force per metre of width that would stretch the cloth
    /// to twice its length.
    #[serde(deserialize_with = "crate::range::de::membrane_stiffness")]
    pub stretch: f32,
    /// Spring damping as a share of each spring's critical damping (`2√(k m)`, m the
    /// reduced mass of its ends): every spring mode is damped alike however fine the mesh
    /// (a viscous damping per area would weigh ever more on a finer mesh's lighter
    /// particles and force ever smaller time steps).
    #[serde(deserialize_with = "crate::range::de::damping_ratio")]
    pub damping_ratio: f32,
    /// Viscous stretch damping in N·s/m (force per metre of width per unit strain rate),
    /// added to the above: the same cloth damps alike at any resolution, but a fine mesh
    /// needs proportionally more substeps for it.
    #[serde(deserialize_with = "crate::range::de::membrane_damping")]
    pub stretch_damping: f32,
    /// Bend springs' stiffness in N/m, by the same area rule (when `bend` is on).
    #[serde(deserialize_with = "crate::range::de::membrane_stiffness")]
    pub bend: f32,
    /// Sticky particles' distance force in N/m per m² of cloth.
    #[serde(deserialize_with = "crate::range::de::areal_stiffness")]
    pub distance: f32,
    /// Damping of that force in N·s/m per m².
    #[serde(deserialize_with = "crate::range::de::areal_damping")]
    pub distance_damping: f32,
    /// Free particles' pull towards their geometric target in N/m per m².
    #[serde(deserialize_with = "crate::range::de::areal_stiffness")]
    pub attract: f32,
    /// Sticky particles' pull towards their geometric target in N/m per m².
    #[serde(deserialize_with = "crate::range::de::areal_stiffness")]
    pub hold: f32,
    /// Air drag in N·s/m per m².
    #[serde(deserialize_with = "crate::range::de::areal_damping")]
    pub wind_drag: f32,
}

impl Default for ClothMaterial {
    fn default() -> Self {
        // A light cotton, 120 g/m², that stretches 1% under a metre of its own weight.
        Self {
            density: 0.12,
            stretch: 100.0,
            damping_ratio: 0.05,
            stretch_damping: 0.0,
            bend: 2.0,
            distance: 2.0e4,
            distance_damping: 20.0,
            attract: 0.0,
            hold: 2.0e3,
            wind_drag: 2.0,
        }
    }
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
            layer_gap: 0.004,
            max_stretch: None,
            projection: None,
            cloth: None,
        }
    }
}

impl MeshParams {
    /// Checks ranges (the same [`crate::range`] limits files are read with); returns the
    /// name of the first bad field and what is expected.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        use crate::range::*;
        let scalars: [(&'static str, f32, &Limit); 14] = [
            ("particle_mass", self.particle_mass, &PARTICLE_MASS),
            ("stiffness", self.stiffness, &STIFFNESS),
            ("damping", self.damping, &SPRING_DAMPING),
            ("bend_stiffness", self.bend_stiffness, &STIFFNESS),
            ("distance_stiffness", self.distance_stiffness, &STIFFNESS),
            ("distance_damping", self.distance_damping, &DISTANCE_DAMPING),
            ("rest_offset", self.rest_offset, &REST_OFFSET),
            ("follow", self.follow, &FRACTION),
            ("attract", self.attract, &STIFFNESS),
            ("hold", self.hold, &STIFFNESS),
            ("wind_drag", self.wind_drag, &WIND_DRAG),
            ("drag", self.drag, &DRAG),
            ("collision_offset", self.collision_offset, &COLLISION_OFFSET),
            ("layer_gap", self.layer_gap, &LAYER_GAP),
        ];
        for (name, v, limit) in scalars {
            limit.check(v as f64).map_err(|e| (name, e))?;
        }
        if let Some(s) = self.max_stretch {
            MAX_STRETCH
                .check(s as f64)
                .map_err(|e| ("max_stretch", e))?;
        }
        if let Some(c) = &self.cloth {
            let fields: [(&'static str, f32, &Limit); 10] = [
                ("density", c.density, &AREAL_DENSITY),
                ("stretch", c.stretch, &MEMBRANE_STIFFNESS),
                ("damping_ratio", c.damping_ratio, &DAMPING_RATIO),
                ("stretch_damping", c.stretch_damping, &MEMBRANE_DAMPING),
                ("bend", c.bend, &MEMBRANE_STIFFNESS),
                ("distance", c.distance, &AREAL_STIFFNESS),
                ("distance_damping", c.distance_damping, &AREAL_DAMPING),
                ("attract", c.attract, &AREAL_STIFFNESS),
                ("hold", c.hold, &AREAL_STIFFNESS),
                ("wind_drag", c.wind_drag, &AREAL_DAMPING),
            ];
            for (name, v, limit) in fields {
                limit.check(v as f64).map_err(|e| (name, e))?;
            }
        }
        Ok(())
    }
}

impl SolverParams {
    /// Checks ranges; returns the name of the first bad field and what is expected.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        use crate::range::*;
        FRAME_DT
            .check(self.frame_dt as f64)
            .map_err(|e| ("frame_dt", e))?;
        SUBSTEPS
            .check(self.substeps as f64)
            .map_err(|e| ("substeps", e))?;
        SUBSTEPS
            .check(self.max_substeps as f64)
            .map_err(|e| ("max_substeps", e))?;
        CONSTRAINT_ITERATIONS
            .check(self.constraint_iterations as f64)
            .map_err(|e| ("constraint_iterations", e))?;
        if self.substeps > self.max_substeps {
            return Err((
                "substeps",
                format!(
                    "{} substeps exceed max_substeps ({}): expected substeps at most max_substeps",
                    self.substeps, self.max_substeps
                ),
            ));
        }
        Ok(())
    }
}

impl Forces {
    /// Checks ranges; returns the name of the first bad field and what is expected.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        use crate::range::*;
        check_vec3(&GRAVITY, self.gravity).map_err(|e| ("gravity", e))?;
        let w = &self.wind;
        check_vec3(&DIRECTION, w.direction).map_err(|e| ("direction", e))?;
        WIND_SPEED.check(w.speed as f64).map_err(|e| ("speed", e))?;
        GUST_AMPLITUDE
            .check(w.gust_amplitude as f64)
            .map_err(|e| ("gust_amplitude", e))?;
        GUST_FREQUENCY
            .check(w.gust_frequency as f64)
            .map_err(|e| ("gust_frequency", e))?;
        Ok(())
    }
}
