#![allow(clippy::needless_range_loop)]
//! Generates the generic MPEG-4 face under `assets/face/`: the mask (OBJ with UVs), its
//! parts (eyes, teeth, tongue, mouth, hair), the face description (feature points, lips,
//! jaw, muscles, skull and jaw ellipsoids), a default skin texture, and a sample speech
//! track and FAP file so the face talks out of the box.
//!
//! `cargo run --example make_face` rewrites them; the output is deterministic.
//!
//! The mask is a grid over a head-sized ellipsoid in (azimuth, elevation), pushed along its
//! normal by smooth bumps for the nose, brows, cheeks, lips and chin. The eyes are holes in
//! the grid with their rims snapped to almond outlines; the mouth is a row of doubled
//! vertices, upper and lower lip, that coincide at rest and part when the jaw opens.

use std::f32::consts::PI;
use std::fs;

use drape::face::fdp::{FpId, FEATURE_POINTS};
use drape::face::speech::speech_track;
use drape::face::FaceParams;
use drape::geometry::{compute_normals, Ellipsoid, TriMesh};
use drape::scene::face::{
    load_face, write_fap, write_track, FaceEllipsoid, FaceFile, FapFile, MuscleDesc, PartDesc,
};
use drape::scene::obj::write_obj;
use drape::scene::to_ron;
use drape::scene::FsSource;
use glam::{Quat, Vec2, Vec3, Vec3A};

type Res<T> = Result<T, Box<dyn std::error::Error>>;

/// What the sample track says.
const SENTENCE: &str =
    "Hello! My name is Drape. I wear my clothes, I walk, and now I can talk to you.";

/// Semi-axes of the surface the mask is built on (a little outside the body's head
/// ellipsoid, so it covers the skin).
const BASE: Vec3 = Vec3::new(0.086, 0.116, 0.102);

/// Elevation of each grid row, radians (dense at the eyes and lips).
const ROWS: [f32; 21] = [
    -0.92, -0.82, -0.72, -0.64, -0.57, -0.525, -0.48, -0.435, -0.39, -0.33, -0.26, -0.19, -0.12,
    -0.05, 0.025, 0.10, 0.18, 0.28, 0.40, 0.54, 0.70,
];
/// Azimuth of each grid column on the face's left (+x); mirrored for the right.
const HALF_COLS: [f32; 12] = [
    0.07, 0.15, 0.235, 0.30, 0.375, 0.45, 0.52, 0.62, 0.76, 0.94, 1.15, 1.40,
];
const MOUTH_ROW: usize = 6;
const EYE_ROW: usize = 14;
const EYE_PHI: f32 = 0.375;
const EYE_HALF_WIDTH: f32 = 0.145;
/// Mouth corners are at this azimuth; columns inside it get doubled lips.
const MOUTH_CORNER: f32 = 0.30;

fn cols() -> Vec<f32> {
    let mut c: Vec<f32> = HALF_COLS.iter().rev().map(|p| -p).collect();
    c.push(0.0);
    c.extend(HALF_COLS);
    c
}

fn g(phi: f32, theta: f32, p0: f32, t0: f32, sp: f32, st: f32) -> f32 {
    (-((phi - p0) / sp).powi(2) - ((theta - t0) / st).powi(2)).exp()
}

