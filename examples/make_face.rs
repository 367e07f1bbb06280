#![allow(clippy::needless_range_loop)]
//! Generates the generic MPEG-4 face under `assets/face/`: the mask (OBJ with UVs), its
//! parts (eyes, teeth, tongue, mouth, hair), the face description (feature points, lips,
//! jaw, muscles, skull and jaw ellipsoids), a default skin texture, and a sample speech
//! track and FAP file so the face talks out of the box.
//!
//! `cargo run --example make_face` rewrites them; the output is deterministic.
//!
//! The mask is MediaPipe's canonical face (`examples/data/`, Apache-2.0): a real face's
//! shape and topology, 468 vertices in MediaPipe's landmark order, so vertex *i* of the
//! mask is landmark *i* of a MediaPipe track. Its tessellation covers the eyes and the
//! mouth; the triangles inside the eyelid contours and the inner lip contour are removed
//! (the eye openings and the lip split), and the lips, a little parted in the source, are
//! closed at rest by moving each lip towards the middle line, most at its inner edge and
//! not at all at its outer edge. The mask is moved into the head's frame (its centre at
//! the origin, metres); the hair, scalp, skull and jaw are built around it.

use std::collections::HashSet;
use std::f32::consts::PI;
use std::fs;
use std::path::Path;

use drape::face::fdp::{FpId, LIP_CORNERS, LOWER_LIP_POINTS, UPPER_LIP_POINTS};
use drape::face::landmarks::MEDIAPIPE_POINTS;
use drape::face::speech::speech_track;
use drape::face::FaceParams;
use drape::geometry::{compute_normals, Ellipsoid, TriMesh};
use drape::scene::face::{
    load_face, write_fap, write_track, FaceEllipsoid, FaceFile, FapFile, MuscleDesc, PartDesc,
};
use drape::scene::obj::{parse_obj, write_obj};
use drape::scene::to_ron;
use drape::scene::FsSource;
use glam::{Quat, Vec2, Vec3, Vec3A};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

/// What the sample track says.
const SENTENCE: &str =
    "Hello! My name is Drape. I wear my clothes, I walk, and now I can talk to you.";

/// The canonical face: centimetres, Y up, looking along +Z, subject's left at +X.
const SOURCE: &str = "examples/data/mediapipe_canonical_face.obj";
/// The head's centre in the source's coordinates, centimetres: about the ear canals'
/// height, halfway between the forehead and the back of a head of average length. It
/// becomes the face frame's origin, where a body's head ellipsoid has its centre.
const SOURCE_HEAD_CENTER: Vec3 = Vec3::new(0.0, 1.0, -3.5);
/// Semi-axes of the head the hair, scalp and cranium are built on, metres, about the origin.
const HEAD: Vec3 = Vec3::new(0.080, 0.115, 0.097);

// MediaPipe's contours (Face Landmarker's landmark indices), each in order along the mesh.
/// Upper lip, outer edge, from the right corner to the left.
const LIP_UPPER_OUTER: [u32; 11] = [61, 185, 40, 39, 37, 0, 267, 269, 270, 409, 291];
/// Lower lip, outer edge, right corner to left.
const LIP_LOWER_OUTER: [u32; 11] = [61, 146, 91, 181, 84, 17, 314, 405, 321, 375, 291];
/// Upper lip, inner edge, right corner to left.
const LIP_UPPER_INNER: [u32; 11] = [78, 191, 80, 81, 82, 13, 312, 311, 310, 415, 308];
/// Lower lip, inner edge, right corner to left.
const LIP_LOWER_INNER: [u32; 11] = [78, 95, 88, 178, 87, 14, 317, 402, 318, 324, 308];
/// The right eye's opening (subject's right), a closed loop: lower lid from the outer
/// corner, then the upper lid back.
const EYE_RIGHT: [u32; 16] = [
    33, 7, 163, 144, 145, 153, 154, 155, 133, 173, 157, 158, 159, 160, 161, 246,
];
/// The left eye's opening, the same way round.
const EYE_LEFT: [u32; 16] = [
    263, 249, 390, 373, 374, 380, 381, 382, 362, 398, 384, 385, 386, 387, 388, 466,
];
/// Brows, upper and lower edge, outer end to inner.
const BROW_RIGHT: ([u32; 5], [u32; 5]) = ([70, 63, 105, 66, 107], [46, 53, 52, 65, 55]);
const BROW_LEFT: ([u32; 5], [u32; 5]) = ([300, 293, 334, 296, 336], [276, 283, 282, 295, 285]);

/// Feature points the trackers do not give (so they are not in
/// [`MEDIAPIPE_POINTS`]) but the mask carries, on MediaPipe's vertices.
const MASK_ONLY_POINTS: [((u8, u8), u32, &str); 8] = [
    ((9, 13), 351, "left side of the nose bridge"),
    ((9, 14), 122, "right side of the nose bridge"),
    (
        (10, 1),
        356,
        "left ear, top: the face's outline at the temple",
    ),
    ((10, 2), 127, "right ear, top"),
    ((10, 3), 361, "left ear, lobe: the outline below the ear"),
    ((10, 4), 132, "right ear, lobe"),
    ((11, 2), 332, "left of the hairline"),
    ((11, 3), 103, "right of the hairline"),
];

/// The eyeball's radius, metres.
const EYE_RADIUS: f32 = 0.0122;

fn smoothstep(a: f32, b: f32, x: f32) -> f32 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Azimuth (about +Y, 0 ahead, + to the face's left) and elevation of a direction.
fn angles(p: Vec3) -> (f32, f32) {
    (p.x.atan2(p.z), p.y.atan2(Vec2::new(p.x, p.z).length()))
}

/// Texture coordinates of a point of the face: (azimuth, elevation) about the head's
/// centre, v down. The face is star-shaped from there, so no two triangles overlap.
fn uv_of(p: Vec3) -> Vec2 {
    let (phi, theta) = angles(p);
    Vec2::new(0.5 + phi / 3.0, 0.5 - (theta + 0.09) / 1.75)
}

/// Whether `p` lies inside the polygon `poly` (crossing rule).
fn inside(poly: &[Vec2], p: Vec2) -> bool {
    let mut c = false;
    let mut j = poly.len() - 1;
    for i in 0..poly.len() {
        let (a, b) = (poly[i], poly[j]);
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            c = !c;
        }
        j = i;
    }
    c
}

