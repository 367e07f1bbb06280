//! Debug colourings of a particle mesh, one linear-RGB colour per vertex: behaviour,
//! distance to the parent ellipsoid (penetration in red) and spring stretch.

use glam::Vec3A;

use crate::geometry::ellipsoid::local_level_distance;
use crate::geometry::EllipsoidFrame;
use crate::sim::ParticleMesh;

/// Distance (metres above the parent ellipsoid) that maps to the top of the distance ramp.
pub const DISTANCE_SCALE_M: f32 = 0.05;
/// Penetration depth (metres) at which the red saturates.
pub const PENETRATION_SCALE_M: f32 = 0.01;
/// Strain (|length / rest − 1|) at which the stretch colours saturate.
pub const STRAIN_SCALE: f32 = 0.1;

/// Colours by behaviour: sticky, free, geometric (linear RGB).
pub const BEHAVIOUR_RGB: [[f32; 3]; 3] = [[1.0, 0.45, 0.05], [0.1, 0.75, 0.25], [0.4, 0.4, 0.45]];

/// Colour of a penetrating vertex at depth 0.
const PENETRATION_RGB: [f32; 3] = [0.9, 0.02, 0.02];

/// What a debug colouring shows.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Shading {
    /// Material colours.
    #[default]
    Material,
    /// Behaviour of each particle.
    Behaviour,
    /// Distance to the parent ellipsoid; penetration in red.
    Distance,
    /// Stretch (red) and compression (blue) of the structural springs.
    Stretch,
}

/// Signed distance of each particle to its parent ellipsoid, metres; negative inside (the
/// sign is exact, the magnitude first-order, as the distance force measures it).
pub fn parent_distances(mesh: &ParticleMesh, frames: &[EllipsoidFrame], out: &mut Vec<f32>) {
    out.clear();
    out.extend(mesh.pos.iter().zip(&mesh.parent).map(|(&p, &e)| {
        frames
            .get(e as usize)
            .map_or(0.0, |f| local_level_distance(f.to_local(p), f.radii))
    }));
}

/// Per particle, the strain of its most strained structural spring (signed: positive is
/// stretch, negative compression; the larger magnitude wins).
pub fn vertex_strain(mesh: &ParticleMesh, out: &mut Vec<f32>) {
    out.clear();
    out.resize(mesh.len(), 0.0);
    let springs = &mesh.springs[..mesh.structural_springs.min(mesh.springs.len())];
    for (&[a, b], &rest) in springs.iter().zip(&mesh.spring_rest) {
        if rest <= 0.0 {
            continue;
        }
        let (Some(&pa), Some(&pb)) = (mesh.pos.get(a as usize), mesh.pos.get(b as usize)) else {
            continue;
        };
        let s = pa.distance(pb) / rest - 1.0;
        for i in [a as usize, b as usize] {
            if s.abs() > out[i].abs() {
                out[i] = s;
            }
        }
    }
}

fn lerp3(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    let t = t.clamp(0.0, 1.0);
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// Ramp for a distance above the surface: deep blue at contact through cyan and green to
/// yellow at [`DISTANCE_SCALE_M`]; penetration is red, brightening with depth.
pub fn distance_color(d: f32) -> [f32; 3] {
    if d < 0.0 {
        let t = (-d / PENETRATION_SCALE_M).clamp(0.0, 1.0);
        return lerp3(PENETRATION_RGB, [1.0, 0.5, 0.5], t);
    }
    const STOPS: [[f32; 3]; 4] = [
        [0.02, 0.05, 0.6],
        [0.0, 0.55, 0.75],
        [0.1, 0.7, 0.15],
        [0.95, 0.85, 0.05],
    ];
    let x = (d / DISTANCE_SCALE_M).clamp(0.0, 1.0) * (STOPS.len() - 1) as f32;
    let k = (x.floor() as usize).min(STOPS.len() - 2);
    lerp3(STOPS[k], STOPS[k + 1], x - k as f32)
}

/// Ramp for a strain: blue for compression, light grey at rest length, red for stretch,
/// saturating at [`STRAIN_SCALE`].
pub fn strain_color(s: f32) -> [f32; 3] {
    let neutral = [0.75, 0.75, 0.75];
    let t = (s.abs() / STRAIN_SCALE).clamp(0.0, 1.0);
    if s >= 0.0 {
        lerp3(neutral, [0.85, 0.03, 0.02], t)
    } else {
        lerp3(neutral, [0.03, 0.15, 0.9], t)
    }
}

/// Per-vertex colours for `shading` into `out` (cleared first; left empty for
/// [`Shading::Material`]). `scratch` is reused between calls.
pub fn colors(
    shading: Shading,
    mesh: &ParticleMesh,
    frames: &[EllipsoidFrame],
    scratch: &mut Vec<f32>,
    out: &mut Vec<[f32; 3]>,
) {
    out.clear();
    match shading {
        Shading::Material => {}
        Shading::Behaviour => out.extend(mesh.behaviour.iter().map(|&b| BEHAVIOUR_RGB[b as usize])),
        Shading::Distance => {
            parent_distances(mesh, frames, scratch);
            out.extend(scratch.iter().map(|&d| distance_color(d)));
        }
        Shading::Stretch => {
            vertex_strain(mesh, scratch);
            out.extend(scratch.iter().map(|&s| strain_color(s)));
        }
    }
}

/// Axis-aligned bounds of every particle of every mesh, or `None` when there are none.
pub fn bounds<'a>(meshes: impl IntoIterator<Item = &'a ParticleMesh>) -> Option<(Vec3A, Vec3A)> {
    let mut lo = Vec3A::splat(f32::INFINITY);
    let mut hi = Vec3A::splat(f32::NEG_INFINITY);
    for m in meshes {
        for p in &m.pos {
            if p.is_finite() {
                lo = lo.min(*p);
                hi = hi.max(*p);
            }
        }
    }
    lo.cmple(hi).all().then_some((lo, hi))
}
