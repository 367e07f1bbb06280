//! Generates the default character's assets under `assets/`: skeleton and ellipsoids, skin,
//! pants, blouse and skirt meshes (OBJ), behaviour maps, motion clips and scenes (RON).
//!
//! `cargo run --example make_assets` rewrites them; the output is deterministic.
//!
//! Skin and garments are tubes around bone axes whose cross-sections are found by casting rays
//! outward to the body's smooth distance field: a soft union of the ellipsoids, so the skin
//! blends them into one surface instead of showing them. Garments use the same field pushed
//! out by their layer's thickness, so they fit over the skin in the rest pose.

use std::f32::consts::{PI, TAU};
use std::fs;
use std::path::Path;

use drape::geometry::{compute_normals, Ellipsoid, TriMesh};
use drape::scene::format::*;
use drape::scene::obj::write_obj;
use drape::scene::to_ron;
use drape::sim::Behaviour;
use glam::{EulerRot, Quat, Vec2, Vec3, Vec3A};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

/// Rest-pose arm angle from vertical (A-pose), radians.
const ARM_ANGLE: f32 = 45.0 * PI / 180.0;
/// Blend radius of the soft union, metres.
const BLEND: f32 = 0.022;

struct Joint {
    name: &'static str,
    parent: Option<&'static str>,
    world: Vec3,
}

fn arm_dir(side: f32) -> Vec3 {
    Vec3::new(side * ARM_ANGLE.sin(), -ARM_ANGLE.cos(), 0.0)
}

fn joints() -> Vec<Joint> {
    let mut j = vec![
        Joint {
            name: "pelvis",
            parent: None,
            world: Vec3::new(0.0, 1.0, 0.0),
        },
        Joint {
            name: "spine",
            parent: Some("pelvis"),
            world: Vec3::new(0.0, 1.10, 0.0),
        },
        Joint {
            name: "chest",
            parent: Some("spine"),
            world: Vec3::new(0.0, 1.27, 0.0),
        },
        Joint {
            name: "neck",
            parent: Some("chest"),
            world: Vec3::new(0.0, 1.48, 0.0),
        },
        Joint {
            name: "head",
            parent: Some("neck"),
            world: Vec3::new(0.0, 1.58, 0.01),
        },
    ];
    for (side, s) in [(1.0f32, "l"), (-1.0, "r")] {
        let shoulder = Vec3::new(0.18 * side, 1.43, 0.0);
        let elbow = shoulder + arm_dir(side) * 0.28;
        let wrist = elbow + arm_dir(side) * 0.25;
        let name = |b: &str| -> &'static str { Box::leak(format!("{b}_{s}").into_boxed_str()) };
        j.push(Joint {
            name: name("upperarm"),
            parent: Some("chest"),
            world: shoulder,
        });
        j.push(Joint {
            name: name("forearm"),
            parent: Some(name("upperarm")),
            world: elbow,
        });
        j.push(Joint {
            name: name("hand"),
            parent: Some(name("forearm")),
            world: wrist,
        });
        j.push(Joint {
            name: name("thigh"),
            parent: Some("pelvis"),
            world: Vec3::new(0.095 * side, 0.95, 0.0),
        });
        j.push(Joint {
            name: name("calf"),
            parent: Some(name("thigh")),
            world: Vec3::new(0.095 * side, 0.52, 0.0),
        });
        j.push(Joint {
            name: name("foot"),
            parent: Some(name("calf")),
            world: Vec3::new(0.095 * side, 0.09, 0.0),
        });
    }
    j
}

fn joint_pos(js: &[Joint], name: &str) -> Vec3 {
    js.iter()
        .find(|j| j.name == name)
        .map_or(Vec3::ZERO, |j| j.world)
}

fn along(dir: Vec3) -> Quat {
    Quat::from_rotation_arc(Vec3::Y, dir.normalize())
}

fn ellipsoids(js: &[Joint]) -> Vec<EllipsoidDesc> {
    let e = |name: &str, joint: &str, center: Vec3, rotation: Quat, radii: Vec3| EllipsoidDesc {
        name: name.into(),
        joint: joint.into(),
        center,
        rotation,
        radii,
    };
    let mut v = vec![
        e(
            "pelvis",
            "pelvis",
            Vec3::new(0.0, 0.96, -0.005),
            Quat::IDENTITY,
            Vec3::new(0.165, 0.11, 0.115),
        ),
        e(
            "abdomen",
            "spine",
            Vec3::new(0.0, 1.12, 0.005),
            Quat::IDENTITY,
            Vec3::new(0.14, 0.12, 0.10),
        ),
        e(
            "chest",
            "chest",
            Vec3::new(0.0, 1.32, 0.0),
            Quat::IDENTITY,
            Vec3::new(0.165, 0.15, 0.11),
        ),
        e(
            "neck",
            "neck",
            Vec3::new(0.0, 1.50, -0.005),
            Quat::IDENTITY,
            Vec3::new(0.05, 0.075, 0.052),
        ),
        e(
            "head",
            "head",
            Vec3::new(0.0, 1.655, 0.015),
            Quat::IDENTITY,
            Vec3::new(0.082, 0.112, 0.098),
        ),
    ];
    for (side, s) in [(1.0f32, "l"), (-1.0, "r")] {
        let n = |b: &str| format!("{b}_{s}");
        let shoulder = joint_pos(js, &n("upperarm"));
        let elbow = joint_pos(js, &n("forearm"));
        let wrist = joint_pos(js, &n("hand"));
        let d = arm_dir(side);
        let a = along(d);
        v.push(e(
            &n("shoulder"),
            "chest",
            Vec3::new(0.135 * side, 1.415, -0.01),
            Quat::IDENTITY,
            Vec3::new(0.08, 0.05, 0.06),
        ));
        v.push(e(
            &n("upperarm"),
            &n("upperarm"),
            shoulder + d * 0.14,
            a,
            Vec3::new(0.048, 0.165, 0.05),
        ));
        v.push(e(
            &n("forearm"),
            &n("forearm"),
            elbow + d * 0.125,
            a,
            Vec3::new(0.038, 0.145, 0.04),
        ));
        // The palm faces the thigh: thin across the arm's plane.
        v.push(e(
            &n("hand"),
            &n("hand"),
            wrist + d * 0.085,
            a,
            Vec3::new(0.02, 0.09, 0.045),
        ));
        v.push(e(
            &n("thigh"),
            &n("thigh"),
            Vec3::new(0.095 * side, 0.74, 0.005),
            Quat::IDENTITY,
            Vec3::new(0.075, 0.25, 0.08),
        ));
        v.push(e(
            &n("calf"),
            &n("calf"),
            Vec3::new(0.095 * side, 0.31, -0.01),
            Quat::IDENTITY,
            Vec3::new(0.055, 0.23, 0.06),
        ));
        v.push(e(
            &n("foot"),
            &n("foot"),
            Vec3::new(0.095 * side, 0.045, 0.06),
            Quat::IDENTITY,
            Vec3::new(0.045, 0.04, 0.125),
        ));
    }
    v
}

