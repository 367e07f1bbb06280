//! The generic face: a particle-spring mask with MPEG-4 feature points, pseudo-muscles and
//! skull and jaw ellipsoids, plus the parameters of its simulation.

use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use super::fdp::FpId;
use crate::geometry::Ellipsoid;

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

/// Simulation parameters of a face. Units in each field.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaceParams {
    /// Mass of one face particle, kg.
    pub particle_mass: f32,
    /// Stiffness of the edge springs, N/m.
    pub stiffness: f32,
    /// Damping of the edge springs on their ends' relative velocity, N·s/m.
    pub damping: f32,
    /// Multiplies every muscle's stiffness (0 turns the muscles off).
    pub muscle_scale: f32,
    /// Velocity damping of every particle, 1/s.
    pub drag: f32,
    /// Vertices within this distance (metres) of a feature point follow it, weighted by
    /// distance.
    pub influence_radius: f32,
    /// Explicit-Euler substeps per 60 Hz frame.
    pub substeps: u32,
    /// Interpolation steps from the generic to the speaker's feature points when fitting.
    pub fit_steps: u32,
    /// Relaxation stops when no particle moves faster than this (m/s).
    pub fit_tolerance: f32,
    /// Most relaxation iterations per fitting step.
    pub fit_max_iterations: u32,
    /// Ellipsoids are inflated by this much (metres) for the face's projection.
    pub collision_offset: f32,
}

impl Default for FaceParams {
    fn default() -> Self {
        Self {
            particle_mass: 0.025,
            stiffness: 6.0,
            damping: 0.11,
            muscle_scale: 1.0,
            drag: 4.0,
            influence_radius: 0.032,
            substeps: 1,
            fit_steps: 8,
            fit_tolerance: 2e-4,
            fit_max_iterations: 3000,
            collision_offset: 0.001,
        }
    }
}

impl FaceParams {
    /// The first parameter out of its range, with what was expected.
    pub fn check(&self) -> Result<(), (&'static str, &'static str)> {
        let pos = |v: f32| v.is_finite() && v > 0.0;
        let nonneg = |v: f32| v.is_finite() && v >= 0.0;
        if !pos(self.particle_mass) {
            return Err(("particle_mass", "a mass above zero, in kg"));
        }
        if !nonneg(self.stiffness) || !nonneg(self.damping) || !nonneg(self.drag) {
            return Err(("stiffness", "non-negative stiffness, damping and drag"));
        }
        if !nonneg(self.muscle_scale) {
            return Err(("muscle_scale", "a non-negative factor"));
        }
        if !pos(self.influence_radius) {
            return Err(("influence_radius", "a radius above zero, in metres"));
        }
        if self.substeps == 0 || self.substeps > 256 {
            return Err(("substeps", "between 1 and 256 substeps"));
        }
        if self.fit_steps == 0 || self.fit_max_iterations == 0 || !pos(self.fit_tolerance) {
            return Err((
                "fit_steps",
                "at least one fitting step and iteration, and a tolerance above zero",
            ));
        }
        if !nonneg(self.collision_offset) {
            return Err(("collision_offset", "a non-negative offset in metres"));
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
    /// Lip vertices and the one feature point each follows exactly.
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
}