/// Distance from `p` to the closed polygon's outline.
fn outline_distance(poly: &[Vec2], p: Vec2) -> f32 {
    let mut best = f32::INFINITY;
    for i in 0..poly.len() {
        best = best.min(segment_distance(poly[i], poly[(i + 1) % poly.len()], p));
    }
    best
}

fn segment_distance(a: Vec2, b: Vec2, p: Vec2) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
    p.distance(a + ab * t)
}

/// Distance to an open polyline.
fn polyline_distance(line: &[Vec2], p: Vec2) -> f32 {
    line.windows(2)
        .map(|w| segment_distance(w[0], w[1], p))
        .fold(f32::INFINITY, f32::min)
}

/// The value of a contour at `x`, linear between its vertices (the contour runs along x).
fn along(points: &[Vec3], x: f32, f: impl Fn(Vec3) -> f32) -> f32 {
    for w in points.windows(2) {
        let (a, b) = (w[0], w[1]);
        if (a.x..=b.x).contains(&x) {
            let t = if b.x > a.x {
                (x - a.x) / (b.x - a.x)
            } else {
                0.0
            };
            return f(a) + (f(b) - f(a)) * t;
        }
    }
    if x < points[0].x {
        f(points[0])
    } else {
        f(points[points.len() - 1])
    }
}

/// Which part of the lips a vertex is on.
#[derive(Clone, Copy, PartialEq, Debug)]
enum Lip {
    None,
    Upper,
    Lower,
    /// Between the inner and the outer corners: moves with the upper lip.
    Corner,
}

struct Mask {
    tri: TriMesh,
    lip: Vec<Lip>,
    /// The face's outline, a closed loop of vertices.
    outline: Vec<u32>,
}

impl Mask {
    fn at(&self, v: u32) -> Vec3 {
        self.tri.positions[v as usize]
    }

    fn contour(&self, vs: &[u32]) -> Vec<Vec3> {
        vs.iter().map(|&v| self.at(v)).collect()
    }

    /// The closed inner lip line at rest, (y, z) at `x`.
    fn lip_line(&self, x: f32) -> (f32, f32) {
        let up = self.contour(&LIP_UPPER_INNER);
        (along(&up, x, |p| p.y), along(&up, x, |p| p.z))
    }
}

fn mask() -> Res<Mask> {
    let text = fs::read_to_string(SOURCE)?;
    let mut tri = parse_obj(Path::new(SOURCE), &text)?;
    if tri.positions.len() != 468 {
        return Err(format!("{SOURCE}: expected MediaPipe's 468 vertices").into());
    }
    for p in &mut tri.positions {
        *p = (*p - SOURCE_HEAD_CENTER) * 0.01;
    }
    // Every contour must run along the mesh's edges: a check on the index tables above.
    let mut edges = HashSet::new();
    for t in &tri.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edges.insert((a.min(b), a.max(b)));
        }
    }
    let closed = |c: &[u32]| -> Vec<u32> { c.iter().copied().chain([c[0]]).collect() };
    for (name, c) in [
        ("upper outer lip", LIP_UPPER_OUTER.to_vec()),
        ("lower outer lip", LIP_LOWER_OUTER.to_vec()),
        ("upper inner lip", LIP_UPPER_INNER.to_vec()),
        ("lower inner lip", LIP_LOWER_INNER.to_vec()),
        ("right eye", closed(&EYE_RIGHT)),
        ("left eye", closed(&EYE_LEFT)),
        ("right brow", BROW_RIGHT.0.to_vec()),
        ("left brow", BROW_LEFT.0.to_vec()),
    ] {
        for w in c.windows(2) {
            if !edges.contains(&(w[0].min(w[1]), w[0].max(w[1]))) {
                return Err(format!("{name}: {}–{} is not an edge", w[0], w[1]).into());
            }
        }
    }

    // Openings: the triangles of contour vertices only that lie inside the contour.
    let mouth: Vec<u32> = LIP_UPPER_INNER
        .iter()
        .chain(LIP_LOWER_INNER[1..10].iter().rev())
        .copied()
        .collect();
    let openings = [mouth, EYE_RIGHT.to_vec(), EYE_LEFT.to_vec()];
    let before = tri.triangles.len();
    let xy = |p: Vec3| Vec2::new(p.x, p.y);
    tri.triangles.retain(|t| {
        !openings.iter().any(|o| {
            let poly: Vec<Vec2> = o.iter().map(|&v| xy(tri.positions[v as usize])).collect();
            let centroid = t.iter().map(|&v| tri.positions[v as usize]).sum::<Vec3>() / 3.0;
            t.iter().all(|v| o.contains(v)) && inside(&poly, xy(centroid))
        })
    });
    println!(
        "openings: {} triangles removed from the eyes and mouth",
        before - tri.triangles.len()
    );

    // Lips: which vertices, which lip.
    let pos = tri.positions.clone();
    let outer: Vec<Vec2> = LIP_UPPER_OUTER
        .iter()
        .chain(LIP_LOWER_OUTER[1..10].iter().rev())
        .map(|&v| xy(pos[v as usize]))
        .collect();
    let c = |vs: &[u32]| -> Vec<Vec3> { vs.iter().map(|&v| pos[v as usize]).collect() };
    let (uo, lo, ui, li) = (
        c(&LIP_UPPER_OUTER),
        c(&LIP_LOWER_OUTER),
        c(&LIP_UPPER_INNER),
        c(&LIP_LOWER_INNER),
    );
    let inner_corner = ui[ui.len() - 1].x;
    let on_outer = |v: u32| LIP_UPPER_OUTER.contains(&v) || LIP_LOWER_OUTER.contains(&v);
    let mut lip = vec![Lip::None; pos.len()];
    for (v, p) in pos.iter().enumerate() {
        let q = xy(*p);
        if !(inside(&outer, q) || on_outer(v as u32) || outline_distance(&outer, q) < 1e-5) {
            continue;
        }
        lip[v] = if p.x.abs() > inner_corner - 1e-4 {
            // Between the inner and the outer corner: on the line between them a corner,
            // above it the upper lip, below it the lower.
            let (i, o) = if p.x > 0.0 {
                (ui[ui.len() - 1], uo[uo.len() - 1])
            } else {
                (ui[0], uo[0])
            };
            let t = ((p.x - i.x) / (o.x - i.x)).clamp(0.0, 1.0);
            let line = i.y + (o.y - i.y) * t;
            if (p.y - line).abs() < 0.001 {
                Lip::Corner
            } else if p.y > line {
                Lip::Upper
            } else {
                Lip::Lower
            }
        } else {
            let mid = 0.5 * (along(&ui, p.x, |p| p.y) + along(&li, p.x, |p| p.y));
            if LIP_LOWER_INNER[1..10].contains(&(v as u32)) || p.y < mid {
                Lip::Lower
            } else {
                Lip::Upper
            }
        };
    }
    // Close the lips: each moves towards the middle line between the inner edges.
    for (v, p) in tri.positions.iter_mut().enumerate() {
        let x = p.x;
        let mid_y = 0.5 * (along(&ui, x, |p| p.y) + along(&li, x, |p| p.y));
        let mid_z = 0.5 * (along(&ui, x, |p| p.z) + along(&li, x, |p| p.z));
        let (edge, inner) = match lip[v] {
            Lip::Upper => (&uo, &ui),
            Lip::Lower => (&lo, &li),
            _ => continue,
        };
        let (ey, iy) = (along(edge, x, |p| p.y), along(inner, x, |p| p.y));
        let t = ((ey - p.y) / (ey - iy)).clamp(0.0, 1.0);
        p.y += t * (mid_y - iy);
        p.z += t * (mid_z - along(inner, x, |p| p.z));
    }
    tri.uvs = tri.positions.iter().map(|&p| uv_of(p)).collect();
    tri.corner_uvs.clear();
    tri.groups.clear();

    // The outline: the boundary loop that is not an opening.
    let mut count = std::collections::HashMap::new();
    for t in &tri.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *count.entry((a.min(b), a.max(b))).or_insert(0u32) += 1;
        }
    }
    let in_opening = |v: u32| openings.iter().any(|o| o.contains(&v));
    let mut outline: Vec<u32> = count
        .iter()
        .filter(|(e, n)| **n == 1 && !in_opening(e.0))
        .flat_map(|(e, _)| [e.0, e.1])
        .collect();
    outline.sort_unstable();
    outline.dedup();
    Ok(Mask { tri, lip, outline })
}

