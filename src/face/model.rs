//! The generic face: a particle-spring mask with MPEG-4 feature points, pseudo-muscles and
//! skull and jaw ellipsoids, plus the parameters of its simulation.

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use super::fdp::FpId;
use crate::geometry::Ellipsoid;
use crate::particles::Integrator;

/// A pseudo-muscle (Waters, Parke): extra springs from its head and tail feature points to
/// the vertices it moves, processed with the mesh's own springs.
#[derive(Clone, Debug, PartialEq)]
pub struct Muscle {
    /// Name, e.g. `zygomatic_major_l`.
    pub name: String,
    /// Attachment feature point (the end that stays), if any.
    pub head: Option<FpId>,
    /// Moving end, if any.
    pub tail: Option<FpId>,
    /// Vertices it moves.
    pub vertices: Vec<u32>,
    /// Spring stiffness per vertex, N/m.
    pub stiffness: f32,
}

/// The allowed range of each [`FaceParams`] field. Each is used twice, as in
/// [`crate::range`]: by the field's `deserialize_with` function (so a face file's bad value
/// is reported at ron's own line and column) and by [`FaceParams::check`] (values built in
/// code).
pub mod limits {
    use crate::range::{self, Limit};

    /// Mass of one face particle.
    pub const PARTICLE_MASS: Limit = range::PARTICLE_MASS;
    /// Edge spring stiffness.
    pub const STIFFNESS: Limit = range::STIFFNESS;
    /// Edge spring damping.
    pub const DAMPING: Limit = range::SPRING_DAMPING;
    /// Factor on every muscle's stiffness.
    pub const MUSCLE_SCALE: Limit = Limit {
        min: 0.0,
        max: 100.0,
        what: "a muscle stiffness factor",
    };
    /// Velocity damping.
    pub const DRAG: Limit = range::DRAG;
    /// Stiffness of the spring holding a vertex where the feature points put it.
    pub const HOLD: Limit = range::STIFFNESS;
    /// Distance within which vertices follow a feature point.
    pub const INFLUENCE_RADIUS: Limit = Limit {
        min: 1e-4,
        max: 1.0,
        what: "an influence radius in metres",
    };
    /// Integrator substeps per 60 Hz frame.
    pub const SUBSTEPS: Limit = Limit {
        min: 1.0,
        max: 256.0,
        what: "a whole number of substeps per frame",
    };
    /// Interpolation steps of the fitting.
    pub const FIT_STEPS: Limit = Limit {
        min: 1.0,
        max: MAX_FIT_STEPS as f64,
        what: "a whole number of fitting steps",
    };
    /// Speed below which the fitting's relaxation stops.
    pub const FIT_TOLERANCE: Limit = Limit {
        min: 1e-7,
        max: 1.0,
        what: "a residual speed in m/s",
    };
    /// Relaxation iterations per fitting step.
    pub const FIT_MAX_ITERATIONS: Limit = Limit {
        min: 1.0,
        max: MAX_FIT_ITERATIONS as f64,
        what: "a whole number of relaxation iterations per fitting step",
    };
    /// Inflation of the ellipsoids for the face's projection.
    pub const COLLISION_OFFSET: Limit = range::COLLISION_OFFSET;

    /// The most fitting steps.
    pub const MAX_FIT_STEPS: u32 = 16;
    /// The most relaxation iterations in one fitting step.
    pub const MAX_FIT_ITERATIONS: u32 = 10_000;
    /// The most relaxation iterations of a whole fitting (`fit_steps × fit_max_iterations`):
    /// about a second for the shipped 526-vertex mask (the default uses 24,000).
    pub const FIT_ITERATION_BUDGET: u32 = 100_000;
}

/// `deserialize_with` functions for [`FaceParams`], one per field.
mod de {
    use serde::de::Error as _;
    use serde::{Deserialize, Deserializer};

    use super::limits::*;
    use crate::range::Limit;

