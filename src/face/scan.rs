//! Fitting the generic mask to a real speaker's head scan: landmarks first, then every mask
//! vertex onto the scan's surface, keeping the mask's topology and feature points.
//!
//! 1. One similarity (rotation, translation, uniform scale) takes the scan's stable feature
//!    points (from its landmarks) onto the mask's, so a scan in any unit, pose or place
//!    lands in face space at the mask's size.
//! 2. The mask is fitted to the landmarks' feature points as it is to a speaker's neutral
//!    face ([`FaceSim::new`] with a one-frame track): the feature points move exactly, the
//!    rest relaxes as a particle-spring system, the skull and jaw ellipsoids follow.
//! 3. Every vertex goes to the nearest point of the scan within [`REACH_M`], then the
//!    displacements are smoothed over the mask (so a vertex near a crease does not jump to
//!    the far side of it) and the vertices projected again, a few times; the last
//!    projection leaves every reached vertex on the surface.

use glam::{DVec3, Vec3, Vec3A};

use super::fdp::FpId;
use super::landmarks::{similarity, STABLE_POINTS};
use super::{FaceModel, FaceParams, FaceSim, FitReport, Track};
use crate::geometry::trimesh::closest_on_triangle;
use crate::geometry::Ellipsoid;

/// How far from the landmark-fitted mask the scan's surface is looked for, metres.
pub const REACH_M: f32 = 0.02;
/// The most (triangle, cell) entries a scan's grid may hold.
pub const MAX_GRID_ENTRIES: u64 = 1 << 25;
/// Rounds of projection and smoothing.
const ROUNDS: usize = 4;

/// A mask fitted to a scan, in face space.
#[derive(Clone, Debug)]
pub struct ScanFit {
    /// The fitted mask's vertices (the generic mask's order, triangles and UVs).
    pub positions: Vec<Vec3>,
    /// Skull and jaw ellipsoids, and the jaw pivot, carried by the landmark fit.
    pub skull: Vec<Ellipsoid>,
    pub jaw: Vec<Ellipsoid>,
    pub jaw_pivot: Vec3,
    /// The similarity that took the scan into face space: rotation, scale, translation.
    pub to_face: (glam::DQuat, f64, DVec3),
    pub report: ScanReport,
}

/// How well the fit went.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ScanReport {
    /// The landmark fit.
    pub fit: FitReport,
    /// Mask vertices that found the scan within [`REACH_M`] (the rest keep the landmark
    /// fit's place: the scan has no surface there).
    pub reached: usize,
    /// Largest and mean distance of a reached vertex from the scan's surface, metres.
    pub max_surface_m: f32,
    pub mean_surface_m: f32,
    /// Largest distance of a feature point's vertex from its landmark, metres.
    pub max_point_m: f32,
}

/// A scan in face space, indexed for nearest-point queries.
pub struct ScanIndex {
    pub positions: Vec<Vec3A>,
    pub triangles: Vec<[u32; 3]>,
    grid: Grid,
}

impl ScanIndex {
    /// The scan's vertices placed by `to_face` (rotation, scale, translation); `None` when
    /// its triangles are too large for the grid (see [`MAX_GRID_ENTRIES`]).
    pub fn new(
        scan: &[Vec3],
        triangles: &[[u32; 3]],
        to_face: (glam::DQuat, f64, DVec3),
    ) -> Option<Self> {
        let (r, s, t) = to_face;
        let positions: Vec<Vec3A> = scan
            .iter()
            .map(|p| (r * p.as_dvec3() * s + t).as_vec3().into())
            .collect();
        let triangles: Vec<[u32; 3]> = triangles
            .iter()
            .copied()
            .filter(|t| t.iter().all(|&i| (i as usize) < positions.len()))
            .collect();
        let grid = Grid::new(&positions, &triangles, 0.005)?;
        Some(Self {
            positions,
            triangles,
            grid,
        })
    }

    /// The scan's point nearest `p` within `reach`: its triangle, barycentric weights and
    /// distance.
    pub fn nearest(&self, p: Vec3A, reach: f32) -> Option<(usize, [f32; 3], f32)> {
        self.grid
            .nearest_tri(&self.positions, &self.triangles, p, reach)
    }
}

/// Triangles bucketed in a uniform grid, for nearest-point queries.
struct Grid {
    lo: Vec3A,
    cell: f32,
    dims: [usize; 3],
    start: Vec<u32>,
    tris: Vec<u32>,
}

