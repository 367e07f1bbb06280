//! The face as a particle-spring system driven by feature points, after section 4 of the
//! paper. Set-up (once per speaker): influence weights, fitting of the generic mask to the
//! speaker's neutral face. Per 60 Hz frame: (1) move particles by the feature points'
//! displacements, (2) infer the jaw rotation and carry the jaw, (3) an Euler pass over edge
//! and muscle springs, (4) project particles out of the skull and jaw ellipsoids. Steps (3)
//! and (4) and the repair of blown-up vertices run on the particle core the body meshes
//! use ([`crate::particles`]).

use glam::{Mat3, Quat, Vec3, Vec3A};

use super::fdp::{self, FpId};
use super::model::{limits, FaceModel, FaceParams};
use crate::geometry::{compute_normals, Ellipsoid, EllipsoidFrame};
use crate::particles::{self, unique_edges, DistanceMode};

/// Most strain-limiting passes over the mask a frame. While the face speaks, edges between
/// tracked points the track pulls apart keep every pass busy; the first pass looks at every
/// edge, the later ones only around what moved. Over the sample track's speech, three give
/// a 99th-percentile stretch of 1.094, four 1.0925, six 1.091.
const STRAIN_PASSES: u32 = 4;

/// Passes of [`particles::share_strain`] after the strain passes, where they left a limit
/// unmet, over the edges the strain passes mended.
const SHARE_PASSES: u32 = 2;

/// 3D feature-point positions over time (face space, metres).
#[derive(Clone, Debug, PartialEq)]
pub struct Track {
    /// Frames per second.
    pub fps: f32,
    /// The points, in the order of each frame's positions.
    pub points: Vec<FpId>,
    /// Per frame, one position per point.
    pub frames: Vec<Vec<Vec3>>,
    /// Per frame, the head's turn on its joint (MPEG-4's head FAPs 48–50), or empty when
    /// the track does not turn the head.
    pub head: Vec<glam::Quat>,
}

impl Track {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether it has no frames.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Position of point `id` in `frame`.
    pub fn position(&self, frame: usize, id: FpId) -> Option<Vec3> {
        let k = self.points.iter().position(|p| *p == id)?;
        self.frames.get(frame).and_then(|f| f.get(k)).copied()
    }
}

/// What fitting the generic face to a speaker did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FitReport {
    /// Interpolation steps taken.
    pub steps: u32,
    /// Relaxation iterations over all steps.
    pub iterations: u32,
    /// Fastest particle speed at the end (m/s): the residual of the relaxation.
    pub residual: f32,
    /// Largest distance between a fitted feature point and the speaker's (metres).
    pub max_point_error: f32,
    /// Whether every step relaxed below the tolerance.
    pub converged: bool,
}

/// The edges at each of `n` vertices, in compressed rows: (row starts, edge indices).
fn edges_at_vertices(n: usize, edges: &[[u32; 2]]) -> (Vec<u32>, Vec<u32>) {
    let mut start = vec![0u32; n + 1];
    for &[a, b] in edges {
        start[a as usize + 1] += 1;
        start[b as usize + 1] += 1;
    }
    for v in 0..n {
        start[v + 1] += start[v];
    }
    let mut fill = start.clone();
    let mut list = vec![0u32; 2 * edges.len()];
    for (k, &[a, b]) in edges.iter().enumerate() {
        for v in [a, b] {
            list[fill[v as usize] as usize] = k as u32;
            fill[v as usize] += 1;
        }
    }
    (start, list)
}

/// Gauss-Seidel sweeps of the harmonic influence weights at most (set-up only).
const HARMONIC_SWEEPS: usize = 2000;
/// Over-relaxation of those sweeps.
const HARMONIC_RELAX: f32 = 1.8;
/// Influences smaller than this are dropped.
const MIN_SHARE: f32 = 0.01;

/// Replaces the free (not `known`) rows of `share` (`k` columns per vertex) by the
/// harmonic interpolation of the known rows: each free row the mean of its neighbours'.
fn harmonic(neighbours: &[Vec<u32>], known: &[bool], share: &mut [f32], k: usize) {
    let mut row = vec![0.0f32; k];
    for _ in 0..HARMONIC_SWEEPS {
        let mut change = 0.0f32;
        for (v, nbrs) in neighbours.iter().enumerate() {
            if known[v] || nbrs.is_empty() {
                continue;
            }
            row.iter_mut().for_each(|w| *w = 0.0);
            for &o in nbrs {
                let o = o as usize;
                for (w, &s) in row.iter_mut().zip(&share[o * k..(o + 1) * k]) {
                    *w += s;
                }
            }
            let count = nbrs.len() as f32;
            for (s, &w) in share[v * k..(v + 1) * k].iter_mut().zip(&row) {
                let next = *s + HARMONIC_RELAX * (w / count - *s);
                change = change.max((next - *s).abs());
                *s = next;
            }
        }
        if change < 1e-5 {
            break;
        }
    }
}

/// Free vertices up to which [`biharmonic`] solves densely.
const MAX_DENSE: usize = 1200;

