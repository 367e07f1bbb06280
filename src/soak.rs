//! Long unattended runs of a scene, simulation only (`drape soak`): steps a [`World`] for
//! many frames and reports, per mesh and per window of frames, how far the simulation
//! strayed: spring stretch, penetration, non-finite resets, kinetic energy and time.
//!
//! Gathering the statistics allocates nothing per frame: every histogram and the window
//! report are sized once, in [`SoakStats::new`].

use std::time::Instant;

use serde::ser::Serializer;
use serde::Serialize;

use crate::geometry::ellipsoid::local_fast_distance;
use crate::geometry::EllipsoidFrame;
use crate::sim::step;
use crate::sim::{ParticleMesh, World};

/// Lowest stretch ratio the histogram resolves; smaller ratios count in the first bin.
const HIST_LO: f64 = 0.5;
/// Histogram bins per unit of stretch ratio.
const BINS_PER_UNIT: f64 = 2000.0;
/// Width of one histogram bin (stretch ratio).
pub const HIST_BIN: f64 = 1.0 / BINS_PER_UNIT;
/// Regular bins from [`HIST_LO`] up to a ratio of 3.0; one overflow bin follows.
const HIST_BINS: usize = 5000;
/// Percentile reported as `p99_stretch`.
const PERCENTILE: f64 = 0.99;

/// Name under which the face appears among the meshes.
pub const FACE_NAME: &str = "face";

/// What to run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SoakOptions {
    /// Frames to simulate (at the scene's fixed step).
    pub frames: u64,
    /// Frames per window report; 0 means a single window for the whole run.
    pub window: u64,
}

impl Default for SoakOptions {
    /// One minute of simulation (3600 frames at 60 Hz) in windows of ten seconds.
    fn default() -> Self {
        Self {
            frames: 3600,
            window: 600,
        }
    }
}

/// Statistics of one mesh over some frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct MeshSoak {
    /// Largest structural spring length / rest length over every frame.
    pub max_stretch: f64,
    /// 99th percentile of the structural spring stretch over all springs and all frames:
    /// the upper edge of the histogram bin (width [`HIST_BIN`]) that holds it, never more
    /// than `max_stretch` (the exact maximum when it falls past the histogram's 3.0).
    pub p99_stretch: f64,
    /// Largest depth (metres) of a dynamic particle inside its parent ellipsoid (fast
    /// distance, as `FrameStats::max_penetration_m` measures it). For the face: inside any
    /// skull or jaw ellipsoid, dynamic (not pinned) vertices only, in face space.
    pub max_penetration_m: f64,
    /// Largest depth (metres) of a garment particle behind the surface of a layer beneath
    /// it (the skin or an inner garment), beyond the depth it was modelled at, as
    /// `FrameStats::max_layer_penetration_m` measures it. Zero for a mesh with nothing
    /// beneath it.
    pub max_layer_penetration_m: f64,
    /// Non-finite or blown-up particles reset, summed over the frames (the face's too).
    pub nonfinite: u64,
    /// Largest total kinetic energy ½·m·v² of the dynamic particles in any frame, joules.
    /// The face's velocities are relative to the head (face space).
    pub max_kinetic_j: f64,
    /// Mean wall time of this mesh's simulation per frame, milliseconds (the Timing
    /// panel's per-mesh figure; for the face its four steps).
    pub ms_per_frame: f64,
    /// The face only (0 for body meshes): the largest change of dihedral angle across an
    /// interior edge of the mask from its fitted neutral in any frame, degrees.
    pub max_fold_deg: f64,
    /// The face only: the most triangles turned more than 60° from neutral in one frame.
    pub max_turned: u64,
}

/// Writes per-mesh results (in scene order) as a JSON object keyed by mesh name, in that
/// order, without relying on serde_json's `preserve_order`.
fn serialize_meshes<S: Serializer>(
    meshes: &[(String, MeshSoak)],
    serializer: S,
) -> Result<S::Ok, S::Error> {
    serializer.collect_map(meshes.iter().map(|(n, m)| (n, m)))
}

