//! Per-vertex behaviour painting: a brush with a radius and a falloff paints sticky, free or
//! geometric onto a mesh's vertices, as cloth tools paint pin and constraint maps.
//!
//! Behaviours are discrete, so the brush works like an airbrush on an invisible coverage
//! value: each dab adds `strength × falloff(distance)` to every vertex under it, and a
//! vertex takes the brush's behaviour once its coverage in the current stroke reaches 1. A
//! hard brush at full strength paints its whole disc at once; a soft one paints its core at
//! once and spreads towards the rim while the stroke stays on the spot.

use glam::{Vec3, Vec3A};

use crate::sim::Behaviour;

/// Brush settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Brush {
    /// Radius around the point under the cursor, metres.
    pub radius: f32,
    /// Fraction of the radius over which the brush fades out: 0 is a hard disc, 1 fades from
    /// the centre.
    pub falloff: f32,
    /// Coverage a dab adds at full weight, 0..1.
    pub strength: f32,
    /// What it paints.
    pub behaviour: Behaviour,
}

impl Default for Brush {
    fn default() -> Self {
        Self {
            radius: 0.06,
            falloff: 0.5,
            strength: 1.0,
            behaviour: Behaviour::Free,
        }
    }
}

impl Brush {
    /// Weight of the brush at distance `d` from its centre: 1 inside the hard core, a
    /// smoothstep down to 0 at the radius.
    pub fn weight(&self, d: f32) -> f32 {
        let r = self.radius.max(1e-6);
        if d >= r {
            return 0.0;
        }
        let core = r * (1.0 - self.falloff.clamp(0.0, 1.0));
        if d <= core {
            return 1.0;
        }
        let t = ((r - d) / (r - core)).clamp(0.0, 1.0);
        t * t * (3.0 - 2.0 * t)
    }
}

/// One stroke on one mesh: the coverage accumulated so far.
#[derive(Clone, Debug, Default)]
pub struct Stroke {
    coverage: Vec<f32>,
}

impl Stroke {
    /// A new stroke over a mesh of `vertices` vertices.
    pub fn new(vertices: usize) -> Self {
        Self {
            coverage: vec![0.0; vertices],
        }
    }

    /// One dab at `centre` on the vertices at `positions`: paints `map` (one behaviour per
    /// vertex) and returns how many vertices changed behaviour.
    pub fn dab(
        &mut self,
        brush: &Brush,
        centre: Vec3,
        positions: &[Vec3A],
        map: &mut [Behaviour],
    ) -> usize {
        if self.coverage.len() != positions.len() {
            self.coverage = vec![0.0; positions.len()];
        }
        let c = Vec3A::from(centre);
        let r2 = brush.radius * brush.radius;
        let mut changed = 0;
        for ((p, cov), b) in positions.iter().zip(&mut self.coverage).zip(map.iter_mut()) {
            let d2 = p.distance_squared(c);
            if d2 >= r2 {
                continue;
            }
            *cov += brush.strength * brush.weight(d2.sqrt());
            if *cov >= 1.0 - 1e-6 && *b != brush.behaviour {
                *b = brush.behaviour;
                changed += 1;
            }
        }
        changed
    }
}

/// The nearest hit of a ray (origin, unit direction) on a triangle mesh: distance along the
/// ray and the hit point (Möller–Trumbore, both faces).
pub fn pick(
    positions: &[Vec3A],
    triangles: &[[u32; 3]],
    origin: Vec3,
    dir: Vec3,
) -> Option<(f32, Vec3)> {
    let o = Vec3A::from(origin);
    let d = Vec3A::from(dir);
    let mut best: Option<f32> = None;
    for t in triangles {
        let (Some(&a), Some(&b), Some(&c)) = (
            positions.get(t[0] as usize),
            positions.get(t[1] as usize),
            positions.get(t[2] as usize),
        ) else {
            continue;
        };
        let e1 = b - a;
        let e2 = c - a;
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-12 {
            continue;
        }
        let inv = 1.0 / det;
        let s = o - a;
        let u = s.dot(p) * inv;
        if !(0.0..=1.0).contains(&u) {
            continue;
        }
        let q = s.cross(e1);
        let v = d.dot(q) * inv;
        if v < 0.0 || u + v > 1.0 {
            continue;
        }
        let dist = e2.dot(q) * inv;
        if dist > 0.0 && best.is_none_or(|b| dist < b) {
            best = Some(dist);
        }
    }
    best.map(|t| (t, origin + dir * t))
}