/// Replaces the free (not `known`) rows of `share` (`k` columns per vertex) by the
/// biharmonic interpolation of the known rows over the mesh (`neighbours`): the values that
/// minimise the squared uniform Laplacian summed over every vertex. Solved densely by
/// Cholesky; leaves `share` as it is when there are more than [`MAX_DENSE`] free vertices
/// or the system is singular (a free region touching no known vertex).
fn biharmonic(neighbours: &[Vec<u32>], known: &[bool], share: &mut [f32], k: usize) -> bool {
    let n = neighbours.len();
    let free: Vec<usize> = (0..n).filter(|&v| !known[v]).collect();
    let m = free.len();
    if m == 0 || m > MAX_DENSE || k == 0 {
        return m == 0;
    }
    let mut slot = vec![usize::MAX; n];
    for (i, &v) in free.iter().enumerate() {
        slot[v] = i;
    }
    // Row j of the combinatorial Laplacian: deg(j) at j, -1 at each neighbour.
    let row = |j: usize| {
        std::iter::once((j, neighbours[j].len() as f64))
            .chain(neighbours[j].iter().map(|&u| (u as usize, -1.0)))
    };
    let mut a = vec![0.0f64; m * m];
    let mut b = vec![0.0f64; m * k];
    for (i, &v) in free.iter().enumerate() {
        // (L L)_{v, ·} = Σ_j L_{v j} L_{j ·}; L is symmetric.
        for (j, lvj) in row(v) {
            for (u, lju) in row(j) {
                let c = lvj * lju;
                if slot[u] != usize::MAX {
                    a[i * m + slot[u]] += c;
                } else {
                    for (bb, &s) in b[i * k..(i + 1) * k]
                        .iter_mut()
                        .zip(&share[u * k..(u + 1) * k])
                    {
                        *bb -= c * f64::from(s);
                    }
                }
            }
        }
    }
    // Cholesky: a = r rᵀ, r lower, in place.
    for j in 0..m {
        let mut d = a[j * m + j];
        for p in 0..j {
            d -= a[j * m + p] * a[j * m + p];
        }
        if d <= 1e-12 {
            return false;
        }
        let d = d.sqrt();
        a[j * m + j] = d;
        for i in j + 1..m {
            let mut x = a[i * m + j];
            for p in 0..j {
                x -= a[i * m + p] * a[j * m + p];
            }
            a[i * m + j] = x / d;
        }
    }
    let mut y = vec![0.0f64; m];
    for c in 0..k {
        for i in 0..m {
            let mut x = b[i * k + c];
            for p in 0..i {
                x -= a[i * m + p] * y[p];
            }
            y[i] = x / a[i * m + i];
        }
        for i in (0..m).rev() {
            let mut x = y[i];
            for p in i + 1..m {
                x -= a[p * m + i] * y[p];
            }
            y[i] = x / a[i * m + i];
        }
        for (i, &v) in free.iter().enumerate() {
            share[v * k + c] = y[i] as f32;
        }
    }
    true
}

/// Projects one vertex out of the ellipsoids `frames` inflated by `offset` metres.
#[inline]
fn project_vertex(frames: &[EllipsoidFrame], offset: f32, p: &mut Vec3A, v: &mut Vec3A) {
    // Where ellipsoids overlap (a lid between eyeball and cranium), leaving one can enter
    // another: passes repeat, but only for a vertex the last pass moved.
    for _ in 0..3 {
        let mut moved = false;
        for e in frames {
            // Cheap reject against the inflated bounding sphere.
            let r = e.max_radius + offset;
            if (*p - e.center).length_squared() >= r * r {
                continue;
            }
            moved |= particles::project_particle(e, offset, DistanceMode::Fast, p, v);
        }
        if !moved {
            break;
        }
    }
}

/// Least-squares axis-aligned scaling and translation `p ↦ m p + t` taking `from` onto `to`.
/// Depth is scaled by the mean of the width and height scales: the tracked points lie
/// nearly in one plane, so a depth scale fitted to them would be ill-conditioned.
fn fit_affine(from: &[Vec3], to: &[Vec3]) -> (Mat3, Vec3) {
    if from.len() < 3 {
        return (Mat3::IDENTITY, Vec3::ZERO);
    }
    let n = from.len() as f32;
    let cf = from.iter().copied().sum::<Vec3>() / n;
    let ct = to.iter().copied().sum::<Vec3>() / n;
    let mut num = Vec3::ZERO;
    let mut den = Vec3::ZERO;
    for (f, t) in from.iter().zip(to) {
        let f = *f - cf;
        let t = *t - ct;
        num += f * t;
        den += f * f;
    }
    let axis = |k: usize| {
        if den[k] > 1e-10 {
            (num[k] / den[k]).clamp(0.5, 2.0)
        } else {
            1.0
        }
    };
    let (sx, sy) = (axis(0), axis(1));
    let m = Mat3::from_diagonal(Vec3::new(sx, sy, (sx * sy).sqrt()));
    (m, ct - m * cf)
}