/// The entry named `name` in a per-mesh list.
pub fn find_mesh<'a>(meshes: &'a [(String, MeshSoak)], name: &str) -> Option<&'a MeshSoak> {
    meshes.iter().find(|(n, _)| n == name).map(|(_, m)| m)
}

/// The whole run. `serde_json::to_string` gives
/// `{"scene":…,"frames":…,"ms_per_frame":…,"simulations":…,"meshes":{"NAME":{…MeshSoak…},…}}`.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SoakReport {
    /// Scene name (as the caller gave it).
    pub scene: String,
    /// Frames simulated.
    pub frames: u64,
    /// Mean wall time of a whole `World::step`, milliseconds.
    pub ms_per_frame: f64,
    /// Simulations stepped: 1 for one character, a crowd's every distinct start. Each
    /// mesh's statistics are the worst over all of them (its stretch histogram holds the
    /// springs of every copy).
    pub simulations: usize,
    /// Per mesh, in scene order, then the face.
    #[serde(serialize_with = "serialize_meshes")]
    pub meshes: Vec<(String, MeshSoak)>,
}

impl SoakReport {
    /// The statistics of mesh `name` (`"face"` for the face).
    pub fn mesh(&self, name: &str) -> Option<&MeshSoak> {
        find_mesh(&self.meshes, name)
    }
}

/// One window of frames.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct WindowReport {
    /// First frame of the window (`World::frame` numbering: 1 is the first simulated).
    pub first_frame: u64,
    /// Last frame of the window, inclusive.
    pub last_frame: u64,
    /// Mean wall time of a whole `World::step` in the window, milliseconds.
    pub ms_per_frame: f64,
    /// Per mesh, in scene order, then the face.
    #[serde(serialize_with = "serialize_meshes")]
    pub meshes: Vec<(String, MeshSoak)>,
}

impl WindowReport {
    /// The statistics of mesh `name` (`"face"` for the face).
    pub fn mesh(&self, name: &str) -> Option<&MeshSoak> {
        find_mesh(&self.meshes, name)
    }
}

/// Counts of stretch ratios: [`HIST_BINS`] bins of [`HIST_BIN`] from 0.5, then overflow.
#[derive(Clone, Debug)]
struct Histogram {
    counts: Vec<u64>,
    total: u64,
}

impl Histogram {
    fn new() -> Self {
        Self {
            counts: vec![0; HIST_BINS + 1],
            total: 0,
        }
    }

    /// Counts `ratio` in its bin (the total is kept by [`Histogram::added`]).
    #[inline]
    fn add(&mut self, ratio: f32) {
        // Ratios below 0.5 (and NaN) land in bin 0, ratios from 3.0 on in the overflow bin.
        // A cast to i32 is one instruction; clamping the integer keeps the index in range.
        let x = (ratio - HIST_LO as f32) * BINS_PER_UNIT as f32;
        let bin = (x as i32).clamp(0, HIST_BINS as i32) as usize;
        if let Some(c) = self.counts.get_mut(bin) {
            *c += 1;
        }
    }

    /// Adds `n` to the total after `n` calls of [`Histogram::add`].
    #[inline]
    fn added(&mut self, n: u64) {
        self.total += n;
    }

    fn merge(&mut self, other: &Histogram) {
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += b;
        }
        self.total += other.total;
    }

    fn clear(&mut self) {
        self.counts.fill(0);
        self.total = 0;
    }

    /// The bin's upper edge at the percentile, capped at `max` (exact in the overflow).
    fn percentile(&self, q: f64, max: f64) -> f64 {
        if self.total == 0 {
            return 0.0;
        }
        let rank = ((q * self.total as f64).ceil() as u64).clamp(1, self.total);
        let mut seen = 0u64;
        for (k, &c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                if k == HIST_BINS {
                    return max;
                }
                // Divided last, so an edge such as 1.2105 prints as written.
                let edge = (HIST_LO * BINS_PER_UNIT + (k + 1) as f64) / BINS_PER_UNIT;
                return edge.min(max);
            }
        }
        max
    }
}