/// The smooth body field over a subset of ellipsoids: soft minimum of fast distances minus an
/// offset, optionally clipped to one side of the midline.
struct Field<'a> {
    ell: Vec<&'a Ellipsoid>,
    offset: f32,
    /// Keep only points with x * side >= 0 (0 disables the clip).
    side: f32,
}

impl Field<'_> {
    fn eval(&self, p: Vec3A) -> f32 {
        if self.side != 0.0 && p.x * self.side < 0.0 {
            return 1.0;
        }
        let mut sum = 0.0f64;
        for e in &self.ell {
            sum += (-(e.fast_distance(p) as f64) / BLEND as f64).exp();
        }
        if sum <= 0.0 {
            return 1.0;
        }
        (-(BLEND as f64) * sum.ln()) as f32 - self.offset
    }

    /// Outermost crossing along a ray from `origin`, searching inwards from `max`.
    fn cast(&self, origin: Vec3A, dir: Vec3A, max: f32) -> f32 {
        let step = 0.003;
        let mut r = max;
        while r > 0.0 {
            if self.eval(origin + dir * r) < 0.0 {
                let (mut lo, mut hi) = (r, r + step);
                for _ in 0..30 {
                    let mid = 0.5 * (lo + hi);
                    if self.eval(origin + dir * mid) < 0.0 {
                        lo = mid;
                    } else {
                        hi = mid;
                    }
                }
                return 0.5 * (lo + hi);
            }
            r -= step;
        }
        0.004
    }
}

/// A generalised cylinder: rings around axis points, optional pole caps at either end.
struct Tube {
    centres: Vec<Vec3>,
    /// Axis direction (along the tube) per ring.
    axis: Vec<Vec3>,
    segments: usize,
    cap_start: bool,
    cap_end: bool,
}

fn frame(axis: Vec3) -> (Vec3, Vec3) {
    let helper = if axis.y.abs() > 0.9 { Vec3::Z } else { Vec3::Y };
    let u = helper.cross(axis).normalize();
    let v = axis.cross(u).normalize();
    (u, v)
}

/// Builds a tube mesh; `radius(ring, angle_dir)` gives each vertex position.
fn build_tube(
    t: &Tube,
    mut place: impl FnMut(usize, Vec3, Vec3) -> Vec3,
    out: &mut TriMesh,
    group: &str,
) {
    let base = out.positions.len() as u32;
    let s = t.segments;
    let rings = t.centres.len();
    for r in 0..rings {
        let (u, v) = frame(t.axis[r]);
        for k in 0..s {
            let a = TAU * k as f32 / s as f32;
            let dir = u * a.cos() + v * a.sin();
            out.positions.push(place(r, t.centres[r], dir));
            out.uvs.push(Vec2::new(
                k as f32 / s as f32,
                r as f32 / (rings - 1).max(1) as f32,
            ));
        }
    }
    let mut tris = Vec::new();
    for r in 0..rings - 1 {
        for k in 0..s {
            let a = base + (r * s + k) as u32;
            let b = base + (r * s + (k + 1) % s) as u32;
            let c = base + ((r + 1) * s + k) as u32;
            let d = base + ((r + 1) * s + (k + 1) % s) as u32;
            tris.push([a, c, b]);
            tris.push([b, c, d]);
        }
    }
    if t.cap_start {
        let pole = out.positions.len() as u32;
        let dir = -t.axis[0];
        out.positions.push(place(usize::MAX, t.centres[0], dir));
        out.uvs.push(Vec2::new(0.5, 0.0));
        for k in 0..s {
            tris.push([pole, base + k as u32, base + ((k + 1) % s) as u32]);
        }
    }
    if t.cap_end {
        let pole = out.positions.len() as u32;
        let last = rings - 1;
        out.positions
            .push(place(usize::MAX - 1, t.centres[last], t.axis[last]));
        out.uvs.push(Vec2::new(0.5, 1.0));
        for k in 0..s {
            let a = base + (last * s + k) as u32;
            let b = base + (last * s + (k + 1) % s) as u32;
            tris.push([pole, b, a]);
        }
    }
    // Make the winding face outward: compare one side triangle's normal with the radial direction.
    let mid = (rings / 2) * s;
    let [a, b, c] = tris[2 * mid.min(tris.len() / 2 - 1)];
    let (pa, pb, pc) = (
        out.positions[a as usize],
        out.positions[b as usize],
        out.positions[c as usize],
    );
    let n = (pb - pa).cross(pc - pa);
    let radial = pa - t.centres[rings / 2];
    if n.dot(radial) < 0.0 {
        for t in &mut tris {
            t.swap(1, 2);
        }
    }
    let first = out.triangles.len() as u32;
    out.triangles.extend(tris);
    out.groups.push((
        group.to_string(),
        (first..out.triangles.len() as u32).collect(),
    ));
}

fn cos_spacing(n: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..n)
        .map(|i| {
            let t = (i + 1) as f32 / (n + 1) as f32;
            lo + (hi - lo) * 0.5 * (1.0 - (PI * t).cos())
        })
        .collect()
}

fn lin_spacing(n: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..n)
        .map(|i| lo + (hi - lo) * i as f32 / (n - 1) as f32)
        .collect()
}

struct Body {
    ell: Vec<Ellipsoid>,
    names: Vec<String>,
}

impl Body {
    fn pick(&self, names: &[&str]) -> Vec<&Ellipsoid> {
        names
            .iter()
            .filter_map(|n| self.names.iter().position(|m| m == n).map(|i| &self.ell[i]))
            .collect()
    }
}

fn vertical_tube(
    x: f32,
    z: f32,
    ys: &[f32],
    segments: usize,
    cap_start: bool,
    cap_end: bool,
) -> Tube {
    Tube {
        centres: ys.iter().map(|&y| Vec3::new(x, y, z)).collect(),
        axis: vec![Vec3::NEG_Y; ys.len()],
        segments,
        cap_start,
        cap_end,
    }
}

/// Places a vertex by casting from the ring centre (or along the axis for a pole).
fn caster<'a>(field: &'a Field<'a>, max: f32) -> impl FnMut(usize, Vec3, Vec3) -> Vec3 + 'a {
    move |_ring, c, dir| {
        let r = field.cast(c.into(), dir.into(), max);
        c + dir * r
    }
}