/// The simulated face.
#[derive(Clone, Debug)]
pub struct FaceSim {
    /// Parameters.
    pub params: FaceParams,
    /// The individual face at rest (after fitting), face space.
    pub rest: Vec<Vec3A>,
    /// Current positions.
    pub pos: Vec<Vec3A>,
    /// Velocities.
    pub vel: Vec<Vec3A>,
    force: Vec<Vec3A>,
    /// Scratch for [`particles::share_strain`].
    strain_weight: Vec<f32>,
    /// The mesh edges at each vertex (CSR: `edge_start[v]..edge_start[v + 1]` of
    /// `vertex_edges`), for strain-limiting passes over only what the last pass moved.
    edge_start: Vec<u32>,
    vertex_edges: Vec<u32>,
    /// Scratch of the strain limit: vertices the current pass moved and those the last one
    /// did, each once; the edges a pass has mended and the vertices any pass moved this
    /// frame (`touched`, which the projection after the limit looks at alone).
    moved_now: Vec<u32>,
    moved_last: Vec<u32>,
    /// Per vertex / edge, the pass that last listed it (`strain_stamp` counts passes).
    vertex_stamp: Vec<u32>,
    edge_stamp: Vec<u32>,
    strain_stamp: u32,
    touched: Vec<u32>,
    is_touched: Vec<bool>,
    /// Scratch: the edges handed to [`particles::share_strain`] (indices, ends, rest
    /// lengths), each once a frame (`edge_shared`).
    share_index: Vec<u32>,
    edge_shared: Vec<bool>,
    share_edges: Vec<[u32; 2]>,
    share_rest: Vec<f32>,
    /// 1 / mass; zero for pinned particles (border and feature points).
    pub inv_mass: Vec<f32>,
    /// Springs: the mesh's edges first, then the muscles'.
    pub springs: Vec<[u32; 2]>,
    /// Rest length per spring, metres.
    pub spring_rest: Vec<f32>,
    /// Stiffness per spring, N/m.
    pub spring_k: Vec<f32>,
    /// Damping per spring on its ends' whole relative velocity, N·s/m: `params.damping` for
    /// edges, the same ratio to stiffness for muscles.
    pub spring_c: Vec<f32>,
    /// The springs with at least one moving end (copies, in the order above), the only
    /// ones whose forces matter: springs between two pinned particles (the nose's, the
    /// lips') are left out of the per-frame pass.
    force_springs: Vec<[u32; 2]>,
    force_rest: Vec<f32>,
    force_k: Vec<f32>,
    force_c: Vec<f32>,
    /// Number of edge springs (the rest are muscle springs).
    pub edge_springs: usize,
    /// Triangles.
    pub triangles: Vec<[u32; 3]>,
    /// Texture coordinates.
    pub uvs: Vec<glam::Vec2>,
    /// Vertex normals, as of the last [`FaceSim::refresh_normals`] (or set-up / restore).
    pub normals: Vec<Vec3A>,
    /// Feature points with a mask vertex.
    pub points: Vec<(FpId, u32)>,
    /// Per vertex: start of its influences in `infl_point` / `infl_weight` (CSR).
    infl_start: Vec<u32>,
    /// Index into the track's points.
    infl_point: Vec<u32>,
    infl_weight: Vec<f32>,
    /// Per track point: the vertex it pins, if the point has one.
    track_vertex: Vec<u32>,
    /// Vertices step 1 moves (influenced or pinned by a driven point).
    moved: Vec<bool>,
    /// Scratch: this frame's displacement of each track point.
    /// Per vertex: where the feature points put it this frame (its rest place moved by the
    /// weighted displacements); a spring of [`FaceParams::hold`] pulls it there.
    target: Vec<Vec3A>,
    /// Per track point: its displacement from the neutral first frame, this frame.
    offsets: Vec<Vec3A>,
    /// Per vertex: placed each frame where its influences put it (pinned lip vertices).
    placed: Vec<bool>,
    /// Per vertex, the total weight of the feature points that move it (1 for lips and
    /// pinned points); the jaw carries the rest of a jaw vertex.
    infl_total: Vec<f32>,
    /// Vertices the jaw carries.
    jaw_vertex: Vec<bool>,
    /// Skull ellipsoids (fitted), fixed.
    pub skull: Vec<Ellipsoid>,
    /// Jaw ellipsoids at rest (fitted).
    pub jaw_rest: Vec<Ellipsoid>,
    /// Jaw ellipsoids posed for the current frame.
    pub jaw: Vec<Ellipsoid>,
    frames: Vec<EllipsoidFrame>,
    /// Jaw pivot (fitted).
    pub jaw_pivot: Vec3,
    /// Jaw axis.
    pub jaw_axis: Vec3,
    /// Current jaw rotation, radians (positive opens).
    pub jaw_angle: f32,
    /// The eyeballs' radius, metres (from the face's proportions), for gaze.
    pub eye_radius: f32,
    /// The driving track (may be empty).
    pub track: Track,
    /// Track frame shown.
    pub frame: usize,
    /// What fitting did.
    pub fit: FitReport,
    /// The mask's interior edges and their angles at the fitted neutral (frame 0), for
    /// measuring folds.
    pub folds: super::fold::Folds,
}

impl FaceSim {
    /// Sets the face up for `track`: fits the generic model to the speaker's neutral face
    /// (the track's first frame), binds every vertex to the feature points near it, and
    /// puts the face at frame 0. Points of the track the model does not define are ignored.
    pub fn new(model: &FaceModel, params: FaceParams, track: Track) -> Self {
        let n = model.positions.len();
        let edges = unique_edges(&model.triangles);
        let generic: Vec<Vec3A> = model.positions.iter().map(|&p| p.into()).collect();

        // Speaker targets for every feature point: the track's neutral positions where it has
        // them, the generic ones carried by a best-fit affine map elsewhere.
        let tracked: Vec<(usize, Vec3)> = model
            .points
            .iter()
            .enumerate()
            .filter_map(|(k, (id, _))| track.position(0, *id).map(|p| (k, p)))
            .collect();
        let from: Vec<Vec3> = tracked
            .iter()
            .map(|&(k, _)| model.positions[model.points[k].1 as usize])
            .collect();
        let to: Vec<Vec3> = tracked.iter().map(|&(_, p)| p).collect();
        let (m, t) = fit_affine(&from, &to);
        let targets: Vec<Vec3> = model
            .points
            .iter()
            .enumerate()
            .map(|(k, (_, v))| {
                tracked
                    .iter()
                    .find(|(j, _)| *j == k)
                    .map_or(m * model.positions[*v as usize] + t, |(_, p)| *p)
            })
            .collect();
        let scale = Vec3::new(m.x_axis.length(), m.y_axis.length(), m.z_axis.length());
        let carry = |e: &Ellipsoid| {
            Ellipsoid::new(
                m * Vec3::from(e.center) + t,
                e.rotation,
                Vec3::from(e.radii) * scale,
            )
        };
        let skull: Vec<Ellipsoid> = model.skull.iter().map(carry).collect();
        let jaw_rest: Vec<Ellipsoid> = model.jaw.iter().map(carry).collect();
        let jaw_pivot = m * model.jaw_pivot + t;

        let mut pinned = vec![false; n];
        for &b in &model.border {
            pinned[b as usize] = true;
        }
        for (_, v) in &model.points {
            pinned[*v as usize] = true;
        }
        let inv_mass: Vec<f32> = pinned
            .iter()
            .map(|&p| if p { 0.0 } else { 1.0 / params.particle_mass })
            .collect();

        let mut sim = Self {
            rest: generic.clone(),
            pos: generic.clone(),
            vel: vec![Vec3A::ZERO; n],
            force: vec![Vec3A::ZERO; n],
            strain_weight: vec![0.0; n],
            edge_start: Vec::new(),
            vertex_edges: Vec::new(),
            moved_now: Vec::with_capacity(n),
            moved_last: Vec::with_capacity(n),
            vertex_stamp: vec![0; n],
            edge_stamp: vec![0; edges.len()],
            strain_stamp: 0,
            touched: Vec::with_capacity(n),
            is_touched: vec![false; n],
            share_index: Vec::with_capacity(edges.len()),
            edge_shared: vec![false; edges.len()],
            share_edges: Vec::with_capacity(edges.len()),
            share_rest: Vec::with_capacity(edges.len()),
            inv_mass,
            springs: edges.clone(),
            spring_rest: vec![0.0; edges.len()],
            spring_k: vec![params.stiffness; edges.len()],
            spring_c: vec![params.damping; edges.len()],
            edge_springs: edges.len(),
            force_springs: Vec::new(),
            force_rest: Vec::new(),
            force_k: Vec::new(),
            force_c: Vec::new(),
            triangles: model.triangles.clone(),
            uvs: model.uvs.clone(),
            normals: vec![Vec3A::Z; n],
            points: model.points.clone(),
            infl_start: Vec::new(),
            infl_point: Vec::new(),
            infl_weight: Vec::new(),
            track_vertex: Vec::new(),
            moved: vec![false; n],
            target: generic.clone(),
            offsets: Vec::new(),
            placed: vec![false; n],
            infl_total: vec![0.0; n],
            jaw_vertex: vec![false; n],
            frames: Vec::with_capacity(skull.len() + jaw_rest.len()),
            skull,
            jaw: jaw_rest.clone(),
            jaw_rest,
            jaw_pivot,
            jaw_axis: model.jaw_axis.normalize_or(Vec3::X),
            jaw_angle: 0.0,
            eye_radius: model.fapu().eyeball_radius(),
            frame: 0,
            fit: FitReport::default(),
            folds: Default::default(),
            params,
            track,
        };
        (sim.edge_start, sim.vertex_edges) = edges_at_vertices(n, &edges);
        sim.fit_to(&generic, &model.points, &targets, m, t);
        // Fitting held every feature point; animation pins only the points the track
        // drives (and the border). The others move with the mesh like any vertex, so a lip
        // or chin point the track does not carry cannot hold its neighbours back.
        let w = 1.0 / sim.params.particle_mass;
        for (id, v) in &model.points {
            let border = model.border.contains(v);
            if !border && !sim.track.points.contains(id) {
                sim.inv_mass[*v as usize] = w;
            }
        }
        sim.bind(model);
        // Mass grows with the stiffness a particle carries (`particle_mass` is for six edge
        // springs), so a muscle end with many springs is no stiffer per kilogram than the
        // rest and stays inside the explicit-Euler bound at one substep.
        let mut k_sum = vec![0.0f32; n];
        for (s, &[a, b]) in sim.springs.iter().enumerate() {
            k_sum[a as usize] += sim.spring_k[s];
            k_sum[b as usize] += sim.spring_k[s];
        }
        for k in &mut k_sum {
            *k += sim.params.hold;
        }
        let typical = 6.0 * sim.params.stiffness.max(1e-6);
        for (w, k) in sim.inv_mass.iter_mut().zip(&k_sum) {
            if *w > 0.0 {
                *w = 1.0 / (sim.params.particle_mass * (k / typical).max(1.0));
            }
        }
        sim.compact_springs();
        sim.pose_jaw();
        sim.goto(0);
        sim.folds = super::fold::Folds::new(&sim.pos, &sim.triangles);
        sim
    }