/// Running maxima and sums of one mesh over some frames.
#[derive(Clone, Debug)]
struct Acc {
    hist: Histogram,
    max_stretch: f64,
    max_penetration_m: f64,
    max_layer_penetration_m: f64,
    nonfinite: u64,
    max_kinetic_j: f64,
    ms_sum: f64,
    max_fold_deg: f64,
    max_turned: u64,
}

impl Acc {
    fn new() -> Self {
        Self {
            hist: Histogram::new(),
            max_stretch: 0.0,
            max_penetration_m: 0.0,
            max_layer_penetration_m: 0.0,
            nonfinite: 0,
            max_kinetic_j: 0.0,
            ms_sum: 0.0,
            max_fold_deg: 0.0,
            max_turned: 0,
        }
    }

    fn merge(&mut self, w: &Acc) {
        self.hist.merge(&w.hist);
        self.max_stretch = self.max_stretch.max(w.max_stretch);
        self.max_penetration_m = self.max_penetration_m.max(w.max_penetration_m);
        self.max_layer_penetration_m = self.max_layer_penetration_m.max(w.max_layer_penetration_m);
        self.nonfinite += w.nonfinite;
        self.max_kinetic_j = self.max_kinetic_j.max(w.max_kinetic_j);
        self.ms_sum += w.ms_sum;
        self.max_fold_deg = self.max_fold_deg.max(w.max_fold_deg);
        self.max_turned = self.max_turned.max(w.max_turned);
    }

    fn clear(&mut self) {
        self.hist.clear();
        self.max_stretch = 0.0;
        self.max_penetration_m = 0.0;
        self.max_layer_penetration_m = 0.0;
        self.nonfinite = 0;
        self.max_kinetic_j = 0.0;
        self.ms_sum = 0.0;
        self.max_fold_deg = 0.0;
        self.max_turned = 0;
    }

    fn report(&self, frames: u64) -> MeshSoak {
        MeshSoak {
            max_stretch: self.max_stretch,
            p99_stretch: self.hist.percentile(PERCENTILE, self.max_stretch),
            max_penetration_m: self.max_penetration_m,
            max_layer_penetration_m: self.max_layer_penetration_m,
            nonfinite: self.nonfinite,
            max_kinetic_j: self.max_kinetic_j,
            ms_per_frame: if frames > 0 {
                self.ms_sum / frames as f64
            } else {
                0.0
            },
            max_fold_deg: self.max_fold_deg,
            max_turned: self.max_turned,
        }
    }
}

/// The statistics of a soak, fed one frame at a time. Created once for a world (it keeps
/// one slot per mesh, plus the face if the world has one); [`SoakStats::record`] allocates
/// nothing. [`soak`] is the usual driver; use this directly to interleave other work
/// between frames.
#[derive(Clone, Debug)]
pub struct SoakStats {
    window: u64,
    /// Slots of body meshes (the face's, if any, follows them).
    mesh_slots: usize,
    has_face: bool,
    /// Per slot (meshes, then the face): the current window.
    win: Vec<Acc>,
    /// Per slot: every closed window.
    total: Vec<Acc>,
    win_frames: u64,
    win_first: u64,
    win_ms: f64,
    frames: u64,
    ms_sum: f64,
    report: WindowReport,
    face_frames: Vec<EllipsoidFrame>,
    /// Per slot: reciprocal rest length of each structural (for the face: edge) spring.
    inv_rest: Vec<Vec<f32>>,
    /// See [`SoakReport::simulations`].
    simulations: usize,
}