fn smoothstep(a: f32, b: f32, x: f32) -> f32 {
    let t = ((x - a) / (b - a)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}

/// Outward displacement of the face features, metres.
fn relief(phi: f32, theta: f32) -> f32 {
    let both = |f: &dyn Fn(f32) -> f32| f(phi) + f(-phi);
    // Nose: a ridge from the bridge down to the tip, then back in to the upper lip.
    let ridge = if theta > -0.25 {
        0.004 + 0.017 * smoothstep(0.12, -0.25, theta)
    } else {
        0.021 * smoothstep(-0.36, -0.25, theta)
    };
    let nose = ridge * (-(phi / 0.085).powi(2)).exp();
    let wings = both(&|p| 0.008 * g(p, theta, 0.12, -0.25, 0.06, 0.05));
    let sockets = both(&|p| -0.007 * g(p, theta, EYE_PHI, 0.03, 0.17, 0.10));
    let brow =
        0.004 * (-((theta - 0.17) / 0.07).powi(2)).exp() * (1.0 - smoothstep(0.5, 0.8, phi.abs()));
    let cheeks = both(&|p| 0.005 * g(p, theta, 0.56, -0.14, 0.2, 0.14));
    let upper_lip = 0.010 * g(phi, theta, 0.0, -0.43, 0.27, 0.05);
    let lower_lip = 0.009 * g(phi, theta, 0.0, -0.535, 0.24, 0.05);
    let corners = both(&|p| -0.004 * g(p, theta, 0.34, -0.48, 0.05, 0.05));
    let chin = 0.008 * g(phi, theta, 0.0, -0.75, 0.22, 0.09);
    let philtrum = -0.0015 * g(phi, theta, 0.0, -0.37, 0.03, 0.04);
    nose + wings + sockets + brow + cheeks + upper_lip + lower_lip + corners + chin + philtrum
}

/// The mask surface at (azimuth, elevation): position and outward normal.
fn surface(phi: f32, theta: f32) -> Vec3 {
    // The jaw narrows towards the chin, and the chin sits back a little.
    let narrow = 1.0 - 0.2 * smoothstep(-0.3, -0.9, theta);
    let r = Vec3::new(
        BASE.x * narrow,
        BASE.y,
        BASE.z * (1.0 - 0.06 * smoothstep(-0.5, -0.95, theta)),
    );
    let dir = Vec3::new(
        theta.cos() * phi.sin(),
        theta.sin(),
        theta.cos() * phi.cos(),
    );
    let p = dir * r;
    let n = (p / (r * r)).normalize();
    p + n * relief(phi, theta)
}

struct Mask {
    tri: TriMesh,
    /// (row, column, lower-lip copy) of each vertex.
    site: Vec<(usize, usize, bool)>,
    /// Grid (row, col) → vertex (upper copy for doubled lips), `u32::MAX` when removed.
    grid: Vec<Vec<u32>>,
    /// Lower-lip copies of the doubled mouth vertices, by column.
    lower: Vec<(usize, u32)>,
}

fn in_eye(phi: f32, row: usize) -> bool {
    row == EYE_ROW && ((phi.abs() - EYE_PHI) / EYE_HALF_WIDTH).abs() < 0.8
}

fn mask() -> Mask {
    let cs = cols();
    let mut pos = Vec::new();
    let mut uv = Vec::new();
    let mut site = Vec::new();
    let mut grid = vec![vec![u32::MAX; cs.len()]; ROWS.len()];
    let mut lower = Vec::new();
    let uv_of = |phi: f32, theta: f32| Vec2::new(0.5 + phi / 3.0, 0.5 - (theta + 0.11) / 1.7);
    for (r, &theta0) in ROWS.iter().enumerate() {
        for (c, &phi) in cs.iter().enumerate() {
            if in_eye(phi, r) {
                continue;
            }
            let mut theta = theta0;
            // Eyelid rims: snapped onto an almond outline around the eye.
            let u = (phi.abs() - EYE_PHI) / EYE_HALF_WIDTH;
            if u.abs() < 0.8 && (r == EYE_ROW + 1 || r == EYE_ROW - 1) {
                let h = (1.0 - u * u).max(0.0).sqrt();
                theta = if r == EYE_ROW + 1 {
                    ROWS[EYE_ROW] + 0.05 * h
                } else {
                    ROWS[EYE_ROW] - 0.04 * h
                };
            }
            let p = surface(phi, theta);
            grid[r][c] = pos.len() as u32;
            pos.push(p);
            uv.push(uv_of(phi, theta));
            site.push((r, c, false));
            if r == MOUTH_ROW && phi.abs() < MOUTH_CORNER - 1e-3 {
                lower.push((c, pos.len() as u32));
                pos.push(p);
                uv.push(uv_of(phi, theta));
                site.push((r, c, true));
            }
        }
    }
    let lower_of = |c: usize| lower.iter().find(|(lc, _)| *lc == c).map(|(_, v)| *v);
    let mut tris = Vec::new();
    for r in 0..ROWS.len() - 1 {
        for c in 0..cs.len() - 1 {
            // The band just below the mouth row uses the lower-lip copies.
            let at = |rr: usize, cc: usize| -> u32 {
                if rr == MOUTH_ROW && r == MOUTH_ROW - 1 {
                    lower_of(cc).unwrap_or(grid[rr][cc])
                } else {
                    grid[rr][cc]
                }
            };
            let (a, b, cc, d) = (at(r, c), at(r, c + 1), at(r + 1, c + 1), at(r + 1, c));
            // Split each quad along the diagonal that points away from the face's middle,
            // so the two halves mirror each other.
            let left = cs[c] >= 0.0;
            let (t1, t2) = if left {
                ([a, b, cc], [a, cc, d])
            } else {
                ([a, b, d], [b, cc, d])
            };
            for t in [t1, t2] {
                if t.iter().all(|&v| v != u32::MAX) {
                    tris.push(t);
                }
            }
        }
    }
    let tri = TriMesh {
        positions: pos,
        uvs: uv,
        corner_uvs: Vec::new(),
        triangles: tris,
        groups: Vec::new(),
    };
    Mask {
        tri,
        site,
        grid,
        lower,
    }
}

/// The vertex nearest a grid place; `lower` picks the lower-lip copy on the mouth row.
fn vertex_at(m: &Mask, phi: f32, row: usize, lower: bool) -> u32 {
    let cs = cols();
    let c = cs
        .iter()
        .enumerate()
        .min_by(|a, b| (a.1 - phi).abs().total_cmp(&(b.1 - phi).abs()))
        .map_or(0, |(k, _)| k);
    if lower {
        if let Some((_, v)) = m.lower.iter().find(|(lc, _)| *lc == c) {
            return *v;
        }
    }
    m.grid[row][c]
}

fn row_of(theta: f32) -> usize {
    ROWS.iter()
        .enumerate()
        .min_by(|a, b| (a.1 - theta).abs().total_cmp(&(b.1 - theta).abs()))
        .map_or(0, |(k, _)| k)
}

/// Where each feature point sits: (azimuth, row, lower lip). Pupils are on the eyeballs.
fn fp_place(id: FpId) -> Option<(f32, usize, bool)> {
    let s = |i: u8| if i % 2 == 1 { 1.0 } else { -1.0 };
    let m = MOUTH_ROW;
    let (g, i) = (id.group, id.index);
    Some(match (g, i) {
        (2, 1) => (0.0, 0, false),
        (2, 2) => (0.0, m, false),
        (2, 3) => (0.0, m, true),
        (2, 4) | (2, 5) => (MOUTH_CORNER * if i == 4 { 1.0 } else { -1.0 }, m, false),
        (2, 6) | (2, 7) => (0.15 * if i == 6 { 1.0 } else { -1.0 }, m, false),
        (2, 8) | (2, 9) => (0.15 * if i == 8 { 1.0 } else { -1.0 }, m, true),
        (2, 10) => (0.0, row_of(-0.72), false),
        (2, 11) | (2, 12) => (0.30 * s(i), row_of(-0.72), false),
        (2, 13) | (2, 14) => (1.15 * s(i), row_of(-0.57), false),
        (3, 1) | (3, 2) => (EYE_PHI * s(i), EYE_ROW + 1, false),
        (3, 3) | (3, 4) => (EYE_PHI * s(i), EYE_ROW - 1, false),
        (3, 7) | (3, 8) => (0.52 * s(i), EYE_ROW, false),
        (3, 9) | (3, 10) => (0.45 * s(i), EYE_ROW - 1, false),
        (3, 11) | (3, 12) => (0.235 * s(i), EYE_ROW, false),
        (3, 13) | (3, 14) => (0.45 * s(i), EYE_ROW + 1, false),
        (4, 1) | (4, 2) => (0.15 * s(i), row_of(0.18), false),
        (4, 3) | (4, 4) => (EYE_PHI * s(i), row_of(0.18), false),
        (4, 5) | (4, 6) => (0.62 * s(i), row_of(0.18), false),
        (5, 1) | (5, 2) => (0.62 * s(i), row_of(-0.26), false),
        (5, 3) | (5, 4) => (0.62 * s(i), row_of(-0.12), false),
        (8, 1) => (0.0, row_of(-0.39), false),
        (8, 2) => (0.0, row_of(-0.57), false),
        (8, 3) | (8, 4) => (EYE_PHI * s(i), m, false),
        (8, 5) | (8, 6) => (0.15 * s(i), row_of(-0.39), false),
        (8, 7) | (8, 8) => (0.15 * s(i), row_of(-0.57), false),
        (8, 9) | (8, 10) => (0.07 * s(i), row_of(-0.39), false),
        (9, 1) | (9, 2) => (0.15 * s(i), row_of(-0.26), false),
        (9, 3) => (0.0, row_of(-0.26), false),
        (9, 4) | (9, 5) => (0.07 * if i == 4 { 1.0 } else { -1.0 }, row_of(-0.33), false),
        (9, 12) => (0.0, row_of(0.10), false),
        (9, 13) | (9, 14) => (0.07 * s(i), row_of(-0.05), false),
        (9, 15) => (0.0, row_of(-0.33), false),
        (10, 1) | (10, 2) => (1.40 * s(i), row_of(0.10), false),
        (10, 3) | (10, 4) => (1.40 * s(i), row_of(-0.26), false),
        (11, 1) => (0.0, ROWS.len() - 1, false),
        (11, 2) | (11, 3) => (
            0.52 * if i == 2 { 1.0 } else { -1.0 },
            ROWS.len() - 1,
            false,
        ),
        _ => return None,
    })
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

/// A curved slab of teeth following the mouth's arch, `top`..`bottom` in elevation.
fn teeth(out: &mut TriMesh, group: &str, top: f32, bottom: f32, depth: f32) {
    let base = out.positions.len() as u32;
    let start = out.triangles.len();
    let n = 11;
    for k in 0..n {
        let phi = -0.34 + 0.68 * k as f32 / (n - 1) as f32;
        for (theta, inset) in [
            (top, depth),
            (bottom, depth),
            (bottom, depth + 0.008),
            (top, depth + 0.008),
        ] {
            let s = surface(phi, theta);
            let nrm = Vec3::new(s.x, 0.0, s.z).normalize();
            // Teeth sit behind the lips, on an arch that curves back at the sides.
            let back = 0.02 * (phi / 0.34).powi(2);
            out.positions.push(s - nrm * (inset + back));
            out.uvs.push(Vec2::ZERO);
        }
    }
    for k in 0..n as u32 - 1 {
        for f in 0..4u32 {
            let a = base + k * 4 + f;
            let b = base + k * 4 + (f + 1) % 4;
            let c = base + (k + 1) * 4 + (f + 1) % 4;
            let d = base + (k + 1) * 4 + f;
            out.triangles.push([a, d, c]);
            out.triangles.push([a, c, b]);
        }
    }
    out.groups.push((
        group.into(),
        (start..out.triangles.len()).map(|t| t as u32).collect(),
    ));
}

/// Hair: a shell over the top and back of the head, clear of the face.
fn hair(out: &mut TriMesh) {
    let base = out.positions.len() as u32;
    let start = out.triangles.len();
    let (rings, segs) = (16usize, 32usize);
    let r = Vec3::new(0.094, 0.126, 0.110);
    let c = Vec3::new(0.0, 0.006, -0.01);
    let keep = |theta: f32, phi: f32| {
        let front = phi.cos();
        theta > 0.5 + 0.1 * front.max(0.0)
            || (front < -0.1 && theta > -0.7)
            || (front < 0.35 && theta > 0.2)
    };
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
            out.positions.push(c + d * r);
            out.uvs.push(Vec2::ZERO);
        }
    }
    for i in 0..rings {
        for j in 0..segs {
            let j1 = (j + 1) % segs;
            let theta = PI / 2.0 - PI * (i as f32 + 0.5) / rings as f32;
            let phi = 2.0 * PI * (j as f32 + 0.5) / segs as f32;
            if !keep(theta, phi) {
                continue;
            }
            let (a, b, cc, d) = (idx[i][j], idx[i][j1], idx[i + 1][j1], idx[i + 1][j]);
            out.triangles.push([a, cc, b]);
            out.triangles.push([a, d, cc]);
        }
    }
    let _ = base;
    out.groups.push((
        "hair".into(),
        (start..out.triangles.len()).map(|t| t as u32).collect(),
    ));
}