    /// The eyeballs' turns now (left, right), from the pupils' motion in the track since its
    /// first frame (no turn for a pupil the track does not carry).
    pub fn eye_turns(&self) -> [glam::Quat; 2] {
        super::fdp::PUPILS.map(|id| {
            match (
                self.track.position(self.frame, id),
                self.track.position(0, id),
            ) {
                (Some(now), Some(rest)) => super::fdp::eye_turn(now - rest, self.eye_radius),
                _ => glam::Quat::IDENTITY,
            }
        })
    }

    /// How far the mask is folded from its fitted neutral now.
    pub fn fold(&self) -> super::fold::Fold {
        self.folds.measure(&self.pos, &self.triangles)
    }

    /// Fitting: interpolates the feature points from the generic face to the speaker's in
    /// `fit_steps` steps and relaxes the mesh as a particle-spring system after each, with
    /// spring rest lengths from the generic mesh carried by the same interpolated affine
    /// map, until no particle moves faster than `fit_tolerance`.
    fn fit_to(
        &mut self,
        generic: &[Vec3A],
        points: &[(FpId, u32)],
        targets: &[Vec3],
        m: Mat3,
        t: Vec3,
    ) {
        // Bounded whatever the parameters say (files are checked against the same limits
        // when read): at most `FIT_ITERATION_BUDGET` relaxation iterations in all.
        let steps = self.params.fit_steps.clamp(1, limits::MAX_FIT_STEPS);
        let max_iterations = self
            .params
            .fit_max_iterations
            .min(limits::MAX_FIT_ITERATIONS)
            .min(limits::FIT_ITERATION_BUDGET / steps);
        // The largest stable explicit step for the stiffest particle (Gershgorin bound on
        // the spring modes), with margin: fitting wants equilibrium, not dynamics.
        let mut k_sum = vec![0.0f32; self.pos.len()];
        for (s, &[a, b]) in self.springs.iter().enumerate() {
            k_sum[a as usize] += self.spring_k[s];
            k_sum[b as usize] += self.spring_k[s];
        }
        let k_max = k_sum.iter().copied().fold(1e-6, f32::max);
        let h = (0.8 / (4.0 * k_max / self.params.particle_mass).sqrt()).min(0.01);
        let mut report = FitReport {
            converged: true,
            ..Default::default()
        };
        // Fitting relaxes the springs alone: nothing holds a vertex to a track yet.
        let hold = std::mem::replace(&mut self.params.hold, 0.0);
        for s in 1..=steps {
            let a = s as f32 / steps as f32;
            let ms = Mat3::IDENTITY * (1.0 - a) + m * a;
            let ts = t * a;
            for (k, &[i, j]) in self.springs.iter().enumerate().take(self.edge_springs) {
                let d = generic[i as usize] - generic[j as usize];
                self.spring_rest[k] = (ms * Vec3::from(d)).length();
            }
            self.compact_springs();
            // Free particles start from the affine guess; pinned ones go to their targets.
            for (i, g) in generic.iter().enumerate() {
                if s == 1 || self.inv_mass[i] == 0.0 {
                    self.pos[i] = (ms * Vec3::from(*g) + ts).into();
                }
            }
            for ((_, v), target) in points.iter().zip(targets) {
                let g = Vec3::from(generic[*v as usize]);
                self.pos[*v as usize] = g.lerp(*target, a).into();
            }
            let mut residual = f32::INFINITY;
            let mut it = 0;
            while it < max_iterations {
                it += 1;
                self.spring_forces();
                residual = 0.0;
                for i in 0..self.pos.len() {
                    let w = self.inv_mass[i];
                    if w == 0.0 {
                        continue;
                    }
                    // Damped, so the relaxation settles instead of ringing.
                    let v = (self.vel[i] + self.force[i] * w * h) * 0.93;
                    self.vel[i] = v;
                    self.pos[i] += v * h;
                    residual = residual.max(v.length());
                }
                if residual < self.params.fit_tolerance && it > 2 {
                    break;
                }
            }
            report.iterations += it;
            report.residual = residual;
            report.converged &= residual <= self.params.fit_tolerance;
        }
        report.steps = steps;
        report.max_point_error = points
            .iter()
            .zip(targets)
            .map(|((_, v), p)| Vec3::from(self.pos[*v as usize]).distance(*p))
            .fold(0.0, f32::max);
        self.fit = report;
        self.params.hold = hold;
        // The fitted face is the individual's rest shape.
        self.rest.clone_from(&self.pos);
        for (k, &[i, j]) in self.springs.iter().enumerate().take(self.edge_springs) {
            self.spring_rest[k] = self.rest[i as usize].distance(self.rest[j as usize]);
        }
        self.vel.iter_mut().for_each(|v| *v = Vec3A::ZERO);
    }