fn skin(body: &Body, js: &[Joint]) -> TriMesh {
    let mut m = TriMesh::default();
    let torso = Field {
        ell: body.pick(&["pelvis", "abdomen", "chest", "shoulder_l", "shoulder_r"]),
        offset: 0.0,
        side: 0.0,
    };
    build_tube(
        &vertical_tube(0.0, 0.0, &cos_spacing(21, 1.468, 0.856), 24, true, true),
        caster(&torso, 0.4),
        &mut m,
        "torso",
    );
    let head = Field {
        ell: body.pick(&["neck", "head"]),
        offset: 0.0,
        side: 0.0,
    };
    let head_rings: Vec<f32> = {
        let mut v: Vec<f32> = lin_spacing(5, 1.44, 1.56);
        v.extend(
            cos_spacing(9, 1.764, 1.56)
                .into_iter()
                .filter(|&y| y > 1.575),
        );
        v.sort_by(|a, b| b.total_cmp(a));
        v
    };
    build_tube(
        &vertical_tube(0.0, 0.01, &head_rings, 20, false, true),
        caster(&head, 0.3),
        &mut m,
        "head",
    );
    for (side, s) in [(1.0f32, "l"), (-1.0, "r")] {
        let n = |b: &str| format!("{b}_{s}");
        let d = arm_dir(side);
        let shoulder = joint_pos(js, &n("upperarm"));
        let arm = Field {
            ell: body.pick(&[&n("upperarm"), &n("forearm")]),
            offset: 0.0,
            side: 0.0,
        };
        let ss = lin_spacing(16, -0.02, 0.50);
        let tube = Tube {
            centres: ss.iter().map(|&t| shoulder + d * t).collect(),
            axis: vec![d; ss.len()],
            segments: 14,
            cap_start: false,
            cap_end: true,
        };
        build_tube(&tube, caster(&arm, 0.2), &mut m, &n("arm"));
        let wrist = joint_pos(js, &n("hand"));
        let hand = Field {
            ell: body.pick(&[&n("hand")]),
            offset: 0.0,
            side: 0.0,
        };
        let hs = lin_spacing(7, 0.005, 0.165);
        let tube = Tube {
            centres: hs.iter().map(|&t| wrist + d * t).collect(),
            axis: vec![d; hs.len()],
            segments: 10,
            cap_start: true,
            cap_end: true,
        };
        build_tube(&tube, caster(&hand, 0.15), &mut m, &n("hand"));
        let leg = Field {
            ell: body.pick(&["pelvis", &n("thigh"), &n("calf")]),
            offset: 0.0,
            side,
        };
        let hip = joint_pos(js, &n("thigh"));
        let ys = lin_spacing(15, 0.95, 0.10);
        build_tube(
            &vertical_tube(hip.x, 0.0, &ys, 14, false, true),
            caster(&leg, 0.3),
            &mut m,
            &n("leg"),
        );
        let foot = Field {
            ell: body.pick(&[&n("foot")]),
            offset: 0.0,
            side: 0.0,
        };
        let zs = lin_spacing(7, -0.055, 0.175);
        let tube = Tube {
            centres: zs.iter().map(|&z| Vec3::new(hip.x, 0.045, z)).collect(),
            axis: vec![Vec3::Z; zs.len()],
            segments: 10,
            cap_start: true,
            cap_end: true,
        };
        build_tube(&tube, caster(&foot, 0.15), &mut m, &n("foot"));
    }
    m
}

/// Height (metres) of the default character's crotch: the trousers' rings above it go round
/// one body, those below round each leg.
const CROTCH_Y: f32 = 0.93;

fn pants(body: &Body) -> TriMesh {
    let mut m = TriMesh::default();
    for (side, s) in [(1.0f32, "l"), (-1.0, "r")] {
        let n = |b: &str| format!("{b}_{s}");
        let field = Field {
            ell: body.pick(&["pelvis", "abdomen", &n("thigh"), &n("calf")]),
            offset: 0.0,
            side,
        };
        // The ring under the crotch's (0.887 m) is kept well below the gusset's lowest
        // point (0.823 m): at the even spacing, 0.816 m, its innermost vertex lay 7 mm from
        // it, and that short spring tore first in the walk.
        let mut ys = lin_spacing(3, 1.03, 1.03 - 2.0 * 0.07125);
        ys.extend(lin_spacing(10, 0.78, 0.175));
        let tube = vertical_tube(0.095 * side, 0.0, &ys, 18, false, false);
        // Trousers loosen towards the ankle.
        let looseness = |y: f32| 0.012 + 0.018 * ((0.95 - y) / 0.8).clamp(0.0, 1.0);
        let place = |_r: usize, c: Vec3, dir: Vec3| {
            let f = Field {
                ell: field.ell.clone(),
                offset: looseness(c.y),
                side,
            };
            c + dir * f.cast(c.into(), dir.into(), 0.35)
        };
        let base = m.positions.len();
        build_tube(&tube, place, &mut m, &n("leg"));
        // Where the two legs are one body (the hips, and the crotch, which the pelvis
        // reaches below the legs' parting), a ring's rays towards the other leg stop on the
        // midline inside the body. Its outermost vertices there are the front and back
        // seams; left inside, the chords to their neighbours would leave the skin showing
        // through the seams. They are cast in the midline's plane from the body's axis
        // instead: straight to the front and back above the crotch, where the vertices
        // between them are the legs' shared inner wall, hidden in the body; and fanned
        // from front through down to back at the crotch, where the two legs' vertices meet
        // as a gusset.
        for (r, &y) in ys.iter().enumerate() {
            let ring = base + r * 18..base + (r + 1) * 18;
            let mut mid: Vec<usize> = ring.filter(|&v| m.positions[v].x.abs() < 1e-4).collect();
            if mid.len() < 2 {
                continue;
            }
            mid.sort_by(|&a, &b| m.positions[b].z.total_cmp(&m.positions[a].z));
            let whole = Field {
                ell: field.ell.clone(),
                offset: looseness(y),
                side: 0.0,
            };
            let o = Vec3::new(0.0, y, 0.0);
            let last = mid.len() - 1;
            for (t, &v) in mid.iter().enumerate() {
                let d = if y > CROTCH_Y {
                    if t != 0 && t != last {
                        continue;
                    }
                    Vec3::new(0.0, 0.0, if t == 0 { 1.0 } else { -1.0 })
                } else {
                    let a = std::f32::consts::PI * t as f32 / last as f32;
                    Vec3::new(0.0, -a.sin(), a.cos())
                };
                m.positions[v] = o + d * whole.cast(o.into(), d.into(), 0.35);
            }
        }
    }
    join_legs(&mut m);
    m
}

/// Makes the two leg tubes one garment: the triangles of their shared inner wall (every
/// corner on the midline, inside the body) are removed, and each vertex of the right leg on
/// the midline is welded to the left leg's there. Without it each leg followed its own
/// thigh and the front and back seams opened in the walk, the skin showing between them.
fn join_legs(m: &mut TriMesh) {
    let on_midline = |p: Vec3| p.x.abs() < 1e-4;
    let drop: Vec<bool> = m
        .triangles
        .iter()
        .map(|t| t.iter().all(|&v| on_midline(m.positions[v as usize])))
        .collect();
    remove_triangles(m, &drop);
    let mut to = (0..m.positions.len() as u32).collect::<Vec<u32>>();
    for b in 0..m.positions.len() {
        let p = m.positions[b];
        if on_midline(p) {
            if let Some(a) = (0..b).find(|&a| m.positions[a].distance(p) < 1e-5) {
                to[b] = to[a];
            }
        }
    }
    for t in &mut m.triangles {
        for v in t.iter_mut() {
            *v = to[*v as usize];
        }
    }
    let mut used = vec![false; m.positions.len()];
    for t in &m.triangles {
        for &v in t {
            used[v as usize] = true;
        }
    }
    let unused: Vec<bool> = used.iter().map(|u| !u).collect();
    remove_vertices(m, &unused);
}