/// The back of the head under the hair, so no gap between hair and mask shows the inside.
fn scalp(out: &mut TriMesh) {
    let start = out.triangles.len();
    let base = out.positions.len() as u32;
    let (rings, segs) = (14usize, 28usize);
    let r = Vec3::new(0.081, 0.111, 0.097);
    for i in 0..=rings {
        let t = PI * i as f32 / rings as f32;
        for j in 0..segs {
            let a = 2.0 * PI * j as f32 / segs as f32;
            out.positions
                .push(Vec3::new(t.sin() * a.sin(), t.cos(), t.sin() * a.cos()) * r);
            out.uvs.push(Vec2::ZERO);
        }
    }
    for i in 0..rings {
        for j in 0..segs {
            // The crown, and the back of the head below it; the face covers the front.
            let t = PI * (i as f32 + 0.5) / rings as f32;
            let a = 2.0 * PI * (j as f32 + 0.5) / segs as f32;
            if !(t < 0.75 || a.cos() < 0.05) {
                continue;
            }
            let j1 = (j + 1) % segs;
            let w = segs as u32;
            let (i, j, j1) = (i as u32, j as u32, j1 as u32);
            let (a, b, c, d) = (
                base + i * w + j,
                base + i * w + j1,
                base + (i + 1) * w + j1,
                base + (i + 1) * w + j,
            );
            out.triangles.push([a, c, b]);
            out.triangles.push([a, d, c]);
        }
    }
    out.groups.push((
        "scalp".into(),
        (start..out.triangles.len()).map(|t| t as u32).collect(),
    ));
}