impl SoakStats {
    /// Slots for every mesh of `world` and its face; windows of `window` frames (0: one
    /// window for the whole run).
    pub fn new(world: &World, window: u64) -> Self {
        let mut names: Vec<String> = world.meshes.iter().map(|m| m.name.clone()).collect();
        let mut face_frames = Vec::new();
        if let Some(f) = &world.face {
            names.push(FACE_NAME.to_string());
            face_frames.reserve_exact(f.sim.skull.len() + f.sim.jaw.len());
        }
        let mut inv_rest: Vec<Vec<f32>> = world
            .meshes
            .iter()
            .map(|m| {
                reciprocal_rest(
                    &m.spring_rest,
                    &m.springs,
                    &m.inv_mass,
                    m.structural_springs,
                )
            })
            .collect();
        if let Some(f) = &world.face {
            inv_rest.push(reciprocal_rest(
                &f.sim.spring_rest,
                &f.sim.springs,
                &f.sim.inv_mass,
                f.sim.edge_springs,
            ));
        }
        let slots = names.len();
        Self {
            window,
            mesh_slots: world.meshes.len(),
            has_face: world.face.is_some(),
            win: (0..slots).map(|_| Acc::new()).collect(),
            total: (0..slots).map(|_| Acc::new()).collect(),
            win_frames: 0,
            win_first: world.frame + 1,
            win_ms: 0.0,
            frames: 0,
            ms_sum: 0.0,
            report: WindowReport {
                meshes: names
                    .into_iter()
                    .map(|n| (n, MeshSoak::default()))
                    .collect(),
                ..Default::default()
            },
            face_frames,
            inv_rest,
            simulations: 1 + world.crowd.len(),
        }
    }

    /// Frames recorded so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Takes the statistics of the frame `world` just stepped (`step_ms`: the wall time of
    /// that `World::step`), and calls `on_window` when the frame closes a window.
    pub fn record(
        &mut self,
        world: &World,
        step_ms: f64,
        on_window: &mut impl FnMut(&WindowReport),
    ) {
        // A crowd's simulations are copies of the same meshes: each slot takes the worst of
        // every copy, and its springs' stretch from all of them.
        for sim in std::iter::once(world).chain(&world.crowd) {
            for (k, mesh) in sim.meshes.iter().enumerate().take(self.mesh_slots) {
                let Some(acc) = self.win.get_mut(k) else {
                    break;
                };
                let inv = self.inv_rest.get(k).map_or(&[][..], Vec::as_slice);
                mesh_frame(acc, mesh, inv, &sim.frames);
                for b in sim.backstops.iter().filter(|b| b.outer as usize == k) {
                    if let Some(inner) = sim.meshes.get(b.inner as usize) {
                        acc.max_layer_penetration_m = acc
                            .max_layer_penetration_m
                            .max(f64::from(b.depth(mesh, inner, &sim.frames)));
                    }
                }
                acc.nonfinite += sim.mesh_nonfinite.get(k).copied().unwrap_or(0) as u64;
                acc.ms_sum += sim.mesh_ms.get(k).copied().unwrap_or(0.0);
            }
        }
        if self.has_face {
            if let (Some(f), Some(acc)) = (&world.face, self.win.last_mut()) {
                self.face_frames.clear();
                self.face_frames.extend(
                    f.sim
                        .skull
                        .iter()
                        .chain(&f.sim.jaw)
                        .map(EllipsoidFrame::from),
                );
                let inv = self.inv_rest.last().map_or(&[][..], Vec::as_slice);
                face_frame(acc, &f.sim, inv, &self.face_frames, world.face_nonfinite);
                acc.ms_sum += f.ms;
            }
        }
        self.frames += 1;
        self.ms_sum += step_ms;
        self.win_frames += 1;
        self.win_ms += step_ms;
        if self.window > 0 && self.win_frames >= self.window {
            self.close_window(world.frame, on_window);
        }
    }

    /// Closes a partial last window (if any frames are pending) and returns the whole run.
    pub fn finish(mut self, scene: &str, on_window: &mut impl FnMut(&WindowReport)) -> SoakReport {
        if self.win_frames > 0 {
            let last = self.win_first + self.win_frames - 1;
            self.close_window(last, on_window);
        }
        let frames = self.frames;
        SoakReport {
            scene: scene.to_string(),
            frames,
            simulations: self.simulations,
            ms_per_frame: if frames > 0 {
                self.ms_sum / frames as f64
            } else {
                0.0
            },
            meshes: self
                .report
                .meshes
                .iter()
                .zip(&self.total)
                .map(|((n, _), acc)| (n.clone(), acc.report(frames)))
                .collect(),
        }
    }