/// The face's outline as elevation limits by azimuth: `(phi, top, bottom)` samples.
fn outline_limits(m: &Mask) -> Vec<(f32, f32, f32)> {
    let mut out = Vec::new();
    let mut k = -1.6f32;
    while k <= 1.6 {
        let near: Vec<f32> = m
            .outline
            .iter()
            .map(|&v| angles(m.at(v)))
            .filter(|(phi, _)| (phi - k).abs() < 0.08)
            .map(|(_, t)| t)
            .collect();
        if near.len() >= 2 {
            let top = near.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let bottom = near.iter().copied().fold(f32::INFINITY, f32::min);
            out.push((k, top, bottom));
        }
        k += 0.04;
    }
    out
}

/// Whether a direction lies over the face, `margin` radians inside its outline.
fn over_face(limits: &[(f32, f32, f32)], phi: f32, theta: f32, margin: f32) -> bool {
    let Some(&(_, top, bottom)) = limits
        .iter()
        .min_by(|a, b| (a.0 - phi).abs().total_cmp(&(b.0 - phi).abs()))
    else {
        return false;
    };
    let (lo, hi) = (limits[0].0, limits[limits.len() - 1].0);
    phi > lo + margin && phi < hi - margin && theta < top - margin && theta > bottom + margin
}

/// An ellipsoid shrunk about its centre until every point lies at least `gap` outside it.
fn fit_inside(center: Vec3, radii: Vec3, points: &[Vec3], gap: f32) -> Ellipsoid {
    let mut e = Ellipsoid::new(center, Quat::IDENTITY, radii);
    for _ in 0..200 {
        let worst = points
            .iter()
            .map(|&p| e.exact_distance(p.into()))
            .fold(f32::INFINITY, f32::min);
        if worst >= gap {
            break;
        }
        e.radii *= 0.99;
    }
    e
}

fn ellipsoid_desc(name: &str, e: &Ellipsoid) -> FaceEllipsoid {
    FaceEllipsoid {
        name: name.into(),
        center: round_v(e.center.into()),
        rotation: Quat::IDENTITY,
        radii: round_v(e.radii.into()),
    }
}

fn round_v(v: Vec3) -> Vec3 {
    let r = |x: f32| (x * 1e5).round() / 1e5;
    Vec3::new(r(v.x), r(v.y), r(v.z))
}

/// A closed ellipsoid mesh (for eyes, tongue and the mouth cavity).
fn blob(
    out: &mut TriMesh,
    group: &str,
    center: Vec3,
    radii: Vec3,
    rings: usize,
    segs: usize,
    inward: bool,
) {
    let base = out.positions.len() as u32;
    let start = out.triangles.len();
    for i in 0..=rings {
        let t = PI * i as f32 / rings as f32;
        for j in 0..segs {
            let a = 2.0 * PI * j as f32 / segs as f32;
            let d = Vec3::new(t.sin() * a.cos(), t.cos(), t.sin() * a.sin());
            out.positions.push(center + d * radii);
            out.uvs
                .push(Vec2::new(j as f32 / segs as f32, i as f32 / rings as f32));
        }
    }
    for i in 0..rings as u32 {
        for j in 0..segs as u32 {
            let j1 = (j + 1) % segs as u32;
            let a = base + i * segs as u32 + j;
            let b = base + i * segs as u32 + j1;
            let c = base + (i + 1) * segs as u32 + j1;
            let d = base + (i + 1) * segs as u32 + j;
            let (t1, t2) = ([a, b, c], [a, c, d]);
            for t in [t1, t2] {
                out.triangles
                    .push(if inward { [t[0], t[2], t[1]] } else { t });
            }
        }
    }
    let verts: Vec<u32> = out.triangles[start..].iter().flatten().copied().collect();
    let mut vs = verts;
    vs.sort_unstable();
    vs.dedup();
    out.groups.push((
        group.into(),
        (start..out.triangles.len()).map(|t| t as u32).collect(),
    ));
    let _ = vs;
}