    /// A real number inside `limit`, read as `f64` so the message shows it as written.
    fn real<'de, D: Deserializer<'de>>(d: D, field: &str, limit: &Limit) -> Result<f32, D::Error> {
        let v = f64::deserialize(d)?;
        limit.check(v).map_err(|e| out_of_range::<D>(field, e))?;
        Ok(v as f32)
    }

    /// A whole number inside `limit` (whose bounds are whole and non-negative).
    fn whole<'de, D: Deserializer<'de>>(d: D, field: &str, limit: &Limit) -> Result<u32, D::Error> {
        let v = i64::deserialize(d)?;
        limit
            .check(v as f64)
            .map_err(|e| out_of_range::<D>(field, e))?;
        u32::try_from(v).map_err(|_| out_of_range::<D>(field, limit.expected()))
    }

    fn out_of_range<'de, D: Deserializer<'de>>(field: &str, msg: String) -> D::Error {
        D::Error::custom(format!("face parameter `{field}`: {msg}"))
    }

    macro_rules! fns {
        ($( $name:ident : $kind:ident => $limit:expr; )*) => {
            $(
                pub(super) fn $name<'de, D: Deserializer<'de>>(d: D) -> Result<
                    fns!(@ty $kind), D::Error> {
                    $kind(d, stringify!($name), &$limit)
                }
            )*
        };
        (@ty real) => { f32 };
        (@ty whole) => { u32 };
    }

    fns! {
        particle_mass: real => PARTICLE_MASS;
        stiffness: real => STIFFNESS;
        damping: real => DAMPING;
        muscle_scale: real => MUSCLE_SCALE;
        drag: real => DRAG;
        hold: real => HOLD;
        influence_radius: real => INFLUENCE_RADIUS;
        substeps: whole => SUBSTEPS;
        fit_steps: whole => FIT_STEPS;
        fit_tolerance: real => FIT_TOLERANCE;
        fit_max_iterations: whole => FIT_MAX_ITERATIONS;
        collision_offset: real => COLLISION_OFFSET;
    }
}

/// Simulation parameters of a face. Units in each field; the allowed ranges are in
/// [`limits`], checked while a face file is read.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaceParams {
    /// Mass of one face particle, kg.
    #[serde(deserialize_with = "de::particle_mass")]
    pub particle_mass: f32,
    /// Stiffness of the edge springs, N/m.
    #[serde(deserialize_with = "de::stiffness")]
    pub stiffness: f32,
    /// Damping of the edge springs on their ends' whole relative velocity, N·s/m; muscle
    /// springs get the same ratio of damping to stiffness.
    #[serde(deserialize_with = "de::damping")]
    pub damping: f32,
    /// Multiplies every muscle's stiffness (0 turns the muscles off).
    #[serde(deserialize_with = "de::muscle_scale")]
    pub muscle_scale: f32,
    /// Velocity damping of every particle, 1/s.
    #[serde(deserialize_with = "de::drag")]
    pub drag: f32,
    /// Stiffness of a spring from each moving vertex to where the feature points put it
    /// (its rest place moved by its weighted share of their displacements), N/m: the
    /// edge springs alone, kept at their neutral lengths, buckle the skin out of its
    /// surface where the points squeeze it (beside a smiling mouth's corners); this holds
    /// it to the smooth interpolation while the springs and muscles still act around it.
    #[serde(deserialize_with = "de::hold")]
    pub hold: f32,
    /// Vertices farther than this (metres) from every driven feature point do not follow
    /// the track; nearer ones take the biharmonic blend of the driven points' motion.
    #[serde(deserialize_with = "de::influence_radius")]
    pub influence_radius: f32,
    /// Integrator substeps per 60 Hz frame.
    #[serde(deserialize_with = "de::substeps")]
    pub substeps: u32,
    /// Time integrator of the spring pass: `ExplicitEuler` (forward Euler, the paper's and
    /// the default: the defaults are chosen for its bound, `h < √2/ω` at one substep) or
    /// `SemiImplicitEuler` (symplectic, stable up to `h < 2/ω`). Either value is allowed.
    pub integrator: Integrator,
    /// Interpolation steps from the generic to the speaker's feature points when fitting.
    #[serde(deserialize_with = "de::fit_steps")]
    pub fit_steps: u32,
    /// Relaxation stops when no particle moves faster than this (m/s).
    #[serde(deserialize_with = "de::fit_tolerance")]
    pub fit_tolerance: f32,
    /// Most relaxation iterations per fitting step; `fit_steps × fit_max_iterations` is at
    /// most [`limits::FIT_ITERATION_BUDGET`].
    #[serde(deserialize_with = "de::fit_max_iterations")]
    pub fit_max_iterations: u32,
    /// Ellipsoids are inflated by this much (metres) for the face's projection.
    #[serde(deserialize_with = "de::collision_offset")]
    pub collision_offset: f32,
    /// Strain limit of the mask's edges (length / rest length), as a body mesh's
    /// `max_stretch`: a vertex beside a tracked point that jumps is pulled along instead of
    /// leaving the edge between them stretched. `None` turns it off. At 1.25 the sample
    /// track's wide vowels left 1% of the edges 15% or more stretched (the lower face
    /// elongating as the jaw opens, taken up by the edges nearest the tracked points); at
    /// 1.08 the limit spreads it over the face around them, and only edges between tracked
    /// points the track itself pulls apart stay longer.
    #[serde(deserialize_with = "crate::range::de::max_stretch")]
    pub max_stretch: Option<f32>,
}