    fn close_window(&mut self, last_frame: u64, on_window: &mut impl FnMut(&WindowReport)) {
        let n = self.win_frames;
        self.report.first_frame = self.win_first;
        self.report.last_frame = last_frame;
        self.report.ms_per_frame = if n > 0 { self.win_ms / n as f64 } else { 0.0 };
        for ((slot, acc), total) in self
            .report
            .meshes
            .iter_mut()
            .zip(&mut self.win)
            .zip(&mut self.total)
        {
            slot.1 = acc.report(n);
            total.merge(acc);
            acc.clear();
        }
        on_window(&self.report);
        self.win_first = last_frame + 1;
        self.win_frames = 0;
        self.win_ms = 0.0;
    }
}

/// Reciprocal rest lengths of the first `n` springs (0 for a spring that is not counted: one
/// of no length, or one between two pinned particles).
fn reciprocal_rest(rest: &[f32], springs: &[[u32; 2]], inv_mass: &[f32], n: usize) -> Vec<f32> {
    let pinned = |i: u32| inv_mass.get(i as usize).is_some_and(|&w| w == 0.0);
    rest.iter()
        .zip(springs)
        .take(n)
        .map(|(&r, &[a, b])| {
            // A spring whose ends are both placed by the skeleton or the track stretches as
            // its input does: it says nothing of the simulation, and is not counted (0).
            if r > 0.0 && !(pinned(a) && pinned(b)) {
                1.0 / r
            } else {
                0.0
            }
        })
        .collect()
}

/// Stretch of `springs` (with reciprocal rest lengths `inv_rest`) into the histogram and
/// maximum.
#[inline]
fn stretch_frame(acc: &mut Acc, pos: &[glam::Vec3A], springs: &[[u32; 2]], inv_rest: &[f32]) {
    let mut worst = 0.0f32;
    let mut counted = 0u64;
    for ([a, b], &inv) in springs.iter().zip(inv_rest) {
        if inv > 0.0 {
            let (Some(pa), Some(pb)) = (pos.get(*a as usize), pos.get(*b as usize)) else {
                continue;
            };
            let r = pa.distance(*pb) * inv;
            acc.hist.add(r);
            counted += 1;
            worst = worst.max(r);
        }
    }
    acc.hist.added(counted);
    acc.max_stretch = acc.max_stretch.max(worst as f64);
}

/// One frame of a body mesh into its window.
fn mesh_frame(acc: &mut Acc, mesh: &ParticleMesh, inv_rest: &[f32], ellipsoids: &[EllipsoidFrame]) {
    let n = mesh.structural_springs.min(mesh.springs.len());
    if inv_rest.len() == n {
        stretch_frame(acc, &mesh.pos, &mesh.springs[..n], inv_rest);
    } else {
        // The springs changed since the soak began: divide instead.
        let mut worst = 0.0f32;
        let mut counted = 0u64;
        for ([a, b], &rest) in mesh.springs[..n].iter().zip(&mesh.spring_rest) {
            let pinned = mesh.inv_mass[*a as usize] == 0.0 && mesh.inv_mass[*b as usize] == 0.0;
            if rest > 0.0 && !pinned {
                let r = mesh.pos[*a as usize].distance(mesh.pos[*b as usize]) / rest;
                acc.hist.add(r);
                counted += 1;
                worst = worst.max(r);
            }
        }
        acc.hist.added(counted);
        acc.max_stretch = acc.max_stretch.max(worst as f64);
    }
    acc.max_penetration_m = acc
        .max_penetration_m
        .max(step::max_penetration(mesh, ellipsoids) as f64);
    let mut ke = 0.0f64;
    for &i in &mesh.dynamic {
        let i = i as usize;
        ke += 0.5 * mesh.mass[i] as f64 * mesh.vel[i].length_squared() as f64;
    }
    acc.max_kinetic_j = acc.max_kinetic_j.max(ke);
}