/// A curved slab of teeth behind the lips, following the lip line's arch: from `top` to
/// `bottom` metres above the lip line, its front `depth` behind the lip line.
fn teeth(out: &mut TriMesh, m: &Mask, group: &str, top: f32, bottom: f32, depth: f32) {
    let base = out.positions.len() as u32;
    let start = out.triangles.len();
    let n = 13;
    let half = m.at(LIP_UPPER_INNER[10]).x * 1.1;
    for k in 0..n {
        let x = -half + 2.0 * half * k as f32 / (n - 1) as f32;
        let (y, z) = m.lip_line(x.clamp(-half / 1.1, half / 1.1));
        // The arch curves back faster than the lips at the sides.
        let back = 0.008 * (x / half).powi(2);
        for (dy, inset) in [
            (top, depth),
            (bottom, depth),
            (bottom, depth + 0.008),
            (top, depth + 0.008),
        ] {
            let x_in = x * (1.0 - 0.25 * (inset - depth) / 0.008);
            out.positions
                .push(Vec3::new(x_in, y + dy, z - inset - back));
            out.uvs.push(Vec2::ZERO);
        }
    }
    for k in 0..n as u32 - 1 {
        for f in 0..4u32 {
            let a = base + k * 4 + f;
            let b = base + k * 4 + (f + 1) % 4;
            let c = base + (k + 1) * 4 + (f + 1) % 4;
            let d = base + (k + 1) * 4 + f;
            out.triangles.push([a, c, d]);
            out.triangles.push([a, b, c]);
        }
    }
    out.groups.push((
        group.into(),
        (start..out.triangles.len()).map(|t| t as u32).collect(),
    ));
}

/// A shell of the head's shape scaled by `scale`, keeping the cells `keep` accepts (by the
/// azimuth and elevation of their centre).
fn shell(
    out: &mut TriMesh,
    group: &str,
    scale: Vec3,
    (rings, segs): (usize, usize),
    keep: impl Fn(f32, f32) -> bool,
) {
    let start = out.triangles.len();
    let r = HEAD * scale;
    let mut idx = vec![vec![u32::MAX; segs]; rings + 1];
    for (i, row) in idx.iter_mut().enumerate() {
        let theta = PI / 2.0 - PI * i as f32 / rings as f32;
        for (j, slot) in row.iter_mut().enumerate() {
            let phi = 2.0 * PI * j as f32 / segs as f32;
            let d = Vec3::new(
                theta.cos() * phi.sin(),
                theta.sin(),
                theta.cos() * phi.cos(),
            );
            *slot = out.positions.len() as u32;
            out.positions.push(d * r);
            out.uvs.push(Vec2::ZERO);
        }
    }
    for i in 0..rings {
        for j in 0..segs {
            let j1 = (j + 1) % segs;
            let c = (out.positions[idx[i][j] as usize]
                + out.positions[idx[i][j1] as usize]
                + out.positions[idx[i + 1][j] as usize]
                + out.positions[idx[i + 1][j1] as usize])
                / 4.0;
            let (phi, theta) = angles(c);
            if !keep(phi, theta) {
                continue;
            }
            let (a, b, cc, d) = (idx[i][j], idx[i][j1], idx[i + 1][j1], idx[i + 1][j]);
            out.triangles.push([a, cc, b]);
            out.triangles.push([a, d, cc]);
        }
    }
    out.groups.push((
        group.into(),
        (start..out.triangles.len()).map(|t| t as u32).collect(),
    ));
}

/// Hair: a cap from a hairline down to the crown. The hairline runs a little over the top
/// of the face's outline (hiding its edge), above the ears at the sides and down to the
/// nape at the back; it is smoothed around the head so it has no steps.
fn hair(out: &mut TriMesh, limits: &[(f32, f32, f32)]) {
    let start = out.triangles.len();
    let base = out.positions.len() as u32;
    let (rings, segs) = (14usize, 72usize);
    let r = HEAD * Vec3::new(1.07, 1.06, 1.08);
    let (lo, hi) = (limits[0].0, limits[limits.len() - 1].0);
    let raw = |phi: f32| -> f32 {
        if phi > lo + 0.05 && phi < hi - 0.05 {
            let (_, top, _) = limits
                .iter()
                .copied()
                .min_by(|a, b| (a.0 - phi).abs().total_cmp(&(b.0 - phi).abs()))
                .unwrap_or((0.0, 0.6, 0.0));
            top - 0.1
        } else {
            // Above the ears, then down to the nape behind them.
            let side = limits[if phi > 0.0 { limits.len() - 1 } else { 0 }].1 - 0.1;
            let behind = smoothstep(hi + 0.3, PI - 0.4, phi.abs());
            side + (-0.7 - side) * behind
        }
    };
    let line: Vec<f32> = (0..segs)
        .map(|j| {
            let phi = |k: i32| {
                let a = 2.0 * PI * (j as i32 + k) as f32 / segs as f32;
                (a + PI).rem_euclid(2.0 * PI) - PI
            };
            (-3..=3).map(|k| raw(phi(k))).sum::<f32>() / 7.0
        })
        .collect();
    for i in 0..=rings {
        for j in 0..segs {
            let phi = 2.0 * PI * j as f32 / segs as f32;
            let t = i as f32 / rings as f32;
            let theta = line[j] + (PI / 2.0 - line[j]) * t;
            let d = Vec3::new(
                theta.cos() * phi.sin(),
                theta.sin(),
                theta.cos() * phi.cos(),
            );
            out.positions.push(d * r);
            out.uvs.push(Vec2::ZERO);
        }
    }
    let w = segs as u32;
    for i in 0..rings as u32 {
        for j in 0..w {
            let j1 = (j + 1) % w;
            let (a, b, c, d) = (
                base + i * w + j,
                base + i * w + j1,
                base + (i + 1) * w + j1,
                base + (i + 1) * w + j,
            );
            out.triangles.push([a, b, c]);
            out.triangles.push([a, c, d]);
        }
    }
    out.groups.push((
        "hair".into(),
        (start..out.triangles.len()).map(|t| t as u32).collect(),
    ));
}