fn blouse(body: &Body, js: &[Joint]) -> (TriMesh, Vec<Behaviour>) {
    let mut m = TriMesh::default();
    let field = Field {
        ell: body.pick(&[
            "pelvis",
            "abdomen",
            "chest",
            "shoulder_l",
            "shoulder_r",
            "neck",
            "thigh_l",
            "thigh_r",
        ]),
        offset: 0.028,
        side: 0.0,
    };
    // A ring between the neckline and the shoulders' ring, where the cloth turns over the
    // shoulder: without it a triangle spans the whole slope and the shoulder shows through
    // its chord when the arms hang down.
    let mut ys = vec![1.50, 1.478];
    ys.extend(lin_spacing(14, 1.50 - 0.6 / 14.0, 0.90));
    build_tube(
        &vertical_tube(0.0, 0.0, &ys, 24, false, false),
        caster(&field, 0.45),
        &mut m,
        "body",
    );
    let mut map = vec![Behaviour::Free; m.positions.len()];
    for b in map.iter_mut().take(3 * 24) {
        *b = Behaviour::Sticky;
    }
    // Armholes: the body tube is open where each arm leaves it, two columns (30 degrees)
    // wide about the arm's side and from the shoulder's ring down to the armpit's, and the
    // sleeve is sewn to the hole's rim. A tube closed over the shoulders would wrap the arms
    // as soon as they hang down.
    const SEGMENTS: usize = 24;
    const HOLE_TOP: usize = 2;
    const HOLE_BOTTOM: usize = 6;
    let at = |r: usize, k: usize| (r * SEGMENTS + k % SEGMENTS) as u32;
    let mut drop_tri = vec![false; m.triangles.len()];
    let mut drop_vertex = vec![false; m.positions.len()];
    let mut rims = Vec::new();
    for side in [1.0f32, -1.0] {
        // Column 0 faces +x (the left arm), column 12 faces -x.
        let k0 = if side > 0.0 { SEGMENTS } else { SEGMENTS / 2 };
        let (kl, kr) = (k0 - 1, k0 + 1);
        for (t, tri) in m.triangles.iter().enumerate() {
            let inside = |v: u32| {
                let (r, k) = (v as usize / SEGMENTS, v as usize % SEGMENTS);
                let dk = (k + SEGMENTS - kl % SEGMENTS) % SEGMENTS;
                (HOLE_TOP..=HOLE_BOTTOM).contains(&r) && dk <= 2
            };
            // A quad of the hole has all its corners on the hole's rim or inside it.
            if tri
                .iter()
                .all(|&v| (v as usize) < ys.len() * SEGMENTS && inside(v))
            {
                drop_tri[t] = true;
            }
        }
        for r in HOLE_TOP + 1..HOLE_BOTTOM {
            drop_vertex[at(r, k0) as usize] = true;
        }
        // The rim, once round: along the top ring, down one side, back along the bottom
        // ring and up the other.
        let mut rim = vec![at(HOLE_TOP, kl), at(HOLE_TOP, k0), at(HOLE_TOP, kr)];
        rim.extend((HOLE_TOP + 1..=HOLE_BOTTOM).map(|r| at(r, kr)));
        rim.extend([at(HOLE_BOTTOM, k0), at(HOLE_BOTTOM, kl)]);
        rim.extend((HOLE_TOP + 1..HOLE_BOTTOM).rev().map(|r| at(r, kl)));
        rims.push(rim);
    }
    for (side, s) in [(1.0f32, "l"), (-1.0, "r")] {
        let n = |b: &str| format!("{b}_{s}");
        let d = arm_dir(side);
        let shoulder = joint_pos(js, &n("upperarm"));
        // The sleeve's rings start where its whole circle is off the body's side.
        let ss = [0.10, 0.135, 0.17];
        let start = m.positions.len();
        let sleeve_first = m.triangles.len();
        let tube = Tube {
            centres: ss.iter().map(|&t| shoulder + d * t).collect(),
            axis: vec![d; ss.len()],
            segments: 12,
            cap_start: false,
            cap_end: false,
        };
        // Sleeves hang round the arm alone.
        let arm_only = Field {
            ell: body.pick(&[&n("upperarm")]),
            offset: 0.024,
            side: 0.0,
        };
        let place =
            |_r: usize, c: Vec3, dir: Vec3| c + dir * arm_only.cast(c.into(), dir.into(), 0.2);
        build_tube(&tube, place, &mut m, &n("sleeve"));
        let sleeve_tris = sleeve_first..m.triangles.len();
        map.extend(std::iter::repeat_n(
            Behaviour::Free,
            m.positions.len() - start,
        ));
        // Sew the rim to the sleeve's first ring: rim vertices in the order of their angle
        // round the arm, matched to the ring's vertices by angle.
        let rim = &rims[if side > 0.0 { 0 } else { 1 }];
        let (u, v) = frame(d);
        let angle = |p: Vec3| {
            let q = p - shoulder;
            q.dot(v).atan2(q.dot(u)).rem_euclid(TAU)
        };
        let mut order: Vec<(f32, u32)> = rim
            .iter()
            .map(|&i| (angle(m.positions[i as usize]), i))
            .collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        let ring: Vec<u32> = (0..12).map(|k| (start + k) as u32).collect();
        // The rotation of the rim against the ring that matches angles best.
        let shift = (0..12)
            .min_by(|&a, &b| {
                let cost = |o: usize| -> f32 {
                    (0..12)
                        .map(|k| {
                            let da = order[(k + o) % 12].0 - TAU * k as f32 / 12.0;
                            1.0 - da.cos()
                        })
                        .sum()
                };
                cost(a).total_cmp(&cost(b))
            })
            .unwrap_or(0);
        let first = m.triangles.len() as u32;
        for k in 0..12 {
            let a = order[(k + shift) % 12].1;
            let b = order[(k + 1 + shift) % 12].1;
            let (c, e) = (ring[k], ring[(k + 1) % 12]);
            let mut t1 = [a, c, b];
            let mut t2 = [b, c, e];
            // Wound as the sleeve is: its triangles run along the ring's edge the other way.
            let sleeve_has = |x: u32, y: u32| {
                m.triangles[sleeve_tris.clone()]
                    .iter()
                    .any(|t| (0..3).any(|q| t[q] == x && t[(q + 1) % 3] == y))
            };
            if sleeve_has(c, e) {
                t1.swap(1, 2);
                t2.swap(1, 2);
            }
            m.triangles.push(t1);
            m.triangles.push(t2);
        }
        m.groups
            .push((n("armhole"), (first..m.triangles.len() as u32).collect()));
        // The rim's upper half (over the shoulder) is held like the shoulders.
        for &i in rim {
            if (i as usize) < (HOLE_TOP + 2) * SEGMENTS {
                map[i as usize] = Behaviour::Sticky;
            }
        }
    }
    remove_triangles(&mut m, &drop_tri);
    let kept = remove_vertices(&mut m, &drop_vertex);
    let map = kept.iter().map(|&i| map[i as usize]).collect();
    (m, map)
}