    /// Influence weights, lips, jaw binding and muscle springs, for the current track.
    #[allow(clippy::needless_range_loop)]
    fn bind(&mut self, model: &FaceModel) {
        let n = self.rest.len();
        let radius = self.params.influence_radius;
        // Track point → the vertex it pins.
        self.track_vertex = self
            .track
            .points
            .iter()
            .map(|id| model.vertex_of(*id).unwrap_or(u32::MAX))
            .collect();
        let driven: Vec<(u32, Vec3A)> = self
            .track_vertex
            .iter()
            .enumerate()
            .filter(|(_, v)| **v != u32::MAX)
            .map(|(k, v)| (k as u32, self.rest[*v as usize]))
            .collect();
        // What each listed lip or eyelid vertex follows (`fdp::follow_group`).
        let group_of: Vec<Option<FpId>> = {
            let mut g = vec![None; n];
            for (v, id) in &model.lips {
                if let Some(slot) = g.get_mut(*v as usize) {
                    *slot = Some(*id);
                }
            }
            g
        };
        // Per vertex, per track point: how much of that point's displacement it takes.
        let k_count = self.track.points.len();
        let mut share = vec![0.0f32; n * k_count];
        // Known vertices: the driven points, the pinned (border, undriven pinned points), the
        // lips, and everything farther than the influence radius from every driven point.
        let mut known = vec![false; n];
        for v in 0..n {
            if self.inv_mass[v] == 0.0 {
                known[v] = true;
                continue;
            }
            if driven
                .iter()
                .all(|(_, p)| self.rest[v].distance(*p) >= radius)
            {
                known[v] = true;
                continue;
            }
            let Some(id) = group_of[v] else { continue };
            // Lips follow the driven points of their own lip and the corners, blended by
            // inverse squared distance (Shepard): exactly at a point, smoothly between
            // points, and never pulled by the other lip, so the lips part cleanly; an
            // eyelid's edge follows its lid, held at the eye's corners. They are placed
            // there every frame, pinned like the points themselves: springs pulling the
            // lips' tiny corner triangles different ways would fold them.
            let (groups, holding) = fdp::follow_group(id).unwrap_or((&[], &[]));
            let moving: Vec<FpId> = if groups.is_empty() {
                vec![id]
            } else {
                groups.iter().flat_map(|g| g.iter().copied()).collect()
            };
            let row = &mut share[v * k_count..(v + 1) * k_count];
            let mut total = 0.0;
            for &p in moving.iter().chain(holding) {
                let Some(at) = model.vertex_of(p) else {
                    continue;
                };
                let d = self.rest[v].distance(self.rest[at as usize]).max(1e-3);
                let w = 1.0 / (d * d);
                match self.track.points.iter().position(|q| *q == p) {
                    Some(k) if self.track_vertex[k] != u32::MAX => {
                        row[k] += w;
                        total += w;
                    }
                    // A holding point the track leaves alone holds its share still.
                    _ if holding.contains(&p) => total += w,
                    _ => {}
                }
            }
            let driven_share: f32 = row.iter().sum();
            if driven_share > 0.0 {
                row.iter_mut().for_each(|w| *w /= total);
                known[v] = true;
                self.placed[v] = true;
                self.inv_mass[v] = 0.0;
            }
        }
        for (k, &v) in self.track_vertex.iter().enumerate() {
            if v != u32::MAX {
                share[v as usize * k_count + k] = 1.0;
            }
        }
        // Every other vertex takes the biharmonic blend of the known ones (the smoothest
        // interpolation over the mesh, smooth across the known vertices too, so the skin
        // bends gently away from a lip's corner or an eyelid instead of creasing at it),
        // solved densely where the mask is small enough; otherwise the harmonic blend (each
        // vertex the mean of its neighbours), by over-relaxed Gauss-Seidel sweeps.
        let neighbours: Vec<Vec<u32>> = (0..n)
            .map(|v| {
                let (a, b) = (self.edge_start[v] as usize, self.edge_start[v + 1] as usize);
                self.vertex_edges[a..b]
                    .iter()
                    .map(|&e| {
                        let [p, q] = self.springs[e as usize];
                        if p as usize == v {
                            q
                        } else {
                            p
                        }
                    })
                    .collect()
            })
            .collect();
        if !biharmonic(&neighbours, &known, &mut share, k_count) {
            harmonic(&neighbours, &known, &mut share, k_count);
        }
        self.infl_start.clear();
        self.infl_point.clear();
        self.infl_weight.clear();
        for v in 0..n {
            self.infl_start.push(self.infl_point.len() as u32);
            if self.inv_mass[v] == 0.0 && !self.placed[v] {
                continue;
            }
            let mut total = 0.0;
            for (k, &s) in share[v * k_count..(v + 1) * k_count].iter().enumerate() {
                if s.abs() > MIN_SHARE {
                    self.infl_point.push(k as u32);
                    self.infl_weight.push(s);
                    total += s;
                }
            }
            self.infl_total[v] = total.clamp(0.0, 1.0);
            self.moved[v] = self.infl_point.len() > self.infl_start[v] as usize;
        }
        self.infl_start.push(self.infl_point.len() as u32);
        for &k in &self.track_vertex {
            if k != u32::MAX {
                self.moved[k as usize] = true;
                self.infl_total[k as usize] = 1.0;
            }
        }
        for &v in &model.jaw_vertices {
            self.jaw_vertex[v as usize] = true;
        }
        // Muscles: springs from head and tail to each vertex they move, sharing the muscle's
        // stiffness by where the vertex lies between them.
        let scale = self.params.muscle_scale;
        // Muscle springs share the edge springs' damping ratio, as a body mesh's bend springs
        // do: with damping on the whole relative velocity, a muscle end carrying dozens of
        // springs would otherwise be damped past the forward-Euler bound `h < 2/γ`, while
        // its mass (scaled with the stiffness it carries) keeps its spring modes in bounds.
        let ratio = if self.params.stiffness > 0.0 {
            self.params.damping / self.params.stiffness
        } else {
            0.0
        };
        for mu in &model.muscles {
            let head = mu.head.and_then(|id| model.vertex_of(id));
            let tail = mu.tail.and_then(|id| model.vertex_of(id));
            let (hp, tp) = (
                head.map(|h| self.rest[h as usize]),
                tail.map(|t| self.rest[t as usize]),
            );
            for &v in &mu.vertices {
                let p = self.rest[v as usize];
                let s = match (hp, tp) {
                    (Some(a), Some(b)) => {
                        let ab = b - a;
                        ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0)
                    }
                    (None, Some(_)) => 1.0,
                    _ => 0.0,
                };
                for (end, share) in [(head, 1.0 - s), (tail, s)] {
                    if let Some(e) = end {
                        // Only an end that moves with the track or the skull pulls: one the
                        // track leaves free would be a hub dragged about by dozens of
                        // springs, folding the skin around it.
                        if e != v && share > 0.0 && self.inv_mass[e as usize] == 0.0 {
                            self.springs.push([e, v]);
                            self.spring_rest.push(self.rest[e as usize].distance(p));
                            let k = mu.stiffness * scale * share;
                            self.spring_k.push(k);
                            self.spring_c.push(k * ratio);
                        }
                    }
                }
            }
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.pos.len()
    }