/// The default skin texture: skin tone with darker lips, brows, lid lines and a blush,
/// painted in the mask's texture space from its own contours.
fn texture(m: &Mask) -> image::RgbImage {
    let size = 512u32;
    let mut img = image::RgbImage::new(size, size);
    let skin = [0.66f32, 0.45, 0.35];
    let lip = [0.55f32, 0.24, 0.22];
    let brow = [0.25f32, 0.16, 0.11];
    let uv = |v: u32| m.tri.uvs[v as usize];
    let poly = |a: &[u32], b: &[u32]| -> Vec<Vec2> {
        a.iter().chain(b.iter().rev()).map(|&v| uv(v)).collect()
    };
    let lips = poly(&LIP_UPPER_OUTER, &LIP_LOWER_OUTER[1..10]);
    let brows = [
        poly(&BROW_RIGHT.0, &BROW_RIGHT.1),
        poly(&BROW_LEFT.0, &BROW_LEFT.1),
    ];
    let lids: Vec<Vec<Vec2>> = [&EYE_RIGHT, &EYE_LEFT]
        .iter()
        .map(|e| {
            [0usize, 15, 14, 13, 12, 11, 10, 9, 8]
                .iter()
                .map(|&k| uv(e[k]))
                .collect()
        })
        .collect();
    let cheeks = [uv(425), uv(205)];
    let texel = 1.0 / size as f32;
    for y in 0..size {
        for x in 0..size {
            let p = Vec2::new((x as f32 + 0.5) * texel, (y as f32 + 0.5) * texel);
            let mut c = skin;
            let mix = |c: &mut [f32; 3], to: [f32; 3], t: f32| {
                for k in 0..3 {
                    c[k] += (to[k] - c[k]) * t.clamp(0.0, 1.0);
                }
            };
            // Soft edges, about a millimetre wide.
            let region = |poly: &[Vec2], soft: f32| {
                let d = outline_distance(poly, p) / (soft * texel);
                if inside(poly, p) {
                    0.5 + 0.5 * smoothstep(0.0, 1.0, d)
                } else {
                    0.5 - 0.5 * smoothstep(0.0, 1.0, d)
                }
            };
            for k in cheeks {
                let d = p.distance(k) / 0.05;
                mix(&mut c, [0.8, 0.5, 0.43], 0.3 * (-d * d).exp());
            }
            mix(&mut c, lip, region(&lips, 2.5));
            for b in &brows {
                mix(&mut c, brow, 0.9 * region(b, 2.0));
            }
            for l in &lids {
                let d = polyline_distance(l, p) / texel;
                mix(
                    &mut c,
                    [0.1, 0.07, 0.05],
                    0.85 * (1.0 - smoothstep(0.8, 2.2, d)),
                );
            }
            let to8 = |x: f32| (x.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0).round() as u8;
            img.put_pixel(x, y, image::Rgb([to8(c[0]), to8(c[1]), to8(c[2])]));
        }
    }
    img
}

/// A neck under the face, reaching down into the collar (the skin's own head and neck are
/// replaced by the face in face scenes).
fn neck(out: &mut TriMesh) {
    let start = out.triangles.len();
    let base = out.positions.len() as u32;
    let (rings, segs) = (6usize, 20usize);
    for i in 0..=rings {
        let y = -0.08 - 0.14 * i as f32 / rings as f32;
        // Wider where it meets the shoulders.
        let grow = 1.0 + 0.35 * ((i as f32 / rings as f32) - 0.6).max(0.0) / 0.4;
        for j in 0..segs {
            let a = 2.0 * PI * j as f32 / segs as f32;
            out.positions.push(Vec3::new(
                0.047 * grow * a.sin(),
                y,
                -0.012 + 0.05 * grow * a.cos(),
            ));
            out.uvs.push(Vec2::ZERO);
        }
    }
    for i in 0..rings as u32 {
        for j in 0..segs as u32 {
            let j1 = (j + 1) % segs as u32;
            let a = base + i * segs as u32 + j;
            let b = base + i * segs as u32 + j1;
            let c = base + (i + 1) * segs as u32 + j1;
            let d = base + (i + 1) * segs as u32 + j;
            out.triangles.push([a, c, b]);
            out.triangles.push([a, d, c]);
        }
    }
    out.groups.push((
        "neck".into(),
        (start..out.triangles.len()).map(|t| t as u32).collect(),
    ));
}

fn part(
    group: &str,
    color: (f32, f32, f32),
    on_jaw: bool,
    roughness: f32,
    double_sided: bool,
) -> PartDesc {
    PartDesc {
        group: group.into(),
        color,
        on_jaw,
        roughness,
        double_sided,
    }
}