/// Removes the marked triangles, renumbering the groups' triangle lists.
fn remove_triangles(m: &mut TriMesh, drop: &[bool]) {
    let mut new_index = vec![u32::MAX; m.triangles.len()];
    let mut tris = Vec::with_capacity(m.triangles.len());
    for (t, tri) in m.triangles.iter().enumerate() {
        if !drop.get(t).copied().unwrap_or(false) {
            new_index[t] = tris.len() as u32;
            tris.push(*tri);
        }
    }
    m.triangles = tris;
    for (_, g) in &mut m.groups {
        *g = g
            .iter()
            .map(|&t| new_index[t as usize])
            .filter(|&t| t != u32::MAX)
            .collect();
    }
}

/// Removes the marked vertices, which no triangle may use; returns the old index of each
/// vertex kept.
fn remove_vertices(m: &mut TriMesh, drop: &[bool]) -> Vec<u32> {
    let kept: Vec<u32> = (0..m.positions.len() as u32)
        .filter(|&i| !drop.get(i as usize).copied().unwrap_or(false))
        .collect();
    let mut new_index = vec![u32::MAX; m.positions.len()];
    for (n, &i) in kept.iter().enumerate() {
        new_index[i as usize] = n as u32;
    }
    m.positions = kept.iter().map(|&i| m.positions[i as usize]).collect();
    if !m.uvs.is_empty() {
        m.uvs = kept.iter().map(|&i| m.uvs[i as usize]).collect();
    }
    for t in &mut m.triangles {
        for v in t.iter_mut() {
            assert!(
                new_index[*v as usize] != u32::MAX,
                "a removed vertex is used"
            );
            *v = new_index[*v as usize];
        }
    }
    kept
}

fn skirt(body: &Body) -> (TriMesh, Vec<Behaviour>) {
    let mut m = TriMesh::default();
    let field = Field {
        ell: body.pick(&["pelvis", "abdomen", "thigh_l", "thigh_r"]),
        // Inside the blouse's 28 mm, which hangs over the waistband.
        offset: 0.006,
        side: 0.0,
    };
    let ys = lin_spacing(13, 1.04, 0.56);
    let hip_y = 0.93;
    // The waistband hugs the waist and the skirt follows the body down to the hips, then
    // flares. Held out at the hips' width above them, the waistband stood 37 mm off the
    // waist, outside the blouse hanging over it, and showed through its back.
    let place = |_r: usize, c: Vec3, dir: Vec3| {
        let body_r = field.cast(c.into(), dir.into(), 0.5);
        if c.y >= hip_y {
            return c + dir * body_r;
        }
        let hip = field.cast(Vec3A::new(0.0, hip_y, 0.0), dir.into(), 0.5);
        let flare = hip + 0.42 * (hip_y - c.y);
        c + dir * body_r.max(flare)
    };
    build_tube(
        &vertical_tube(0.0, 0.0, &ys, 24, false, false),
        place,
        &mut m,
        "skirt",
    );
    let mut map = vec![Behaviour::Free; m.positions.len()];
    for b in map.iter_mut().take(3 * 24) {
        *b = Behaviour::Sticky;
    }
    (m, map)
}

// ---------------------------------------------------------------- motion

fn deg(d: f32) -> f32 {
    d * PI / 180.0
}

struct Pose {
    rot: Vec<Quat>,
    root: Vec3,
}

fn idx(js: &[Joint], name: &str) -> usize {
    js.iter().position(|j| j.name == name).unwrap_or(0)
}

/// Upper-arm rotation: adduct towards the body (positive `down` lowers the arm), then swing
/// forward by `swing`.
fn arm_rot(side: f32, down: f32, swing: f32) -> Quat {
    Quat::from_rotation_x(-swing) * Quat::from_rotation_z(-side * down)
}

fn elbow_rot(side: f32, flex: f32) -> Quat {
    let axis = arm_dir(side).cross(Vec3::Z).normalize();
    Quat::from_axis_angle(axis, flex)
}

fn walk_pose(js: &[Joint], t: f32, period: f32) -> Pose {
    let mut rot = vec![Quat::IDENTITY; js.len()];
    let a = deg(22.0);
    let l1 = 0.43;
    let l2 = 0.43;
    let leg = |phase: f32| -> (f32, f32, f32) {
        let p = phase.rem_euclid(1.0);
        let stance = 0.6;
        let (thigh, knee) = if p < stance {
            let u = p / stance;
            (
                a - 2.0 * a * u,
                deg(12.0) * (PI * u).sin().powi(2) * 0.6
                    + deg(10.0) * ((u - 0.8) / 0.2).clamp(0.0, 1.0),
            )
        } else {
            let u = (p - stance) / (1.0 - stance);
            (
                -a + 2.0 * a * 0.5 * (1.0 - (PI * u).cos()),
                deg(10.0) + deg(52.0) * (PI * u.powf(0.8)).sin(),
            )
        };
        let push = if p > 0.45 && p < stance {
            deg(18.0) * (PI * (p - 0.45) / (stance - 0.45)).sin()
        } else {
            0.0
        };
        (thigh, knee, push)
    };
    let phase = t / period;
    let mut drop = 0.0f32;
    let mut lowest = f32::INFINITY;
    let mut pelvis_yaw = 0.0;
    for (side, s, off) in [(1.0f32, "l", 0.0f32), (-1.0, "r", 0.5)] {
        let (thigh, knee, push) = leg(phase + off);
        rot[idx(js, &format!("thigh_{s}"))] = Quat::from_rotation_x(-thigh);
        rot[idx(js, &format!("calf_{s}"))] = Quat::from_rotation_x(knee);
        // Keep the sole level with the ground, then push off with the toes.
        rot[idx(js, &format!("foot_{s}"))] = Quat::from_rotation_x(thigh - knee + push);
        let height = l1 * thigh.cos() + l2 * (thigh - knee).cos();
        lowest = lowest.min(-height);
        drop = drop.max(0.0);
        // Arms swing opposite the leg on their side.
        rot[idx(js, &format!("upperarm_{s}"))] = arm_rot(side, deg(16.0), -thigh * 0.8);
        rot[idx(js, &format!("forearm_{s}"))] =
            elbow_rot(side, deg(18.0) + (-thigh).max(0.0) * 0.9);
        if side > 0.0 {
            pelvis_yaw = thigh * 0.25;
        }
    }
    let rest = l1 + l2;
    let root_y = rest + lowest;
    let sway = (TAU * phase).sin() * 0.012;
    rot[idx(js, "pelvis")] =
        Quat::from_rotation_y(pelvis_yaw) * Quat::from_rotation_z(-(TAU * phase).sin() * deg(2.5));
    rot[idx(js, "spine")] = Quat::from_rotation_x(deg(3.0));
    rot[idx(js, "chest")] = Quat::from_rotation_y(-pelvis_yaw * 1.6);
    rot[idx(js, "neck")] = Quat::from_rotation_y(pelvis_yaw * 0.6);
    rot[idx(js, "head")] = Quat::from_rotation_x(deg(-3.0));
    let speed = 2.0 * (l1 + l2) * a.sin() / (0.6 * period);
    Pose {
        rot,
        root: Vec3::new(sway, root_y, speed * t),
    }
}