impl Grid {
    /// `None` when the triangles would fill more than [`MAX_GRID_ENTRIES`] cells between
    /// them (a hostile scan of huge triangles; a real scan fills a few per triangle).
    fn new(pos: &[Vec3A], tris: &[[u32; 3]], cell: f32) -> Option<Self> {
        let (mut lo, mut hi) = (Vec3A::splat(f32::INFINITY), Vec3A::splat(f32::NEG_INFINITY));
        for p in pos {
            lo = lo.min(*p);
            hi = hi.max(*p);
        }
        // At most about 2^21 cells, whatever the scan's size.
        let extent = (hi - lo).max(Vec3A::splat(1e-6));
        let cell = cell.max((extent.x * extent.y * extent.z / 2e6).cbrt());
        let dims = [0, 1, 2].map(|k| ((extent[k] / cell) as usize + 1).min(1 << 10));
        let index = |p: Vec3A| {
            [0, 1, 2].map(|k| (((p[k] - lo[k]) / cell).max(0.0) as usize).min(dims[k] - 1))
        };
        let flat = |c: [usize; 3]| (c[2] * dims[1] + c[1]) * dims[0] + c[0];
        let mut entries = 0u64;
        for tri in tris {
            let [a, b, c] = tri.map(|i| pos[i as usize]);
            let (l, h) = (index(a.min(b).min(c)), index(a.max(b).max(c)));
            entries += (0..3).map(|k| (h[k] - l[k] + 1) as u64).product::<u64>();
            if entries > MAX_GRID_ENTRIES {
                return None;
            }
        }
        let mut count = vec![0u32; dims[0] * dims[1] * dims[2] + 1];
        let each = |f: &mut dyn FnMut(usize, usize)| {
            for (t, tri) in tris.iter().enumerate() {
                let [a, b, c] = tri.map(|i| pos[i as usize]);
                let (l, h) = (index(a.min(b).min(c)), index(a.max(b).max(c)));
                for z in l[2]..=h[2] {
                    for y in l[1]..=h[1] {
                        for x in l[0]..=h[0] {
                            f(flat([x, y, z]), t);
                        }
                    }
                }
            }
        };
        each(&mut |c, _| count[c + 1] += 1);
        for k in 1..count.len() {
            count[k] += count[k - 1];
        }
        let mut fill = count.clone();
        let mut list = vec![0u32; *count.last().unwrap_or(&0) as usize];
        each(&mut |c, t| {
            list[fill[c] as usize] = t as u32;
            fill[c] += 1;
        });
        Some(Self {
            lo,
            cell,
            dims,
            start: count,
            tris: list,
        })
    }

    /// The nearest point of the triangles within `reach` of `p`, and its distance.
    fn nearest(
        &self,
        pos: &[Vec3A],
        tris: &[[u32; 3]],
        p: Vec3A,
        reach: f32,
    ) -> Option<(Vec3A, f32)> {
        self.nearest_tri(pos, tris, p, reach).map(|(t, w, d)| {
            let [a, b, c] = tris[t].map(|i| pos[i as usize]);
            (a * w[0] + b * w[1] + c * w[2], d)
        })
    }

    /// The nearest triangle within `reach` of `p`: its index, the point's barycentric
    /// weights on it, and the distance.
    fn nearest_tri(
        &self,
        pos: &[Vec3A],
        tris: &[[u32; 3]],
        p: Vec3A,
        reach: f32,
    ) -> Option<(usize, [f32; 3], f32)> {
        let c = [0, 1, 2].map(|k| ((p[k] - self.lo[k]) / self.cell).floor() as i64);
        let r = (reach / self.cell).ceil() as i64;
        let mut best: Option<(usize, [f32; 3], f32)> = None;
        for z in c[2] - r..=c[2] + r {
            for y in c[1] - r..=c[1] + r {
                for x in c[0] - r..=c[0] + r {
                    let cell = [x, y, z];
                    if (0..3).any(|k| cell[k] < 0 || cell[k] >= self.dims[k] as i64) {
                        continue;
                    }
                    let f = (z as usize * self.dims[1] + y as usize) * self.dims[0] + x as usize;
                    for &t in &self.tris[self.start[f] as usize..self.start[f + 1] as usize] {
                        let [a, b, cc] = tris[t as usize].map(|i| pos[i as usize]);
                        let w = closest_on_triangle(p, a, b, cc);
                        let q = a * w[0] + b * w[1] + cc * w[2];
                        let d = q.distance(p);
                        if d <= reach && best.is_none_or(|(_, _, bd)| d < bd) {
                            best = Some((t as usize, w, d));
                        }
                    }
                }
            }
        }
        best
    }
}

/// Why a scan could not be fitted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScanFitError {
    /// The landmarks have too few stable points to place the scan (fewer than three, or
    /// all in one place).
    Landmarks,
    /// The scan's triangles would fill more than [`MAX_GRID_ENTRIES`] grid cells.
    TooLarge,
}