fn main() -> Res<()> {
    let m = mask()?;
    let pos = &m.tri.positions;
    println!(
        "mask: {} vertices, {} triangles",
        pos.len(),
        m.tri.triangles.len()
    );

    // Feature points: MediaPipe's mapping (vertex i is landmark i), then the mask's own.
    let mut points: Vec<(String, u32)> = MEDIAPIPE_POINTS
        .iter()
        .map(|p| (p.fp.to_string(), u32::from(p.landmarks[0])))
        .collect();
    for ((g, i), v, _) in MASK_ONLY_POINTS {
        points.push((FpId::new(g, i).to_string(), v));
    }
    let point = |id: &str| points.iter().find(|(p, _)| p == id).map(|(_, v)| *v);
    let at = |id: &str| point(id).map(|v| pos[v as usize]).unwrap_or(Vec3::ZERO);

    // Lips: every lip vertex follows the nearest lip point of its own lip.
    // The point a lip vertex is listed with names its lip (the face blends that lip's
    // points): the nearest of its own lip's points alone, or for a corner the nearest corner.
    let names = |ids: &[FpId]| -> Vec<String> { ids.iter().map(|p| p.to_string()).collect() };
    let upper_pts = names(&UPPER_LIP_POINTS);
    let lower_pts = names(&LOWER_LIP_POINTS);
    let corner_pts = names(&LIP_CORNERS);
    let mut lips = Vec::new();
    for (v, &l) in m.lip.iter().enumerate() {
        let pool: &[String] = match l {
            Lip::Upper => &upper_pts,
            Lip::Lower => &lower_pts,
            Lip::Corner => &corner_pts,
            Lip::None => continue,
        };
        let p = pos[v];
        let best = pool
            .iter()
            .filter_map(|id| point(id).map(|pv| (id, pos[pv as usize].distance(p))))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((id, d)) = best {
            // A lip's own points are listed too: one the track does not drive then follows
            // its lip like any lip vertex.
            if d < 0.03 {
                lips.push((v as u32, id.clone()));
            }
        }
    }

    // Eyelids: each edge vertex between the corners follows its lid.
    for (eye, upper, lower) in [
        (&EYE_LEFT, ["3.1", "3.13"], ["3.3", "3.9"]),
        (&EYE_RIGHT, ["3.2", "3.14"], ["3.4", "3.10"]),
    ] {
        for (k, &v) in eye.iter().enumerate() {
            let pool = match k {
                0 | 8 => continue,
                1..=7 => lower,
                _ => upper,
            };
            let p = pos[v as usize];
            if let Some(id) = pool
                .iter()
                .min_by(|a, b| at(a).distance(p).total_cmp(&at(b).distance(p)))
            {
                lips.push((v, (*id).to_string()));
            }
        }
    }
    // The upper lids' skin up to the next ring of vertices moves with the edge (the lid's
    // tarsal plate is stiff): the bend of a blink then falls on the larger triangles above.
    let mut ring = Vec::new();
    for (eye, upper) in [(&EYE_LEFT, ["3.1", "3.13"]), (&EYE_RIGHT, ["3.2", "3.14"])] {
        let edge: Vec<u32> = eye[9..16].to_vec();
        for t in &m.tri.triangles {
            for &v in t {
                let touches = t.iter().any(|u| edge.contains(u));
                let above = pos[v as usize].y > pos[eye[0] as usize].y.max(pos[eye[8] as usize].y);
                if touches && !eye.contains(&v) && above && !ring.iter().any(|(r, _)| *r == v) {
                    let p = pos[v as usize];
                    if let Some(id) = upper
                        .iter()
                        .min_by(|a, b| at(a).distance(p).total_cmp(&at(b).distance(p)))
                    {
                        ring.push((v, (*id).to_string()));
                    }
                }
            }
        }
    }
    lips.extend(ring);
    lips.sort_unstable();

    // Jaw: the lower lip, and the lower face below the line from the mouth's corners to the
    // jaw's angles.
    let corner = at("8.3");
    let angle = at("2.13");
    let jaw_line = |x: f32| {
        let t = ((x.abs() - corner.x) / (angle.x - corner.x)).clamp(0.0, 1.0);
        corner.y + (angle.y - corner.y) * t
    };
    let jaw_vertices: Vec<u32> = (0..pos.len())
        .filter(|&v| {
            let p = pos[v];
            m.lip[v] == Lip::Lower
                || (m.lip[v] == Lip::None && p.x.abs() < angle.x + 0.004 && p.y < jaw_line(p.x))
        })
        .map(|v| v as u32)
        .collect();
    // Border: the outline above the jaw's angles moves with the skull only.
    let border: Vec<u32> = m
        .outline
        .iter()
        .copied()
        .filter(|&v| pos[v as usize].y > angle.y + 0.005)
        .collect();

    // The nose is cartilage and bone: it moves with the skull (its tiny triangles around the
    // nostrils would crease under the upper lip's pull).
    let (wing_l, wing_r, sub, bridge) = (at("9.1"), at("9.2"), at("9.15"), at("9.12"));
    let nose: Vec<u32> = (0..pos.len() as u32)
        .filter(|&v| {
            let p = pos[v as usize];
            m.lip[v as usize] == Lip::None
                && p.x < wing_l.x + 0.001
                && p.x > wing_r.x - 0.001
                && p.y > sub.y - 0.0005
                && p.y < bridge.y - 0.012
                && p.z > wing_l.z.min(wing_r.z) - 0.004
        })
        .collect();
    println!("nose: {} vertices held to the skull", nose.len());
    let mut border = border;
    border.extend(&nose);
    border.sort_unstable();
    border.dedup();

    // Muscles: (name, head, tail, stiffness).
    let defs: &[(&str, &str, &str, f32)] = &[
        ("zygomatic_major_l", "5.3", "8.3", 3.0),
        ("zygomatic_major_r", "5.4", "8.4", 3.0),
        ("zygomatic_minor_l", "5.3", "8.5", 2.0),
        ("zygomatic_minor_r", "5.4", "8.6", 2.0),
        ("levator_labii_l", "9.13", "8.9", 2.0),
        ("levator_labii_r", "9.14", "8.10", 2.0),
        ("levator_nasi_l", "9.12", "9.1", 1.5),
        ("levator_nasi_r", "9.12", "9.2", 1.5),
        ("risorius_l", "2.13", "8.3", 2.0),
        ("risorius_r", "2.14", "8.4", 2.0),
        ("depressor_anguli_l", "2.11", "8.3", 2.0),
        ("depressor_anguli_r", "2.12", "8.4", 2.0),
        ("depressor_labii_l", "2.11", "8.7", 2.0),
        ("depressor_labii_r", "2.12", "8.8", 2.0),
        ("mentalis", "2.10", "8.2", 2.0),
        ("buccinator_l", "2.13", "2.4", 1.5),
        ("buccinator_r", "2.14", "2.5", 1.5),
        ("frontalis_inner_l", "11.1", "4.1", 1.5),
        ("frontalis_inner_r", "11.1", "4.2", 1.5),
        ("frontalis_outer_l", "11.2", "4.5", 1.5),
        ("frontalis_outer_r", "11.3", "4.6", 1.5),
        ("corrugator_l", "9.12", "4.1", 1.5),
        ("corrugator_r", "9.12", "4.2", 1.5),
        ("levator_palpebrae_l", "4.3", "3.1", 2.0),
        ("levator_palpebrae_r", "4.4", "3.2", 2.0),
        ("orbicularis_oris_upper", "8.3", "8.4", 2.5),
        ("orbicularis_oris_lower", "8.4", "8.3", 2.5),
        ("procerus", "9.3", "9.12", 1.0),
    ];
    let muscles: Vec<MuscleDesc> = defs
        .iter()
        .map(|&(name, head, tail, k)| {
            let (h, t) = (point(head), point(tail));
            let mut vertices = Vec::new();
            if let (Some(hv), Some(tv)) = (h, t) {
                let (a, b) = (pos[hv as usize], pos[tv as usize]);
                let ab = b - a;
                for (v, &p) in pos.iter().enumerate() {
                    let s = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
                    let d = p.distance(a + ab * s);
                    let is_end = v as u32 == hv || v as u32 == tv;
                    if d < 0.009 && s > 0.05 && !is_end && !border.contains(&(v as u32)) {
                        vertices.push(v as u32);
                    }
                }
            }
            MuscleDesc {
                name: name.into(),
                head: Some(head.into()),
                tail: Some(tail.into()),
                vertices,
                stiffness: k,
            }
        })
        .collect();

    // Eyes: a ball behind each opening, as far forward as keeps every lid vertex clear.
    let mut eyes = Vec::new();
    // The face keeps `collision_offset` off its ellipsoids; a little more keeps the lids from
    // being pushed at rest.
    let clearance = FaceParams::default().collision_offset + 0.0006;
    for contour in [&EYE_LEFT, &EYE_RIGHT] {
        let c = contour.iter().map(|&v| pos[v as usize]).sum::<Vec3>() / contour.len() as f32;
        let near: Vec<Vec3> = pos
            .iter()
            .copied()
            .filter(|p| p.distance(c) < 0.03)
            .collect();
        let mut d = EYE_RADIUS - 0.004;
        let clear = |d: f32| {
            let e = c - Vec3::Z * d;
            near.iter().all(|p| p.distance(e) >= EYE_RADIUS + clearance)
        };
        while !clear(d) && d < 0.04 {
            d += 0.0002;
        }
        eyes.push(Ellipsoid::new(
            c - Vec3::Z * d,
            Quat::IDENTITY,
            Vec3::splat(EYE_RADIUS),
        ));
    }

    // Skull and jaw: ellipsoids fitted inside the mask with a small gap.
    let lip_line = m.lip_line(0.0);
    let mouth = Vec3::new(0.0, lip_line.0, lip_line.1);
    let chin = at("2.1");
    let upper: Vec<Vec3> = (0..pos.len())
        .filter(|&v| m.lip[v] == Lip::None && pos[v].y > corner.y + 0.01)
        .map(|v| pos[v])
        .collect();
    let all: Vec<Vec3> = pos.clone();
    let cranium = fit_inside(Vec3::new(0.0, 0.005, -0.005), HEAD * 0.98, &upper, 0.003);
    let maxilla = fit_inside(
        mouth + Vec3::new(0.0, 0.012, -0.03),
        Vec3::new(0.034, 0.022, 0.04),
        &all,
        0.006,
    );
    let mandible = fit_inside(
        Vec3::new(0.0, chin.y + 0.026, chin.z - 0.04),
        Vec3::new(0.05, 0.026, 0.05),
        &all,
        0.004,
    );
    let jaw_pivot = Vec3::new(0.0, -0.012, 0.008);

    // Parts.
    let mut parts = TriMesh::default();
    for (k, e) in eyes.iter().enumerate() {
        blob(
            &mut parts,
            if k == 0 { "eye_l" } else { "eye_r" },
            e.center.into(),
            Vec3::splat(EYE_RADIUS),
            10,
            16,
            false,
        );
    }
    teeth(&mut parts, &m, "teeth_upper", 0.009, -0.002, 0.004);
    teeth(&mut parts, &m, "teeth_lower", -0.003, -0.012, 0.005);
    let mouth_c = mouth - Vec3::new(0.0, 0.0, 0.035);
    let tongue_c = mouth_c + Vec3::new(0.0, -0.011, 0.006);
    blob(
        &mut parts,
        "tongue",
        tongue_c,
        Vec3::new(0.017, 0.006, 0.022),
        8,
        14,
        false,
    );
    blob(
        &mut parts,
        "mouth",
        mouth_c,
        Vec3::new(0.03, 0.022, 0.03),
        10,
        16,
        true,
    );
    for (k, e) in eyes.iter().enumerate() {
        // Iris and pupil: a dark lens on the front of each eyeball.
        let c = Vec3::from(e.center) + Vec3::new(0.0, 0.0, EYE_RADIUS - 0.0012);
        let name = if k == 0 { "iris_l" } else { "iris_r" };
        blob(
            &mut parts,
            name,
            c,
            Vec3::new(0.0052, 0.0052, 0.0016),
            6,
            12,
            false,
        );
        // The socket around the eyeball fills the corners of the opening.
        let socket = if k == 0 { "socket_l" } else { "socket_r" };
        let sc = Vec3::from(e.center) - Vec3::new(0.0, 0.0, 0.002);
        blob(
            &mut parts,
            socket,
            sc,
            Vec3::new(0.018, 0.012, 0.0125),
            8,
            16,
            false,
        );
    }
    neck(&mut parts);
    // Ears, just behind the face's outline at the sides, from the temple to below the
    // tragus, their tops leaning back.
    for (name, v) in [("ear_l", 454usize), ("ear_r", 234)] {
        let t = pos[v];
        let side = t.x.signum();
        let c = Vec3::new(t.x + side * 0.004, t.y + 0.002, t.z - 0.014);
        let first = parts.positions.len();
        blob(
            &mut parts,
            name,
            c,
            Vec3::new(0.007, 0.03, 0.016),
            10,
            16,
            false,
        );
        let lean = Quat::from_rotation_x(-0.25) * Quat::from_rotation_y(side * 0.35);
        for p in &mut parts.positions[first..] {
            *p = c + lean * (*p - c);
        }
    }
    let limits = outline_limits(&m);
    // Hair over the crown, down over the top of the face's outline (hiding its edge), and
    // down the back; the scalp under it everywhere the face is not.
    hair(&mut parts, &limits);
    shell(
        &mut parts,
        "scalp",
        Vec3::splat(0.985),
        (16, 32),
        |phi, theta| {
            !over_face(&limits, phi, theta, 0.12)
                && theta > -0.9
                && !(phi.cos() > 0.5 && theta < -0.2)
        },
    );
    let normals_of = |t: &TriMesh| -> Vec<Vec3> {
        let mut n = vec![Vec3A::ZERO; t.positions.len()];
        let pa: Vec<Vec3A> = t.positions.iter().map(|&p| p.into()).collect();
        compute_normals(&pa, &t.triangles, &mut n);
        n.iter().map(|&v| v.into()).collect()
    };

    fs::create_dir_all("assets/face")?;
    fs::write(
        "assets/face/mask.obj",
        write_obj(
            &m.tri,
            &normals_of(&m.tri),
            "Drape generic face mask, from MediaPipe's canonical face (Apache-2.0, see \
             NOTICE.md); vertex i is MediaPipe landmark i; MPEG-4 feature points in face.ron",
        ),
    )?;
    fs::write(
        "assets/face/parts.obj",
        write_obj(
            &parts,
            &normals_of(&parts),
            "Drape face parts: eyes, teeth, tongue, mouth, hair",
        ),
    )?;
    texture(&m).save("assets/face/skin.png")?;

    let file = FaceFile {
        mask: "mask.obj".into(),
        parts: Some("parts.obj".into()),
        texture: Some("skin.png".into()),
        points,
        fixed_points: eyes
            .iter()
            .zip(["3.5", "3.6"])
            .map(|(e, id)| {
                (
                    id.to_string(),
                    round_v(Vec3::from(e.center) + Vec3::new(0.0, 0.0, EYE_RADIUS)),
                )
            })
            .collect(),
        lips,
        jaw_vertices,
        border,
        muscles,
        skull: vec![
            ellipsoid_desc("cranium", &cranium),
            ellipsoid_desc("maxilla", &maxilla),
            ellipsoid_desc("eye_l", &eyes[0]),
            ellipsoid_desc("eye_r", &eyes[1]),
        ],
        jaw: vec![ellipsoid_desc("mandible", &mandible)],
        jaw_pivot,
        jaw_axis: Vec3::X,
        parts_look: vec![
            part("eye_l", (0.92, 0.92, 0.9), false, 0.2, false),
            part("eye_r", (0.92, 0.92, 0.9), false, 0.2, false),
            part("teeth_upper", (0.9, 0.88, 0.8), false, 0.3, false),
            part("teeth_lower", (0.9, 0.88, 0.8), true, 0.3, false),
            part("tongue", (0.6, 0.2, 0.2), true, 0.4, false),
            part("mouth", (0.18, 0.04, 0.04), false, 0.9, false),
            part("hair", (0.12, 0.08, 0.05), false, 0.9, true),
            part("scalp", (0.62, 0.4, 0.3), false, 0.7, false),
            part("iris_l", (0.12, 0.07, 0.04), false, 0.2, false),
            part("iris_r", (0.12, 0.07, 0.04), false, 0.2, false),
            part("neck", (0.62, 0.4, 0.3), false, 0.6, false),
            part("socket_l", (0.32, 0.16, 0.13), false, 0.8, false),
            part("socket_r", (0.32, 0.16, 0.13), false, 0.8, false),
            part("ear_l", (0.62, 0.4, 0.3), false, 0.6, false),
            part("ear_r", (0.62, 0.4, 0.3), false, 0.6, false),
        ],
        params: FaceParams::default(),
        fitted: false,
    };
    fs::write("assets/face/face.ron", to_ron(&file)?)?;
    println!("wrote assets/face/{{mask.obj,parts.obj,skin.png,face.ron}}");

    // A speaker a little unlike the generic face (wider, longer, the jaw a touch forward),
    // so playing the sample track exercises the fitting.
    let face = load_face(&FsSource, std::path::Path::new("assets/face/face.ron"))?;
    let model = &face.model;
    let speaker = |p: Vec3| {
        let forward = 0.002 * smoothstep(-0.02, -0.08, p.y);
        Vec3::new(p.x * 1.05, p.y * 1.03 - 0.001, p.z * 1.02 + forward)
    };
    let neutral: Vec<(FpId, Vec3)> = model
        .points
        .iter()
        .map(|(id, v)| (*id, speaker(model.positions[*v as usize])))
        .collect();
    let pivot = speaker(model.jaw_pivot);
    let track = speech_track(SENTENCE, &neutral, pivot, model.jaw_axis, 60.0);
    fs::write("assets/face/hello.track.csv", write_track(&track))?;
    println!(
        "wrote assets/face/hello.track.csv: {} frames of {} points",
        track.len(),
        track.points.len()
    );

    // A FAP sample at 25 Hz: the jaw opens and closes, the lips smile, the eyes blink. Only
    // the inner lip's FAPs are sent: the outer lip takes their values.
    let frames = (0..100)
        .map(|k| {
            let t = k as f32 / 25.0;
            let mut f = vec![None; drape::face::fdp::FAP_COUNT];
            let open = (300.0 * (t * 2.0).sin().max(0.0)).round() as i32;
            // A smile: each corner 6 mm out and 2 mm up.
            let smile = (120.0 * (t * 0.8).sin().max(0.0)).round() as i32;
            let blink = if (1.6..1.8).contains(&t) || (3.2..3.4).contains(&t) {
                1024
            } else {
                0
            };
            f[2] = Some(open); // open_jaw
            f[5] = Some(smile); // stretch_l_cornerlip
            f[6] = Some(smile); // stretch_r_cornerlip
            f[11] = Some(smile); // raise_l_cornerlip
            f[12] = Some(smile); // raise_r_cornerlip
            f[18] = Some(blink); // close_t_l_eyelid
            f[19] = Some(blink); // close_t_r_eyelid
            f
        })
        .collect();
    let fap = FapFile {
        version: "2.1".into(),
        name: "smile_and_blink".into(),
        fps: 25.0,
        frames,
    };
    fs::write("assets/face/smile.fap", write_fap(&fap))?;
    println!(
        "wrote assets/face/smile.fap: {} frames at 25 Hz",
        fap.frames.len()
    );
    Ok(())
}