impl Default for FaceParams {
    fn default() -> Self {
        Self {
            particle_mass: 0.025,
            stiffness: 6.0,
            damping: 0.11,
            muscle_scale: 1.0,
            drag: 4.0,
            hold: 20.0,
            influence_radius: 0.032,
            substeps: 1,
            integrator: Integrator::ExplicitEuler,
            fit_steps: 8,
            fit_tolerance: 2e-4,
            fit_max_iterations: 3000,
            collision_offset: 0.001,
            max_stretch: Some(1.08),
        }
    }
}

impl FaceParams {
    /// The first parameter out of its range (the same [`limits`] a face file is read
    /// with), or the fitting's iterations over their budget, with what was expected.
    pub fn check(&self) -> Result<(), (&'static str, String)> {
        use limits::*;
        let reals = [
            ("particle_mass", self.particle_mass, PARTICLE_MASS),
            ("stiffness", self.stiffness, STIFFNESS),
            ("damping", self.damping, DAMPING),
            ("muscle_scale", self.muscle_scale, MUSCLE_SCALE),
            ("drag", self.drag, DRAG),
            ("hold", self.hold, HOLD),
            ("influence_radius", self.influence_radius, INFLUENCE_RADIUS),
            ("fit_tolerance", self.fit_tolerance, FIT_TOLERANCE),
            ("collision_offset", self.collision_offset, COLLISION_OFFSET),
        ];
        for (field, v, limit) in reals {
            limit.check(v as f64).map_err(|e| (field, e))?;
        }
        if let Some(s) = self.max_stretch {
            crate::range::MAX_STRETCH
                .check(s as f64)
                .map_err(|e| ("max_stretch", e))?;
        }
        let wholes = [
            ("substeps", self.substeps, SUBSTEPS),
            ("fit_steps", self.fit_steps, FIT_STEPS),
            (
                "fit_max_iterations",
                self.fit_max_iterations,
                FIT_MAX_ITERATIONS,
            ),
        ];
        for (field, v, limit) in wholes {
            limit.check(v as f64).map_err(|e| (field, e))?;
        }
        let total = self.fit_steps as u64 * self.fit_max_iterations as u64;
        if total > FIT_ITERATION_BUDGET as u64 {
            return Err((
                "fit_max_iterations",
                format!(
                    "{} fitting steps of {} iterations make {total} iterations: expected at most {FIT_ITERATION_BUDGET} in all (fit_steps × fit_max_iterations)",
                    self.fit_steps, self.fit_max_iterations
                ),
            ));
        }
        Ok(())
    }
}