/// Fits `model` to a scan (`scan` vertices and `triangles`, any unit and pose; triangles
/// naming a vertex the scan lacks are left out) whose landmarks give `landmarks` (feature
/// points in the scan's space).
pub fn fit_to_scan(
    model: &FaceModel,
    params: &FaceParams,
    scan: &[Vec3],
    triangles: &[[u32; 3]],
    landmarks: &[(FpId, Vec3)],
) -> Result<ScanFit, ScanFitError> {
    let triangles: Vec<[u32; 3]> = triangles
        .iter()
        .copied()
        .filter(|t| t.iter().all(|&i| (i as usize) < scan.len()))
        .collect();
    let triangles = &triangles[..];
    // 1. The scan into face space.
    let neutral = model.neutral();
    let (mut from, mut to) = (Vec::new(), Vec::new());
    for id in STABLE_POINTS {
        if let (Some((_, a)), Some((_, b))) = (
            landmarks.iter().find(|(i, _)| i == id),
            neutral.iter().find(|(i, _)| i == id),
        ) {
            from.push(a.as_dvec3());
            to.push(b.as_dvec3());
        }
    }
    let (r, s, t) = similarity(&from, &to, true).ok_or(ScanFitError::Landmarks)?;
    let place = |p: Vec3| (r * p.as_dvec3() * s + t).as_vec3();
    let scan_pos: Vec<Vec3A> = scan.iter().map(|p| place(*p).into()).collect();
    let targets: Vec<(FpId, Vec3)> = landmarks.iter().map(|(id, p)| (*id, place(*p))).collect();

    // 2. The landmark fit.
    let track = Track {
        head: Vec::new(),
        fps: 60.0,
        points: targets.iter().map(|(id, _)| *id).collect(),
        frames: vec![targets.iter().map(|(_, p)| *p).collect()],
    };
    let sim = FaceSim::new(model, params.clone(), track);
    let mut pos: Vec<Vec3A> = sim.pos.clone();

    // 3. Onto the surface, smoothed.
    let grid = Grid::new(&scan_pos, triangles, 0.005).ok_or(ScanFitError::TooLarge)?;
    let n = pos.len();
    let mut neighbours: Vec<Vec<u32>> = vec![Vec::new(); n];
    for t in &model.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if (a as usize) < n && (b as usize) < n {
                if !neighbours[a as usize].contains(&b) {
                    neighbours[a as usize].push(b);
                }
                if !neighbours[b as usize].contains(&a) {
                    neighbours[b as usize].push(a);
                }
            }
        }
    }
    let is_point: Vec<bool> = {
        let mut v = vec![false; n];
        for (id, vert) in &model.points {
            if targets.iter().any(|(t, _)| t == id) {
                v[*vert as usize] = true;
            }
        }
        v
    };
    let mut reached = vec![false; n];
    for round in 0..ROUNDS {
        let mut delta = vec![Vec3A::ZERO; n];
        for i in 0..n {
            reached[i] = false;
            if let Some((q, _)) = grid.nearest(&scan_pos, triangles, pos[i], REACH_M) {
                delta[i] = q - pos[i];
                reached[i] = true;
            }
        }
        if round + 1 < ROUNDS {
            // Smooth the displacement field over the mask (feature points keep theirs).
            let mut smooth = delta.clone();
            for i in 0..n {
                if is_point[i] || neighbours[i].is_empty() {
                    continue;
                }
                let mean = neighbours[i]
                    .iter()
                    .map(|&j| delta[j as usize])
                    .sum::<Vec3A>()
                    / neighbours[i].len() as f32;
                smooth[i] = delta[i] * 0.5 + mean * 0.5;
            }
            delta = smooth;
        }
        for i in 0..n {
            pos[i] += delta[i];
        }
    }

    // The report.
    let mut report = ScanReport {
        fit: sim.fit,
        ..Default::default()
    };
    let mut sum = 0.0f64;
    for (i, p) in pos.iter().enumerate() {
        if !reached[i] {
            continue;
        }
        let d = grid
            .nearest(&scan_pos, triangles, *p, REACH_M)
            .map_or(REACH_M, |(_, d)| d);
        report.reached += 1;
        report.max_surface_m = report.max_surface_m.max(d);
        sum += f64::from(d);
    }
    report.mean_surface_m = (sum / report.reached.max(1) as f64) as f32;
    for (id, target) in &targets {
        if let Some(v) = model.vertex_of(*id) {
            let d = Vec3::from(pos[v as usize]).distance(*target);
            report.max_point_m = report.max_point_m.max(d);
        }
    }
    Ok(ScanFit {
        positions: pos.iter().map(|p| Vec3::from(*p)).collect(),
        skull: sim.skull.clone(),
        jaw: sim.jaw_rest.clone(),
        jaw_pivot: sim.jaw_pivot,
        to_face: (r, s, t),
        report,
    })
}