    /// Whether the face has no particles.
    pub fn is_empty(&self) -> bool {
        self.pos.is_empty()
    }

    /// Edge and muscle spring forces into `force`, by the core the body meshes use: Hooke
    /// along the axis plus damping of the whole relative velocity.
    /// Rebuilds the `force_*` copies from the springs and the current pins.
    fn compact_springs(&mut self) {
        self.force_springs.clear();
        self.force_rest.clear();
        self.force_k.clear();
        self.force_c.clear();
        for (k, &[a, b]) in self.springs.iter().enumerate() {
            if self.inv_mass[a as usize] > 0.0 || self.inv_mass[b as usize] > 0.0 {
                self.force_springs.push([a, b]);
                self.force_rest.push(self.spring_rest[k]);
                self.force_k.push(self.spring_k[k]);
                self.force_c.push(self.spring_c[k]);
            }
        }
    }

    fn spring_forces(&mut self) {
        self.force.fill(Vec3A::ZERO);
        particles::accumulate_springs(
            &self.force_springs,
            &self.force_rest,
            &self.force_k,
            &self.force_c,
            &self.pos,
            &self.vel,
            &mut self.force,
        );
        // The hold is damped like the edge springs (the same ratio of damping to stiffness):
        // undamped, forward Euler would pump energy into it.
        let hold = self.params.hold;
        if hold > 0.0 {
            let c = if self.params.stiffness > 0.0 {
                hold * self.params.damping / self.params.stiffness
            } else {
                0.0
            };
            for (((f, &p), &t), &v) in self
                .force
                .iter_mut()
                .zip(&self.pos)
                .zip(&self.target)
                .zip(&self.vel)
            {
                *f += (t - p) * hold - v * c;
            }
        }
    }