fn idle_pose(js: &[Joint], t: f32) -> Pose {
    let mut rot = vec![Quat::IDENTITY; js.len()];
    let breath = (TAU * t / 4.0).sin();
    let sway = (TAU * t / 8.0).sin();
    rot[idx(js, "pelvis")] = Quat::from_rotation_z(sway * deg(2.0));
    rot[idx(js, "spine")] = Quat::from_rotation_z(-sway * deg(1.5));
    rot[idx(js, "chest")] = Quat::from_rotation_x(breath * deg(1.5));
    rot[idx(js, "head")] = Quat::from_euler(
        EulerRot::YXZ,
        (TAU * t / 8.0).sin() * deg(10.0),
        deg(-2.0),
        0.0,
    );
    for (side, s) in [(1.0f32, "l"), (-1.0, "r")] {
        rot[idx(js, &format!("upperarm_{s}"))] =
            arm_rot(side, deg(14.0) + breath * deg(1.0), deg(3.0));
        rot[idx(js, &format!("forearm_{s}"))] = elbow_rot(side, deg(14.0));
        // Keep both feet planted while the pelvis rolls.
        rot[idx(js, &format!("thigh_{s}"))] = Quat::from_rotation_z(-sway * deg(2.0));
        rot[idx(js, &format!("foot_{s}"))] = Quat::IDENTITY;
    }
    Pose {
        rot,
        root: Vec3::new(sway * 0.015, -0.003 * (1.0 - sway.abs()), 0.0),
    }
}

fn twirl_pose(js: &[Joint], t: f32) -> Pose {
    let mut p = idle_pose(js, t);
    let u = ((t - 0.5) / 2.2).clamp(0.0, 1.0);
    let s = u * u * (3.0 - 2.0 * u);
    let yaw = TAU * 2.0 * s;
    let spinning = (PI * u).sin();
    p.rot[idx(js, "pelvis")] = Quat::from_rotation_y(yaw);
    for (side, name) in [(1.0f32, "l"), (-1.0, "r")] {
        // Arms rise away from the body while spinning.
        p.rot[idx(js, &format!("upperarm_{name}"))] =
            arm_rot(side, deg(10.0) - spinning * deg(35.0), deg(5.0));
        p.rot[idx(js, &format!("forearm_{name}"))] = elbow_rot(side, deg(20.0));
    }
    p
}

/// Loop period of the squat clip, seconds.
const SQUAT_PERIOD: f32 = 4.0;

/// How far into the squat the clip is at `t`: 0 standing, 1 at the bottom. Stands for 0.4 s,
/// goes down over 1.4 s, holds 0.5 s, comes up over 1.4 s and stands again, each move eased
/// with a half cosine, so the velocity is zero at every turn and at the loop point.
fn squat_depth(t: f32) -> f32 {
    let ease = |u: f32| 0.5 - 0.5 * (PI * u.clamp(0.0, 1.0)).cos();
    let t = t.rem_euclid(SQUAT_PERIOD);
    if t < 2.05 {
        ease((t - 0.4) / 1.4)
    } else {
        1.0 - ease((t - 2.3) / 1.4)
    }
}

/// A deep squat with the arms raised over the head, looping every `SQUAT_PERIOD` seconds from
/// the standing idle pose. The legs bend in their sagittal plane; the pelvis height and its
/// backward shift follow from the thigh and calf lengths so both ankles stay where they stand,
/// and the feet stay level, heels down.
fn squat_pose(js: &[Joint], t: f32) -> Pose {
    let mut rot = vec![Quat::IDENTITY; js.len()];
    let s = squat_depth(t);
    let pelvis = joint_pos(js, "pelvis");
    let hip = joint_pos(js, "thigh_l") - pelvis;
    let l1 = joint_pos(js, "thigh_l").distance(joint_pos(js, "calf_l"));
    let l2 = joint_pos(js, "calf_l").distance(joint_pos(js, "foot_l"));
    // At the bottom: the shin leans 35° forward (ankle dorsiflexion), the knee bends 122° and
    // the pelvis tips 22° forward, so the hip flexes 87° + 22° = 109°.
    let shin = deg(35.0) * s;
    let knee = deg(122.0) * s;
    let tilt = deg(22.0) * s;
    // Thigh angle forward of vertical, in the world.
    let thigh = knee - shin;
    let tip = Quat::from_rotation_x(tilt);
    rot[idx(js, "pelvis")] = tip;
    // A little more lean in the spine and chest keeps the weight over the feet.
    let spine = deg(6.0) * s;
    let chest = deg(4.0) * s;
    rot[idx(js, "spine")] = Quat::from_rotation_x(spine);
    rot[idx(js, "chest")] = Quat::from_rotation_x(chest);
    // The neck and head tip back to keep the gaze level.
    rot[idx(js, "neck")] = Quat::from_rotation_x(-deg(10.0) * s);
    rot[idx(js, "head")] = Quat::from_rotation_x(-deg(2.0) - deg(14.0) * s);
    let lean = tilt + spine + chest;
    for (side, name) in [(1.0f32, "l"), (-1.0, "r")] {
        // Local to the tipped pelvis: thigh forward by thigh + tilt (flexion is negative X).
        rot[idx(js, &format!("thigh_{name}"))] = Quat::from_rotation_x(-(thigh + tilt));
        rot[idx(js, &format!("calf_{name}"))] = Quat::from_rotation_x(knee);
        // Back to level: the foot turns against the shin's lean.
        rot[idx(js, &format!("foot_{name}"))] = Quat::from_rotation_x(-shin);
        // From the idle arms (14° in from the A-pose, 3° forward) out and up to 110° above
        // it, swung back against the trunk's lean so they end 10° forward of vertical.
        let down = deg(14.0) + (deg(-110.0) - deg(14.0)) * s;
        let swing = deg(3.0) + (lean - deg(10.0) - deg(3.0)) * s;
        rot[idx(js, &format!("upperarm_{name}"))] = arm_rot(side, down, swing);
        rot[idx(js, &format!("forearm_{name}"))] = elbow_rot(side, deg(14.0) + deg(6.0) * s);
    }
    // Where the pelvis must be for the ankles to stay at their rest positions.
    let root = hip - tip * hip
        + Vec3::new(
            0.0,
            l1 * thigh.cos() + l2 * shin.cos() - l1 - l2,
            -l1 * thigh.sin() + l2 * shin.sin(),
        );
    Pose { rot, root }
}