/// A neck under the face, reaching down into the collar (the skin's own head and neck are
/// replaced by the face in face scenes).
fn neck(out: &mut TriMesh) {
    let start = out.triangles.len();
    let base = out.positions.len() as u32;
    let (rings, segs) = (6usize, 20usize);
    for i in 0..=rings {
        let y = -0.05 - 0.17 * i as f32 / rings as f32;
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

/// The default skin texture: skin tone with darker lips, brows, lid lines and a blush.
fn texture(m: &Mask) -> image::RgbImage {
    let size = 256u32;
    let mut img = image::RgbImage::new(size, size);
    let skin = [0.66f32, 0.45, 0.35];
    let lip = [0.52f32, 0.2, 0.19];
    let brow = [0.28f32, 0.18, 0.12];
    for y in 0..size {
        for x in 0..size {
            let u = (x as f32 + 0.5) / size as f32;
            let v = (y as f32 + 0.5) / size as f32;
            let phi = (u - 0.5) * 3.0;
            let theta = (0.5 - v) * 1.7 - 0.11;
            let mut c = skin;
            let mix = |c: &mut [f32; 3], to: [f32; 3], t: f32| {
                for k in 0..3 {
                    c[k] += (to[k] - c[k]) * t.clamp(0.0, 1.0);
                }
            };
            // Blush on the cheeks.
            for side in [1.0, -1.0] {
                mix(
                    &mut c,
                    [0.84, 0.52, 0.45],
                    0.35 * g(phi, theta, 0.56 * side, -0.17, 0.16, 0.1),
                );
            }
            // Lips: the vermilion between the outer lip rows, narrowing to the corners.
            let w = 1.0 - (phi / 0.37).powi(2);
            if w > 0.0 {
                let top = ROWS[MOUTH_ROW] + 0.085 * w.sqrt();
                let bottom = ROWS[MOUTH_ROW] - 0.085 * w.sqrt();
                let t = smoothstep(top + 0.01, top - 0.01, theta)
                    * smoothstep(bottom - 0.01, bottom + 0.01, theta);
                mix(&mut c, lip, t);
            }
            // Brows: arcs above the eyes.
            for side in [1.0f32, -1.0] {
                let p = phi * side;
                let arch = 0.185 + 0.03 * (1.0 - ((p - 0.40) / 0.28).powi(2));
                let along = smoothstep(0.10, 0.16, p) * (1.0 - smoothstep(0.62, 0.70, p));
                let t = (1.0 - ((theta - arch) / 0.02).powi(2)).max(0.0) * along;
                mix(&mut c, brow, t);
                // Lash lines along the upper lid.
                let lid = ROWS[EYE_ROW]
                    + 0.05
                        * (1.0 - ((p - EYE_PHI) / EYE_HALF_WIDTH).powi(2))
                            .max(0.0)
                            .sqrt();
                let near = (1.0 - ((p - EYE_PHI) / (EYE_HALF_WIDTH * 1.05)).powi(2)).max(0.0);
                if near > 0.0 {
                    let t = (1.0 - ((theta - lid - 0.004) / 0.008).powi(2)).max(0.0);
                    mix(&mut c, [0.12, 0.08, 0.06], 0.8 * t);
                }
            }
            let to8 = |x: f32| (x.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0).round() as u8;
            img.put_pixel(x, y, image::Rgb([to8(c[0]), to8(c[1]), to8(c[2])]));
        }
    }
    let _ = m;
    img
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
    let m = mask();
    let n = m.tri.positions.len();
    println!("mask: {n} vertices, {} triangles", m.tri.triangles.len());

    // Feature points.
    let mut points = Vec::new();
    for (id, _) in FEATURE_POINTS {
        if let Some((phi, row, lower)) = fp_place(id) {
            let v = vertex_at(&m, phi, row, lower);
            if v != u32::MAX {
                points.push((id.to_string(), v));
            }
        }
    }
    let point = |id: &str| points.iter().find(|(p, _)| p == id).map(|(_, v)| *v);

    // Lips: every vertex of the lip rows within the mouth follows the nearest lip point of
    // its own lip (upper or lower).
    let upper_pts = [
        "2.2", "2.6", "2.7", "2.4", "2.5", "8.1", "8.5", "8.6", "8.9", "8.10", "8.3", "8.4",
    ];
    let lower_pts = [
        "2.3", "2.8", "2.9", "2.4", "2.5", "8.2", "8.7", "8.8", "8.3", "8.4",
    ];
    let mut lips = Vec::new();
    for (v, &(r, _c, lower_copy)) in m.site.iter().enumerate() {
        let p = m.tri.positions[v];
        let upper_row = (MOUTH_ROW..=MOUTH_ROW + 2).contains(&r) && !lower_copy;
        let lower_row = (r + 2 >= MOUTH_ROW && r < MOUTH_ROW) || lower_copy;
        let pool: &[&str] = if upper_row && !(r == MOUTH_ROW && lower_copy) {
            &upper_pts
        } else if lower_row {
            &lower_pts
        } else {
            continue;
        };
        let best = pool
            .iter()
            .filter_map(|id| point(id).map(|pv| (id, m.tri.positions[pv as usize].distance(p))))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        if let Some((id, d)) = best {
            if d < 0.012 && !points.iter().any(|(_, pv)| *pv as usize == v) {
                lips.push((v as u32, (*id).to_string()));
            }
        }
    }

    // Jaw: the lower face below the mouth, inside the jaw angles.
    let cs = cols();
    let jaw_vertices: Vec<u32> = m
        .site
        .iter()
        .enumerate()
        .filter(|(_, &(r, c, lower))| (r < MOUTH_ROW || lower) && cs[c].abs() < 1.0)
        .map(|(v, _)| v as u32)
        .collect();
    // Border: the top row and the outer columns above the jaw line.
    let border: Vec<u32> = m
        .site
        .iter()
        .enumerate()
        .filter(|(_, &(r, c, _))| r == ROWS.len() - 1 || (cs[c].abs() > 1.3 && r > MOUTH_ROW))
        .map(|(v, _)| v as u32)
        .collect();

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
    let fixed: Vec<u32> = border.clone();
    let muscles: Vec<MuscleDesc> = defs
        .iter()
        .map(|&(name, head, tail, k)| {
            let (h, t) = (point(head), point(tail));
            let (hp, tp) = (
                h.map(|v| m.tri.positions[v as usize]),
                t.map(|v| m.tri.positions[v as usize]),
            );
            let mut vertices = Vec::new();
            if let (Some(a), Some(b)) = (hp, tp) {
                let ab = b - a;
                for (v, &p) in m.tri.positions.iter().enumerate() {
                    let s = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
                    let d = p.distance(a + ab * s);
                    let is_end = Some(v as u32) == h || Some(v as u32) == t;
                    if d < 0.009 && s > 0.05 && !is_end && !fixed.contains(&(v as u32)) {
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

    // Skull and jaw: ellipsoids fitted inside the mask with a small gap.
    let upper: Vec<Vec3> = m
        .site
        .iter()
        .enumerate()
        .filter(|(_, &(r, _, lower))| r > MOUTH_ROW + 1 && !lower)
        .map(|(v, _)| m.tri.positions[v])
        .collect();
    let lower_pts_pos: Vec<Vec3> = jaw_vertices
        .iter()
        .map(|&v| m.tri.positions[v as usize])
        .collect();
    let all: Vec<Vec3> = m.tri.positions.clone();
    let cranium = fit_inside(
        Vec3::new(0.0, 0.012, -0.008),
        Vec3::new(0.08, 0.104, 0.092),
        &upper,
        0.003,
    );
    let maxilla = fit_inside(
        Vec3::new(0.0, -0.05, 0.045),
        Vec3::new(0.034, 0.02, 0.04),
        &all,
        0.006,
    );
    let eye_r = 0.0126;
    let mut eyes = Vec::new();
    for side in [1.0f32, -1.0] {
        let s = surface(EYE_PHI * side, ROWS[EYE_ROW]);
        let nrm = (s / (BASE * BASE)).normalize();
        eyes.push(Ellipsoid::new(
            s - nrm * (eye_r + 0.0006),
            Quat::IDENTITY,
            Vec3::splat(eye_r),
        ));
    }
    let mandible = fit_inside(
        Vec3::new(0.0, -0.082, 0.035),
        Vec3::new(0.05, 0.026, 0.055),
        &all,
        0.004,
    );
    let jaw_pivot = Vec3::new(0.0, -0.018, -0.012);
    let _ = &lower_pts_pos;

    // Parts.
    let mut parts = TriMesh::default();
    for (k, e) in eyes.iter().enumerate() {
        blob(
            &mut parts,
            if k == 0 { "eye_l" } else { "eye_r" },
            e.center.into(),
            Vec3::splat(eye_r),
            10,
            16,
            false,
        );
    }
    teeth(
        &mut parts,
        "teeth_upper",
        ROWS[MOUTH_ROW] + 0.05,
        ROWS[MOUTH_ROW] - 0.004,
        0.011,
    );
    teeth(
        &mut parts,
        "teeth_lower",
        ROWS[MOUTH_ROW] - 0.006,
        ROWS[MOUTH_ROW] - 0.055,
        0.013,
    );
    let mouth_c = surface(0.0, ROWS[MOUTH_ROW]) - Vec3::new(0.0, 0.0, 0.04);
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
        Vec3::new(0.024, 0.02, 0.026),
        10,
        16,
        true,
    );
    for (k, e) in eyes.iter().enumerate() {
        // Iris and pupil: a dark lens on the front of each eyeball.
        let c = Vec3::from(e.center) + Vec3::new(0.0, 0.0, eye_r - 0.0012);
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
    hair(&mut parts);
    scalp(&mut parts);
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
            "Drape generic face mask (MPEG-4 feature points in face.ron)",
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
                    round_v(Vec3::from(e.center) + Vec3::new(0.0, 0.0, eye_r)),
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

    // A FAP sample at 25 Hz: the jaw opens and closes, the lips smile, the eyes blink.
    let frames = (0..100)
        .map(|k| {
            let t = k as f32 / 25.0;
            let mut f = vec![None; drape::face::fdp::FAP_COUNT];
            let open = (300.0 * (t * 2.0).sin().max(0.0)).round() as i32;
            let smile = (200.0 * (t * 0.8).sin().max(0.0)).round() as i32;
            let blink = if (1.6..1.8).contains(&t) || (3.2..3.4).contains(&t) {
                1024
            } else {
                0
            };
            f[2] = Some(open); // open_jaw
            f[5] = Some(smile); // stretch_l_cornerlip
            f[6] = Some(smile); // stretch_r_cornerlip
            f[11] = Some(smile / 2); // raise_l_cornerlip
            f[12] = Some(smile / 2); // raise_r_cornerlip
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