/// One frame of the face into its window: edge springs only (not muscles), penetration of
/// dynamic vertices into the skull and jaw, kinetic energy, non-finite vertices.
fn face_frame(
    acc: &mut Acc,
    face: &crate::face::FaceSim,
    inv_rest: &[f32],
    ellipsoids: &[EllipsoidFrame],
    repaired: u32,
) {
    let n = face.edge_springs.min(face.springs.len());
    let springs = &face.springs[..n];
    stretch_frame(acc, &face.pos, springs, &inv_rest[..inv_rest.len().min(n)]);
    let mut pen = 0.0f32;
    let mut ke = 0.0f64;
    for ((p, v), &w) in face.pos.iter().zip(&face.vel).zip(&face.inv_mass) {
        if w <= 0.0 {
            continue;
        }
        for e in ellipsoids {
            pen = pen.max(-local_fast_distance(e.to_local(*p), e.radii));
        }
        ke += 0.5 / w as f64 * v.length_squared() as f64;
    }
    acc.max_penetration_m = acc.max_penetration_m.max(pen as f64);
    acc.max_kinetic_j = acc.max_kinetic_j.max(ke);
    acc.nonfinite += u64::from(repaired);
    let fold = face.fold();
    acc.max_fold_deg = acc.max_fold_deg.max(f64::from(fold.max_fold_deg));
    acc.max_turned = acc.max_turned.max(u64::from(fold.turned));
}

/// Steps `world` `opts.frames` times, calling `on_window` after every `opts.window` frames
/// (and once more for a partial last window), and returns the whole run's statistics.
/// `name` is the scene's name for the report. The world's own diagnostics (penetration and
/// stretch in `FrameStats`) are switched off meanwhile, since the soak measures them per
/// mesh itself, and restored at the end.
pub fn soak(
    world: &mut World,
    name: &str,
    opts: &SoakOptions,
    mut on_window: impl FnMut(&WindowReport),
) -> SoakReport {
    let diagnostics = world.diagnostics;
    world.diagnostics = false;
    let mut stats = SoakStats::new(world, opts.window);
    for _ in 0..opts.frames {
        let t = Instant::now();
        world.step();
        let step_ms = t.elapsed().as_secs_f64() * 1e3;
        stats.record(world, step_ms, &mut on_window);
    }
    world.diagnostics = diagnostics;
    stats.finish(name, &mut on_window)
}

/// The text mode's line for one window: a header line with the frame range and step time,
/// then one line per mesh.
pub fn format_window(w: &WindowReport) -> String {
    let mut s = format!(
        "frames {}-{}  {:.3} ms/frame\n",
        w.first_frame, w.last_frame, w.ms_per_frame
    );
    for (name, m) in &w.meshes {
        s.push_str(&format_mesh(name, m));
        s.push('\n');
    }
    s
}

/// One mesh's line: stretch (max, p99), penetration into the body and behind the layers
/// beneath, non-finite resets, kinetic energy, ms; for the face, its folds.
pub fn format_mesh(name: &str, m: &MeshSoak) -> String {
    let folds = if name == FACE_NAME {
        format!("  fold {:.1}° turned {}", m.max_fold_deg, m.max_turned)
    } else {
        String::new()
    };
    format!(
        "  {name:<10} stretch max {:.4} p99 {:.4}  pen {:.2e} m  layer {:.2e} m  nonfinite {}  ke {:.3e} J  {:.3} ms",
        m.max_stretch,
        m.p99_stretch,
        m.max_penetration_m,
        m.max_layer_penetration_m,
        m.nonfinite,
        m.max_kinetic_j,
        m.ms_per_frame
    ) + &folds
}

/// The text mode's summary of a whole run.
pub fn format_report(r: &SoakReport) -> String {
    let mut s = format!(
        "{}: {} frames  {:.3} ms/frame{}\n",
        r.scene,
        r.frames,
        r.ms_per_frame,
        if r.simulations > 1 {
            format!("  (worst of {} simulations)", r.simulations)
        } else {
            String::new()
        }
    );
    for (name, m) in &r.meshes {
        s.push_str(&format_mesh(name, m));
        s.push('\n');
    }
    s
}