    /// The jaw angle the track's points give for `frame`: the rotation about the jaw pivot
    /// that turns the vector from below the nose to the chin, as it was at start-up, into
    /// the current one (the paper's angular difference, exact for a rigid jaw about its
    /// pivot).
    pub fn jaw_angle_at(&self, frame: usize) -> f32 {
        let (Some(n0), Some(c0), Some(nt), Some(ct)) = (
            self.track.position(0, fdp::JAW_TOP),
            self.track.position(0, fdp::JAW_CHIN),
            self.track.position(frame, fdp::JAW_TOP),
            self.track.position(frame, fdp::JAW_CHIN),
        ) else {
            return 0.0;
        };
        let axis = self.jaw_axis;
        // Signed angle of a vector about the axis, in the plane normal to it.
        let (u, w) = axis.any_orthonormal_pair();
        let angle = |v: Vec3| v.dot(w).atan2(v.dot(u));
        let want = angle(ct - nt);
        let rotated =
            |a: f32| Quat::from_axis_angle(axis, a) * (c0 - self.jaw_pivot) + self.jaw_pivot - nt;
        let wrap = |x: f32| {
            (x + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI
        };
        let mut a = wrap(want - angle(c0 - n0));
        // Newton on the residual angle; converges in a few steps.
        for _ in 0..8 {
            let r = wrap(angle(rotated(a)) - want);
            if r.abs() < 1e-7 {
                break;
            }
            let e = 1e-4;
            let slope = wrap(angle(rotated(a + e)) - angle(rotated(a))) / e;
            if slope.abs() < 1e-6 {
                break;
            }
            a -= r / slope;
        }
        a
    }

    fn pose_jaw(&mut self) {
        let q = Quat::from_axis_angle(self.jaw_axis, self.jaw_angle);
        for (j, r) in self.jaw.iter_mut().zip(&self.jaw_rest) {
            let c = q * (Vec3::from(r.center) - self.jaw_pivot) + self.jaw_pivot;
            *j = Ellipsoid::new(c, q * r.rotation, r.radii.into());
        }
        self.frames.clear();
        self.frames
            .extend(self.skull.iter().chain(&self.jaw).map(EllipsoidFrame::from));
    }

    /// Puts the face at track frame `frame` at rest (no velocities), as the set-up does.
    pub fn goto(&mut self, frame: usize) {
        self.frame = 0;
        self.jaw_angle = 0.0;
        self.pos.clone_from(&self.rest);
        self.target.clone_from(&self.rest);
        self.vel.iter_mut().for_each(|v| *v = Vec3A::ZERO);
        self.pose_jaw();
        for _ in 0..frame.min(self.track.len().saturating_sub(1)) {
            self.step();
        }
        compute_normals(&self.pos, &self.triangles, &mut self.normals);
    }

    /// Resets non-finite or blown-up vertices (farther than
    /// [`particles::MAX_DRIFT_M`] from their rest place, or faster than
    /// [`particles::MAX_SPEED_M_S`]: the core's [`particles::needs_repair`]) to where the
    /// feature points put them, at rest, as the body meshes are repaired; returns how many.
    /// That place is the vertex's `target`: the fitted rest shape moved by the weighted
    /// feature-point displacements of the current frame, the geometric part of step (1).
    pub fn repair_nonfinite(&mut self) -> u32 {
        let mut bad = 0;
        for v in 0..self.pos.len() {
            if !particles::needs_repair(self.pos[v], self.vel[v], self.rest[v]) {
                continue;
            }
            self.pos[v] = self.target[v];
            self.vel[v] = Vec3A::ZERO;
            bad += 1;
        }
        bad
    }

    /// One 60 Hz frame: the paper's four steps. Advances to the next track frame (holding
    /// the last one at the end). Allocates nothing.
    pub fn step(&mut self) {
        let prev = self.frame;
        let next = (prev + 1).min(self.track.len().saturating_sub(1));
        self.frame = next;
        // (1) Feature points: pinned points go exactly where the track puts them relative to
        // the neutral frame; influenced vertices move by the weighted displacements.
        if next != prev {
            self.offsets.clear();
            self.offsets.extend(
                self.track.frames[next]
                    .iter()
                    .zip(&self.track.frames[0])
                    .map(|(a, b)| Vec3A::from(*a - *b)),
            );
            for v in 0..self.pos.len() {
                let (a, b) = (self.infl_start[v] as usize, self.infl_start[v + 1] as usize);
                if a == b {
                    continue;
                }
                let mut d = Vec3A::ZERO;
                for (&j, &w) in self.infl_point[a..b].iter().zip(&self.infl_weight[a..b]) {
                    d += self.offsets[j as usize] * w;
                }
                let t = self.rest[v] + d;
                if self.placed[v] {
                    self.pos[v] = t;
                } else {
                    self.pos[v] += t - self.target[v];
                }
                self.target[v] = t;
            }
            for (j, &v) in self.track_vertex.iter().enumerate() {
                if v != u32::MAX {
                    self.pos[v as usize] = self.rest[v as usize] + self.offsets[j];
                }
            }
        }
        // (2) The jaw: rotate its ellipsoids, and carry the jaw vertices step 1 left alone.
        let angle = if next != prev {
            self.jaw_angle_at(next)
        } else {
            self.jaw_angle
        };
        let turned = angle != self.jaw_angle;
        let turn = Quat::from_axis_angle(self.jaw_axis, angle - self.jaw_angle);
        self.jaw_angle = angle;
        if turned {
            self.pose_jaw();
            let pivot = Vec3A::from(self.jaw_pivot);
            for v in 0..self.pos.len() {
                // The jaw carries what the feature points do not: all of an unbound jaw vertex,
                // the remainder of a partly bound one.
                let share = 1.0 - self.infl_total[v];
                if self.jaw_vertex[v] && share > 0.0 && self.inv_mass[v] > 0.0 {
                    let p = self.pos[v];
                    let carried = pivot + Vec3A::from(turn * Vec3::from(p - pivot));
                    self.pos[v] = p + (carried - p) * share;
                }
            }
        }
        // (3) Springs for every edge and muscle, integrated (forward Euler by default).
        let substeps = self.params.substeps.max(1);
        let h = 1.0 / (self.track.fps.max(1.0) * substeps as f32);
        let drag = self.params.drag;
        let integrator = self.params.integrator;
        for _ in 0..substeps {
            self.spring_forces();
            for ((p, v), (&f, &w)) in self
                .pos
                .iter_mut()
                .zip(&mut self.vel)
                .zip(self.force.iter().zip(&self.inv_mass))
            {
                if w == 0.0 {
                    continue;
                }
                let a = f * w - *v * drag;
                particles::integrate(integrator, p, v, a, h);
            }
        }
        // (4) No vertex stays inside the skull or the jaw; then the strain limit, and the
        // projection again if it moved anything.
        self.project();
        if self.limit_strain() {
            self.project_touched();
        }
    }

    /// Gauss-Seidel passes of the core's strain limit over the mask's edges, until none is
    /// more than 3% over `max_stretch` or [`STRAIN_PASSES`] have run. The first pass looks
    /// at every edge; each later one only at the edges of the vertices the pass before
    /// moved, the only edges whose length it changed. Lists the vertices it moved in
    /// `touched` and returns whether there are any.
    fn limit_strain(&mut self) -> bool {
        for &v in &self.touched {
            self.is_touched[v as usize] = false;
        }
        self.touched.clear();
        let Some(max) = self.params.max_stretch else {
            return false;
        };
        self.moved_now.clear();
        for &k in &self.share_index {
            self.edge_shared[k as usize] = false;
        }
        self.share_index.clear();
        self.share_edges.clear();
        self.share_rest.clear();
        let stamp = self.next_strain_stamp();
        let mut busy = false;
        // The first pass is over every edge and mends few while the face is still: a tight
        // loop, its bookkeeping after it for the edges it mended.
        for (k, (&[a, b], &rest)) in self.springs[..self.edge_springs]
            .iter()
            .zip(&self.spring_rest)
            .enumerate()
        {
            let over2 = particles::mend_spring(
                &mut self.pos,
                &mut self.vel,
                &self.inv_mass,
                (a as usize, b as usize),
                rest * max,
            );
            if over2 > 0.0 {
                self.share_index.push(k as u32);
                busy |= over2 > particles::STRAIN_BUSY2;
            }
        }
        for m in 0..self.share_index.len() {
            let k = self.share_index[m] as usize;
            self.edge_shared[k] = true;
            self.note_mended(k, stamp);
        }
        for _ in 1..STRAIN_PASSES {
            if !busy {
                break;
            }
            busy = false;
            std::mem::swap(&mut self.moved_now, &mut self.moved_last);
            self.moved_now.clear();
            let stamp = self.next_strain_stamp();
            for m in 0..self.moved_last.len() {
                let v = self.moved_last[m] as usize;
                let (from, to) = (self.edge_start[v] as usize, self.edge_start[v + 1] as usize);
                for e in from..to {
                    let k = self.vertex_edges[e] as usize;
                    if self.edge_stamp[k] != stamp {
                        self.edge_stamp[k] = stamp;
                        busy |= self.mend_edge(k, max, stamp);
                    }
                }
            }
        }
        if busy {
            // What the passes could not meet is a vertex between tracked points pulled
            // apart by more than the limit allows: share it (the forces are spent by now)
            // among the edges the passes mended, the ones at their limit.
            for &k in &self.share_index {
                self.share_edges.push(self.springs[k as usize]);
                self.share_rest.push(self.spring_rest[k as usize]);
            }
            particles::share_strain(
                (&mut self.pos, &self.inv_mass),
                (&self.share_edges, &self.share_rest),
                max,
                (&mut self.force, &mut self.strain_weight),
                SHARE_PASSES,
            );
        }
        !self.touched.is_empty()
    }

    /// A fresh pass number for the strain limit's stamps (clearing them when it wraps).
    fn next_strain_stamp(&mut self) -> u32 {
        self.strain_stamp = self.strain_stamp.wrapping_add(1);
        if self.strain_stamp == 0 {
            self.vertex_stamp.fill(0);
            self.edge_stamp.fill(0);
            self.strain_stamp = 1;
        }
        self.strain_stamp
    }

    /// Mends edge `k` if it is over `max` times its rest length, listing its ends as moved
    /// in pass `stamp`; returns whether it was far enough over to call for another pass.
    #[inline]
    fn mend_edge(&mut self, k: usize, max: f32, stamp: u32) -> bool {
        let [a, b] = self.springs[k];
        let rest = self.spring_rest[k];
        let over2 = particles::mend_spring(
            &mut self.pos,
            &mut self.vel,
            &self.inv_mass,
            (a as usize, b as usize),
            rest * max,
        );
        if over2 <= 0.0 {
            return false;
        }
        if !self.edge_shared[k] {
            // First time mended this frame: it takes part in the sharing.
            self.edge_shared[k] = true;
            self.share_index.push(k as u32);
        }
        self.note_mended(k, stamp);
        over2 > particles::STRAIN_BUSY2
    }

    /// Lists the ends of mended edge `k` as moved in pass `stamp` and this frame.
    #[inline]
    fn note_mended(&mut self, k: usize, stamp: u32) {
        let [a, b] = self.springs[k];
        self.edge_stamp[k] = stamp;
        for v in [a, b] {
            let i = v as usize;
            if self.vertex_stamp[i] != stamp {
                self.vertex_stamp[i] = stamp;
                self.moved_now.push(v);
            }
            if !self.is_touched[i] {
                self.is_touched[i] = true;
                self.touched.push(v);
            }
        }
    }

    /// Recomputes `normals` from the current positions. Drawing needs them; the simulation
    /// does not, so [`FaceSim::step`] leaves them to whoever draws.
    pub fn refresh_normals(&mut self) {
        compute_normals(&self.pos, &self.triangles, &mut self.normals);
    }

    /// Step (4): projects every vertex out of the skull and jaw ellipsoids, inflated by
    /// `collision_offset`, by the core's radial projection, removing inward velocity.
    fn project(&mut self) {
        let offset = self.params.collision_offset;
        for (p, v) in self.pos.iter_mut().zip(&mut self.vel) {
            project_vertex(&self.frames, offset, p, v);
        }
    }

    /// [`FaceSim::project`] for the vertices the strain limit moved, the only ones it can
    /// have put back inside.
    fn project_touched(&mut self) {
        let offset = self.params.collision_offset;
        for &i in &self.touched {
            let i = i as usize;
            project_vertex(&self.frames, offset, &mut self.pos[i], &mut self.vel[i]);
        }
    }

    /// Deepest penetration (metres) of any vertex into a skull or jaw ellipsoid.
    pub fn max_penetration(&self) -> f32 {
        let mut worst = 0.0f32;
        for p in &self.pos {
            for e in &self.frames {
                worst = worst.max(-crate::geometry::ellipsoid::local_fast_distance(
                    e.to_local(*p),
                    e.radii,
                ));
            }
        }
        worst
    }

    /// Puts the face in a saved state: track frame, positions and velocities (as a frame
    /// cache stores them). The jaw follows from the track.
    pub fn restore(&mut self, frame: usize, pos: &[Vec3], vel: &[Vec3]) {
        self.frame = frame.min(self.track.len().saturating_sub(1));
        for (d, s) in self.pos.iter_mut().zip(pos) {
            *d = (*s).into();
        }
        for (d, s) in self.vel.iter_mut().zip(vel) {
            *d = (*s).into();
        }
        self.jaw_angle = self.jaw_angle_at(self.frame);
        self.pose_jaw();
        // Where the feature points put each vertex in that frame, as step (1) left it.
        let frame = self.frame;
        for v in 0..self.pos.len() {
            let (a, b) = (self.infl_start[v] as usize, self.infl_start[v + 1] as usize);
            let mut d = Vec3A::ZERO;
            if let (Some(now), Some(first)) =
                (self.track.frames.get(frame), self.track.frames.first())
            {
                for (&j, &w) in self.infl_point[a..b].iter().zip(&self.infl_weight[a..b]) {
                    if let (Some(x), Some(y)) = (now.get(j as usize), first.get(j as usize)) {
                        d += Vec3A::from(*x - *y) * w;
                    }
                }
            }
            self.target[v] = self.rest[v] + d;
        }
        compute_normals(&self.pos, &self.triangles, &mut self.normals);
    }

    /// Current position of feature point `id`, if it has a vertex.
    pub fn point(&self, id: FpId) -> Option<Vec3> {
        self.points
            .iter()
            .find(|(p, _)| *p == id)
            .map(|(_, v)| self.pos[*v as usize].into())
    }

    /// Rotation that carries the lower teeth and tongue with the jaw.
    pub fn jaw_transform(&self) -> glam::Affine3A {
        let q = Quat::from_axis_angle(self.jaw_axis, self.jaw_angle);
        let p = Vec3A::from(self.jaw_pivot);
        glam::Affine3A::from_translation(p.into())
            * glam::Affine3A::from_quat(q)
            * glam::Affine3A::from_translation((-p).into())
    }
}