/// The generic face, in face space: origin at the skull's centre, +x the face's left, +y up,
/// +z out of the face; metres.
#[derive(Clone, Debug)]
pub struct FaceModel {
    /// Mask vertices.
    pub positions: Vec<Vec3>,
    /// Mask triangles, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
    /// Texture coordinates per vertex.
    pub uvs: Vec<Vec2>,
    /// Feature point → its vertex.
    pub points: Vec<(FpId, u32)>,
    /// Feature points with no mask vertex (the pupils, on the eyeballs), in face space.
    pub fixed_points: Vec<(FpId, Vec3)>,
    /// Lip and eyelid vertices, each with the feature point naming the lip or lid it
    /// follows ([`super::fdp::follow_group`]).
    pub lips: Vec<(u32, FpId)>,
    /// Vertices carried by the jaw.
    pub jaw_vertices: Vec<u32>,
    /// Vertices where the mask joins the head; they do not move.
    pub border: Vec<u32>,
    /// The pseudo-muscles.
    pub muscles: Vec<Muscle>,
    /// Skull ellipsoids (cranium, eyeballs, …), fixed in face space.
    pub skull: Vec<Ellipsoid>,
    /// Jaw ellipsoids, rotating with the jaw.
    pub jaw: Vec<Ellipsoid>,
    /// Point the jaw rotates about, and the rotation axis (unit, usually +x).
    pub jaw_pivot: Vec3,
    /// Axis of the jaw rotation.
    pub jaw_axis: Vec3,
}

impl FaceModel {
    /// The vertex of feature point `id`.
    pub fn vertex_of(&self, id: FpId) -> Option<u32> {
        self.points.iter().find(|(f, _)| *f == id).map(|(_, v)| *v)
    }

    /// Position of feature point `id` on the generic mask.
    pub fn point(&self, id: FpId) -> Option<Vec3> {
        self.vertex_of(id)
            .and_then(|v| self.positions.get(v as usize).copied())
    }
}

impl FaceModel {
    /// The model's FAP units, from its neutral feature points: eye separation (between the
    /// eyes' centres), eye–nose and mouth–nose separations, mouth width and the open eye's
    /// lid distance, each divided by 1024.
    pub fn fapu(&self) -> super::fdp::Fapu {
        use super::fdp::FpId;
        let p = |g: u8, i: u8| self.point(FpId::new(g, i)).unwrap_or(Vec3::ZERO);
        let eye_l = (p(3, 7) + p(3, 11)) * 0.5;
        let eye_r = (p(3, 8) + p(3, 12)) * 0.5;
        let eyes = (eye_l + eye_r) * 0.5;
        let nose = p(9, 15);
        let mouth = (p(2, 2) + p(2, 3)) * 0.5;
        let k = 1.0 / 1024.0;
        let pos = |x: f32| if x.is_finite() && x > 1e-5 { x } else { 0.01 };
        super::fdp::Fapu {
            es: pos(eye_l.distance(eye_r)) * k,
            ens: pos(eyes.y - nose.y) * k,
            mns: pos(nose.y - mouth.y) * k,
            mw: pos(p(8, 3).distance(p(8, 4))) * k,
            irisd: pos(p(3, 1).y - p(3, 3).y) * k,
        }
    }

    /// The neutral positions of every feature point that has a vertex.
    pub fn neutral(&self) -> Vec<(super::fdp::FpId, Vec3)> {
        self.points
            .iter()
            .map(|(id, v)| (*id, self.positions[*v as usize]))
            .collect()
    }

    /// [`FaceModel::neutral`] and the pupils (fixed points), which carry a track's gaze.
    pub fn neutral_with_pupils(&self) -> Vec<(super::fdp::FpId, Vec3)> {
        let mut v = self.neutral();
        v.extend(
            self.fixed_points
                .iter()
                .filter(|(id, _)| super::fdp::PUPILS.contains(id)),
        );
        v
    }
}