fn clip(js: &[Joint], fps: f32, frames: usize, pose: impl Fn(f32) -> Pose) -> ClipFile {
    let mut rotations = Vec::new();
    let mut root_translation = Vec::new();
    for k in 0..frames {
        let p = pose(k as f32 / fps);
        rotations.push(p.rot.iter().map(|q| round_q(*q)).collect());
        root_translation.push(round_v(p.root));
    }
    ClipFile {
        fps,
        looping: true,
        joints: js.iter().map(|j| j.name.to_string()).collect(),
        root_translation,
        rotations,
    }
}

fn round_q(q: Quat) -> Quat {
    let r = |x: f32| (x * 1e5).round() / 1e5;
    Quat::from_xyzw(r(q.x), r(q.y), r(q.z), r(q.w))
}

fn round_v(v: Vec3) -> Vec3 {
    let r = |x: f32| (x * 1e5).round() / 1e5;
    Vec3::new(r(v.x), r(v.y), r(v.z))
}

// ---------------------------------------------------------------- scenes

fn mesh_desc(
    name: &str,
    kind: MeshKind,
    obj: &str,
    behaviour: Behaviour,
    params: drape::sim::MeshParams,
    color: (f32, f32, f32),
    double_sided: bool,
) -> MeshDesc {
    MeshDesc {
        name: name.into(),
        kind,
        obj: obj.into(),
        behaviour,
        preset: None,
        groups: Vec::new(),
        behaviour_map: None,
        painted: None,
        bind_joints: Vec::new(),
        layer: None,
        params,
        material: MaterialDesc {
            color,
            double_sided,
            roughness: if double_sided { 0.85 } else { 0.6 },
        },
        visible: true,
        transform: None,
        weights: Default::default(),
    }
}

fn skin_desc() -> MeshDesc {
    let mut d = mesh_desc(
        "skin",
        MeshKind::Skin,
        "../characters/default/skin.obj",
        Behaviour::Sticky,
        drape::sim::MeshParams {
            // With the springs undamped the skin drifts round a limb, since the distance
            // force acts only along the normal; a light pull along the surface brings it
            // back to its place, so an hour's walk is simulated like its first minute.
            hold: 2.0,
            ..sticky_params()
        },
        (0.62, 0.40, 0.30),
        false,
    );
    d.groups = ["hand_l", "hand_r", "foot_l", "foot_r"]
        .iter()
        .map(|g| (g.to_string(), Behaviour::Geometric))
        .collect();
    d
}

/// Sticky skin and pants: soft enough for one explicit-Euler step per frame (the stability
/// bound of `ParticleMesh::stable_substep`), as the paper's mostly geometric method allows.
fn sticky_params() -> drape::sim::MeshParams {
    drape::sim::MeshParams {
        particle_mass: 0.05,
        stiffness: 10.0,
        damping: 0.25,
        distance_stiffness: 30.0,
        distance_damping: 0.6,
        drag: 0.5,
        // Skin stretches over a bending joint; the limit spreads it over the neighbours.
        max_stretch: Some(1.08),
        ..Default::default()
    }
}

fn pants_desc() -> MeshDesc {
    let p = drape::sim::MeshParams {
        collision_offset: 0.01,
        distance_stiffness: 20.0,
        distance_damping: 0.45,
        max_stretch: Some(1.08),
        // The distance force holds the trousers off the body, not along it: without a pull
        // towards their place they creep over the skin in a squat until the waistband
        // lies behind it.
        hold: 2.0,
        ..sticky_params()
    };
    mesh_desc(
        "pants",
        MeshKind::Garment,
        "../characters/default/pants.obj",
        Behaviour::Sticky,
        p,
        (0.06, 0.09, 0.2),
        true,
    )
}

fn cloth_params(follow: f32, offset: f32, attract: f32) -> drape::sim::MeshParams {
    drape::sim::MeshParams {
        attract,
        hold: 4.0,
        particle_mass: 0.005,
        // Stiff enough that the cloth's weight stretches it well inside the strain limit
        // (k/m = 3200 s⁻²; the solver takes three substeps a frame for it), so the limit
        // mends the motion's stretch and not the sag of every spring; damped at about 0.4
        // of critical.
        stiffness: 16.0,
        damping: 0.113,
        distance_stiffness: 1.0,
        distance_damping: 0.01,
        follow,
        wind_drag: 0.004,
        // Enough air damping for the attraction's rigid mode at one step a frame.
        drag: (attract * 0.0205 / 0.005).max(0.8),
        collision_offset: offset,
        // Loose cloth over the layers beneath keeps clear of them by more than the default:
        // between its particles the layer beneath would otherwise show through its
        // triangles where it bulges (a hip in the walk).
        layer_gap: 0.008,
        max_stretch: Some(1.06),
        ..Default::default()
    }
}

fn blouse_desc(follow: f32, offset: f32, attract: f32) -> MeshDesc {
    let mut d = mesh_desc(
        "blouse",
        MeshKind::Garment,
        "../characters/default/blouse.obj",
        Behaviour::Free,
        cloth_params(follow, offset, attract),
        (0.75, 0.72, 0.66),
        true,
    );
    d.behaviour_map = Some("../characters/default/blouse.map.ron".into());
    // The hem swings over the thighs, which are not its parents.
    d.params.projection = Some(drape::sim::ProjectionMode::All);
    d.bind_joints = [
        "pelvis",
        "spine",
        "chest",
        "neck",
        "upperarm_l",
        "upperarm_r",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    d
}

fn scene(
    name: &str,
    clip: &str,
    meshes: Vec<MeshDesc>,
    forces: drape::sim::Forces,
    camera: CameraDesc,
    solver: drape::sim::SolverParams,
) -> SceneFile {
    SceneFile {
        name: name.into(),
        character: CharacterDesc {
            skeleton: "../characters/default/skeleton.ron".into(),
            meshes,
        },
        motion: MotionDesc::new(clip),
        forces,
        solver,
        camera,
        lights: default_lights(),
        render: RenderDesc::default(),
        face: None,
        crowd: Vec::new(),
    }
}

fn write(path: &str, text: &str) -> Res<()> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
    if let Some(dir) = p.parent() {
        fs::create_dir_all(dir)?;
    }
    fs::write(&p, text)?;
    println!("wrote {path}");
    Ok(())
}

fn write_mesh(path: &str, m: &TriMesh, what: &str) -> Res<()> {
    let pos: Vec<Vec3A> = m.positions.iter().map(|&p| p.into()).collect();
    let mut n = vec![Vec3A::Y; pos.len()];
    compute_normals(&pos, &m.triangles, &mut n);
    let normals: Vec<Vec3> = n.iter().map(|&v| v.into()).collect();
    let groups: Vec<String> = m
        .groups
        .iter()
        .map(|(g, t)| format!("{g}: {} triangles", t.len()))
        .collect();
    let header = format!("Drape default character: {what}.\nGenerated by `cargo run --example make_assets`; metres, Y up, rest pose.\n{} vertices, {} triangles.\nGroups: {}", m.positions.len(), m.triangles.len(), groups.join(", "));
    write(path, &write_obj(m, &normals, &header))
}

fn main() -> Res<()> {
    let js = joints();
    let ells = ellipsoids(&js);
    let body = Body {
        ell: ells
            .iter()
            .map(|e| Ellipsoid::new(e.center, e.rotation, e.radii))
            .collect(),
        names: ells.iter().map(|e| e.name.clone()).collect(),
    };
    let skel = SkeletonFile {
        joints: js
            .iter()
            .map(|j| JointDesc {
                name: j.name.into(),
                parent: j.parent.map(|p| p.to_string()),
                offset: round_v(j.world - j.parent.map_or(Vec3::ZERO, |p| joint_pos(&js, p))),
            })
            .collect(),
        ellipsoids: ells,
    };
    let c = "assets/characters/default";
    write(&format!("{c}/skeleton.ron"), &to_ron(&skel)?)?;

    let sk = skin(&body, &js);
    let counts: Vec<String> = sk
        .groups
        .iter()
        .map(|(g, _)| format!("{g} {}", sk.group_vertices(g).map_or(0, |v| v.len())))
        .collect();
    println!(
        "skin: {} vertices ({})",
        sk.positions.len(),
        counts.join(", ")
    );
    write_mesh(&format!("{c}/skin.obj"), &sk, "skin")?;
    let p = pants(&body);
    println!("pants: {} vertices", p.positions.len());
    write_mesh(&format!("{c}/pants.obj"), &p, "pants")?;
    let (b, bmap) = blouse(&body, &js);
    println!("blouse: {} vertices", b.positions.len());
    write_mesh(&format!("{c}/blouse.obj"), &b, "blouse")?;
    write(
        &format!("{c}/blouse.map.ron"),
        &to_ron(&BehaviourMapFile::encode(&bmap))?,
    )?;
    let (s, smap) = skirt(&body);
    println!("skirt: {} vertices", s.positions.len());
    write_mesh(&format!("{c}/skirt.obj"), &s, "skirt")?;
    write(
        &format!("{c}/skirt.map.ron"),
        &to_ron(&BehaviourMapFile::encode(&smap))?,
    )?;

    let period = 1.1;
    write(
        "assets/motions/walk.ron",
        &to_ron(&clip(&js, 30.0, 33, |t| walk_pose(&js, t, period)))?,
    )?;
    write(
        "assets/motions/idle.ron",
        &to_ron(&clip(&js, 30.0, 240, |t| idle_pose(&js, t)))?,
    )?;
    write(
        "assets/motions/twirl.ron",
        &to_ron(&clip(&js, 30.0, 120, |t| twirl_pose(&js, t)))?,
    )?;

    // Symplectic (semi-implicit) Euler: as cheap as the paper's forward Euler and explicit too,
    // with a stability bound that needs fewer substeps for the stiff blouse (see
    // ARCHITECTURE.md).
    let solver = drape::sim::SolverParams {
        integrator: drape::sim::Integrator::SemiImplicitEuler,
        ..Default::default()
    };
    let walk_cam = CameraDesc {
        eye: Vec3::new(2.4, 1.45, 3.0),
        target: Vec3::new(0.0, 0.95, 0.3),
        fov_deg: 35.0,
        follow: true,
    };
    let default = scene(
        "Walk in trousers and blouse",
        "../motions/walk.ron",
        vec![skin_desc(), pants_desc(), blouse_desc(0.9, 0.006, 0.6)],
        drape::sim::Forces::default(),
        walk_cam,
        solver.clone(),
    );
    write("assets/scenes/default.ron", &to_ron(&default)?)?;

    let mut skirt_d = mesh_desc(
        "skirt",
        MeshKind::Garment,
        "../characters/default/skirt.obj",
        Behaviour::Free,
        cloth_params(0.5, 0.008, 0.4),
        (0.42, 0.06, 0.1),
        true,
    );
    skirt_d.behaviour_map = Some("../characters/default/skirt.map.ron".into());
    skirt_d.bind_joints = vec!["pelvis".into(), "spine".into()];
    let mut skirt_solver = solver.clone();
    skirt_solver.projection = drape::sim::ProjectionMode::All;
    let breeze = drape::sim::Forces {
        wind: drape::sim::Wind {
            direction: Vec3::new(1.0, 0.0, 0.3),
            speed: 2.5,
            gust_amplitude: 0.6,
            gust_frequency: 0.4,
        },
        ..Default::default()
    };
    let still_cam = CameraDesc {
        eye: Vec3::new(1.9, 1.3, 2.6),
        target: Vec3::new(0.0, 0.9, 0.0),
        fov_deg: 35.0,
        follow: false,
    };
    let sc = scene(
        "Twirl in a skirt",
        "../motions/twirl.ron",
        vec![skin_desc(), skirt_d, blouse_desc(0.9, 0.006, 0.6)],
        breeze,
        still_cam.clone(),
        skirt_solver,
    );
    write("assets/scenes/skirt.ron", &to_ron(&sc)?)?;

    let gale = drape::sim::Forces {
        wind: drape::sim::Wind {
            direction: Vec3::new(1.0, 0.0, -0.2),
            speed: 9.0,
            gust_amplitude: 0.8,
            gust_frequency: 0.7,
        },
        ..Default::default()
    };
    // A blouse pressed against the body by a gale must not sink into the trousers: check
    // every ellipsoid, not just the parent.
    let wind = scene(
        "Blouse in a gusting wind",
        "../motions/idle.ron",
        vec![skin_desc(), pants_desc(), blouse_desc(0.6, 0.006, 0.25)],
        gale,
        still_cam,
        drape::sim::SolverParams {
            projection: drape::sim::ProjectionMode::All,
            ..solver.clone()
        },
    );
    write("assets/scenes/wind.ron", &to_ron(&wind)?)?;

    // Walking never bends a knee far: a deep squat with the arms over the head stretches the
    // trousers over the knees and seat and lifts the blouse with the arms.
    write(
        "assets/motions/squat.ron",
        &to_ron(&clip(&js, 30.0, (SQUAT_PERIOD * 30.0) as usize, |t| {
            squat_pose(&js, t)
        }))?,
    )?;
    // Still, from the front left, framing the feet up to the head standing and the raised
    // hands squatting (below 2 m).
    let squat_cam = CameraDesc {
        eye: Vec3::new(2.0, 1.25, 2.75),
        target: Vec3::new(0.0, 0.92, 0.0),
        fov_deg: 35.0,
        follow: false,
    };
    let squat = scene(
        "Squat in trousers and blouse",
        "../motions/squat.ron",
        vec![skin_desc(), pants_desc(), blouse_desc(0.9, 0.006, 0.6)],
        drape::sim::Forces::default(),
        squat_cam,
        solver,
    );
    write("assets/scenes/squat.ron", &to_ron(&squat)?)?;
    Ok(())
}
