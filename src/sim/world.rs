//! A whole character: the body, its motion, its meshes and the per-frame pipeline.
//!
//! Stage order of [`World::step`]: re-centre → pose the skeleton → place ellipsoids → for
//! every mesh, inner layers first: (1) geometric move, (2) spring pass, (3) projection (and
//! normals where needed) → repair → constraints (tethers, layer backstops, strain limiting).

use std::time::Instant;

use glam::{Affine3A, Quat, Vec3A};

use super::layers::Backstop;
use super::mesh::ParticleMesh;
use super::params::{Forces, ProjectionMode, SolverParams};
use super::press::Press;
use super::step;
use crate::geometry::{compute_normals, Ellipsoid, EllipsoidFrame};
use crate::rig::{Body, Clip};

/// How far (metres, along either ground axis) the character's root may go from the
/// simulation's origin before the origin moves under it. At 32 m an f32 position still
/// resolves 4 µm.
pub const RECENTRE_M: f32 = 32.0;

/// Wall-clock time spent in each stage of one frame, in milliseconds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StageTimes {
    /// Skeleton pose and ellipsoid placement.
    pub pose_ms: f64,
    /// Step (1), the geometric move.
    pub geometric_ms: f64,
    /// Step (2), springs and forces.
    pub springs_ms: f64,
    /// Step (3), projection and the normals the simulation needs, plus the constraints
    /// (tethers, layer backstops, strain limiting).
    pub projection_ms: f64,
    /// The face's four steps.
    pub face_ms: f64,
}

impl FrameStats {
    /// Adds another simulation's frame (a crowd member's): counts and times summed, the
    /// worst of the measures.
    pub fn add(&mut self, o: &FrameStats) {
        self.particles += o.particles;
        self.nonfinite += o.nonfinite;
        self.max_penetration_m = self.max_penetration_m.max(o.max_penetration_m);
        self.max_stretch_ratio = self.max_stretch_ratio.max(o.max_stretch_ratio);
        self.max_layer_penetration_m = self.max_layer_penetration_m.max(o.max_layer_penetration_m);
        self.face_max_fold_deg = self.face_max_fold_deg.max(o.face_max_fold_deg);
        self.face_turned += o.face_turned;
        let (t, u) = (&mut self.times, &o.times);
        t.pose_ms += u.pose_ms;
        t.geometric_ms += u.geometric_ms;
        t.springs_ms += u.springs_ms;
        t.projection_ms += u.projection_ms;
        t.face_ms += u.face_ms;
    }
}

/// What one frame did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameStats {
    /// Frame number (1 for the first simulated frame).
    pub frame: u64,
    /// Simulation time at the end of the frame, in seconds.
    pub time: f64,
    /// Stage timings.
    pub times: StageTimes,
    /// Total particle count.
    pub particles: usize,
    /// Largest penetration of a dynamic particle into its parent ellipsoid, in metres.
    pub max_penetration_m: f32,
    /// Largest structural spring stretch ratio.
    pub max_stretch_ratio: f32,
    /// Non-finite particles found (and reset) this frame.
    pub nonfinite: u32,
    /// Deepest garment particle behind the surface of an inner layer (the skin or a garment
    /// beneath), in metres: behind the tangent plane of the nearest inner vertex.
    pub max_layer_penetration_m: f32,
    /// The face's largest change of dihedral angle across an interior edge from its fitted
    /// neutral, degrees (0 without a face).
    pub face_max_fold_deg: f32,
    /// The face's triangles turned more than `face::fold::TURNED_DEG` from neutral.
    pub face_turned: u32,
}

/// A simulated character.
#[derive(Clone, Debug)]
pub struct World {
    /// Anatomy.
    pub body: Body,
    /// Motion.
    pub clip: Clip,
    /// Playback speed multiplier on the clip's time.
    pub clip_speed: f32,
    /// Where in the clip the character starts, clip seconds: a crowd's members walk out
    /// of step.
    pub clip_offset: f64,
    /// Where copies of this character stand in the scene (rigid transforms: a crowd's
    /// members that share this simulation); empty stands it once where it is.
    pub placements: Vec<Affine3A>,
    /// Which members of the scene's crowd (their indices in its list) stand at
    /// `placements`, one for each.
    pub members: Vec<u32>,
    /// The other simulations of a crowd, each with its own `clip_offset` and placements,
    /// stepped beside this one (see [`World::step`]). Their own workers are serial: the
    /// crowd is spread over this world's threads a character at a time.
    pub crowd: Vec<World>,
    /// What this world's last step reported (a crowd's simulations report through it).
    pub last: FrameStats,
    /// Skin and garments, drawn in this order.
    pub meshes: Vec<ParticleMesh>,
    /// External forces.
    pub forces: Forces,
    /// Solver settings.
    pub solver: SolverParams,
    /// Substeps each mesh takes per frame (from its stability bound and `solver.substeps`).
    pub mesh_substeps: Vec<u32>,
    /// Simulation time in seconds. Kept in f64: summed in f32, an hour of 60 Hz steps ends
    /// seconds behind, and the clip's pose with it.
    pub time: f64,
    /// Frames simulated since the last reset.
    pub frame: u64,
    /// Where the simulation's frame sits in the scene, metres. Every position the world
    /// holds (particles, ellipsoids, skinning) is relative to it; it follows the character
    /// over the ground in whole metres (see [`RECENTRE_M`]), so a walk kilometres from the
    /// scene's origin is simulated with the precision of its first metres.
    pub origin: glam::DVec3,
    /// Whether `step` measures penetration and stretch for its stats (a pass over every
    /// particle and spring; benchmarks of the simulation alone turn it off).
    pub diagnostics: bool,
    /// Posed world ellipsoids of the current frame.
    pub ellipsoids: Vec<Ellipsoid>,
    /// The same, prepared for the per-particle queries.
    pub frames: Vec<EllipsoidFrame>,
    /// Skinning matrices of the current frame.
    pub skinning: Vec<Affine3A>,
    /// Skinning matrices of the frame before, for the geometric move's rigid carry.
    pub prev_skinning: Vec<Affine3A>,
    /// Each bone's rotation from the frame before to this one ([`step::bone_turns`]).
    pub bone_turns: Vec<glam::Mat3A>,
    /// Milliseconds each mesh took in the last frame (all three steps and normals).
    pub mesh_ms: Vec<f64>,
    /// Non-finite particles each mesh had reset in the last frame (their sum is
    /// [`FrameStats::nonfinite`]).
    pub mesh_nonfinite: Vec<u32>,
    /// Non-finite face particles reset in the last frame (also in [`FrameStats::nonfinite`]).
    pub face_nonfinite: u32,
    /// Layer of each mesh (see [`World::set_layers`]).
    pub mesh_layer: Vec<u32>,
    /// Mesh indices inside out: the order meshes are stepped in, so a garment is held
    /// outside its inner layers as they are this frame.
    order: Vec<u32>,
    /// Every (outer, inner) pair of meshes whose layers are held apart.
    pub backstops: Vec<Backstop>,
    /// Every (garment, inner mesh) pair whose drawn frame presses the inner mesh behind the
    /// garment (see [`super::press`]), in the order they press: outside in.
    pub presses: Vec<Press>,
    /// Per mesh, its positions as drawn when a garment presses it (see [`World::shown`]);
    /// empty for a mesh nothing presses.
    pressed: Vec<Vec<Vec3A>>,
    /// Per mesh, the normals of its drawn positions when it presses another; empty for a
    /// mesh that presses none. Its own `normals` are the simulation's (wind reads them in the
    /// next step), which the press must not touch.
    pressing_normals: Vec<Vec<Vec3A>>,
    /// The same mesh's triangle normals.
    pressing_faces: Vec<Vec<Vec3A>>,
    /// Whether each mesh lies beneath another (its normals are needed every frame).
    mesh_is_inner: Vec<bool>,
    /// Each mesh's deepest particle behind the surface of an inner layer in the last frame,
    /// metres (measured after the backstop when `diagnostics` is on).
    pub mesh_layer_penetration: Vec<f32>,
    rotations: Vec<Quat>,
    joint_world: Vec<Affine3A>,
    /// A talking face riding on a joint, stepped with the body.
    pub face: Option<AttachedFace>,
    /// The threads it steps with (see [`World::set_threads`]); the result of a frame is the
    /// same to the bit for any number.
    pub workers: super::Workers,
}

/// A face and where it rides: face space is carried by a joint's skinning matrix after
/// being placed at `offset` in the rest pose.
#[derive(Clone, Debug)]
pub struct AttachedFace {
    /// The simulation.
    pub sim: crate::face::FaceSim,
    /// Carrying joint.
    pub joint: u32,
    /// Face origin in the rest pose, metres.
    pub offset: glam::Vec3,
    /// Milliseconds of the last face step.
    pub ms: f64,
}

impl AttachedFace {
    /// Face space → world space for the current pose.
    pub fn to_world(&self, skinning: &[Affine3A]) -> Affine3A {
        let s = skinning
            .get(self.joint as usize)
            .copied()
            .unwrap_or(Affine3A::IDENTITY);
        s * Affine3A::from_translation(self.offset)
    }
}

impl World {
    /// Assembles a world without layers or a face and puts every mesh at its pose for time
    /// zero, settled (see [`World::reset`]).
    pub fn new(
        body: Body,
        clip: Clip,
        meshes: Vec<ParticleMesh>,
        forces: Forces,
        solver: SolverParams,
    ) -> Self {
        Self::layered(body, clip, meshes, forces, solver, &[], None)
    }

    /// Assembles a world with its meshes in `layers` (see [`World::set_layers`]) and a face,
    /// settled once in the pose for time zero. Settling is most of the cost of building a
    /// world, so this settles only after everything is in place.
    pub fn layered(
        body: Body,
        clip: Clip,
        meshes: Vec<ParticleMesh>,
        forces: Forces,
        solver: SolverParams,
        layers: &[u32],
        face: Option<AttachedFace>,
    ) -> Self {
        let joints = body.skeleton.len();
        let n_ell = body.ellipsoids.len();
        let ellipsoids = body.rest_ellipsoids();
        let mut w = Self {
            frames: ellipsoids.iter().map(EllipsoidFrame::from).collect(),
            ellipsoids,
            body,
            clip,
            clip_speed: 1.0,
            clip_offset: 0.0,
            placements: Vec::new(),
            members: Vec::new(),
            crowd: Vec::new(),
            last: FrameStats::default(),
            mesh_substeps: vec![1; meshes.len()],
            mesh_ms: vec![0.0; meshes.len()],
            mesh_nonfinite: vec![0; meshes.len()],
            face_nonfinite: 0,
            mesh_layer: vec![0; meshes.len()],
            order: (0..meshes.len() as u32).collect(),
            backstops: Vec::new(),
            presses: Vec::new(),
            pressed: Vec::new(),
            pressing_normals: Vec::new(),
            pressing_faces: Vec::new(),
            mesh_is_inner: vec![false; meshes.len()],
            mesh_layer_penetration: vec![0.0; meshes.len()],
            meshes,
            forces,
            solver,
            time: 0.0,
            frame: 0,
            origin: glam::DVec3::ZERO,
            diagnostics: true,
            workers: super::Workers::serial(),
            skinning: vec![Affine3A::IDENTITY; joints],
            prev_skinning: vec![Affine3A::IDENTITY; joints],
            bone_turns: vec![glam::Mat3A::IDENTITY; joints],
            rotations: vec![Quat::IDENTITY; joints],
            joint_world: vec![Affine3A::IDENTITY; joints],
            face,
        };
        debug_assert_eq!(w.ellipsoids.len(), n_ell);
        w.refresh_substeps();
        w.place_layers(layers);
        w.reset();
        w
    }

    /// Gives mesh `k` new parameters and requested behaviours (one per particle; see
    /// [`ParticleMesh::reconfigure`]), in this world and in every simulation of its crowd,
    /// which are copies of the same meshes, and recomputes the substeps.
    pub fn reconfigure_mesh(
        &mut self,
        k: usize,
        params: &super::params::MeshParams,
        requested: &[super::params::Behaviour],
    ) {
        self.each_simulation(|w| {
            if let Some(m) = w.meshes.get_mut(k) {
                m.reconfigure(params.clone(), requested);
            }
            w.refresh_substeps();
        });
    }

    /// Calls `f` on this world and on every simulation of its crowd.
    fn each_simulation(&mut self, f: impl Fn(&mut World)) {
        f(self);
        for w in &mut self.crowd {
            f(w);
        }
    }

    /// New forces, here and for every simulation of the crowd.
    pub fn set_forces(&mut self, forces: &Forces) {
        self.each_simulation(|w| w.forces = forces.clone());
    }

    /// New solver settings, here and for every simulation of the crowd, and the substeps
    /// they call for.
    pub fn set_solver(&mut self, solver: &SolverParams) {
        self.each_simulation(|w| {
            w.solver = solver.clone();
            w.refresh_substeps();
        });
    }

    /// Recomputes each mesh's substep count; call after changing mesh or solver parameters.
    pub fn refresh_substeps(&mut self) {
        for (m, s) in self.meshes.iter().zip(self.mesh_substeps.iter_mut()) {
            let h = m.stable_substep(self.solver.integrator);
            let need = if h > 0.0 {
                (self.solver.frame_dt / h).ceil() as u32
            } else {
                u32::MAX
            };
            *s = need.max(self.solver.substeps).min(self.solver.max_substeps);
        }
    }

    /// Puts the meshes in layers (one number per mesh, inside out; equal numbers do not
    /// hold each other apart) and binds every mesh to the meshes of lower layers. A world
    /// starts with every mesh in layer 0: no layering. Resets the world (the layers change
    /// how it settles).
    pub fn set_layers(&mut self, layers: &[u32]) {
        self.place_layers(layers);
        self.reset();
    }

    fn place_layers(&mut self, layers: &[u32]) {
        self.mesh_layer = (0..self.meshes.len())
            .map(|k| layers.get(k).copied().unwrap_or(0))
            .collect();
        let mut order: Vec<u32> = (0..self.meshes.len() as u32).collect();
        order.sort_by_key(|&k| self.mesh_layer[k as usize]);
        self.order = order;
        self.backstops.clear();
        self.mesh_is_inner = vec![false; self.meshes.len()];
        let rest = self.body.rest_ellipsoids();
        for (o, outer) in self.meshes.iter().enumerate() {
            for (i, inner) in self.meshes.iter().enumerate() {
                if self.mesh_layer[i] < self.mesh_layer[o] {
                    self.backstops.push(Backstop::build(
                        (o as u32, outer),
                        (i as u32, inner),
                        &rest,
                    ));
                    self.mesh_is_inner[i] = true;
                }
            }
        }
        // Each layer is pressed under the layers over it, outside in: a garment presses
        // what is under it as it is drawn, itself pressed by the garments over it already.
        self.presses.clear();
        for &o in self.order.iter().rev() {
            let o = o as usize;
            for (i, inner) in self.meshes.iter().enumerate() {
                if self.mesh_layer[i] < self.mesh_layer[o] {
                    let press = Press::build((o as u32, &self.meshes[o]), (i as u32, inner), &rest);
                    if !press.is_empty() {
                        self.presses.push(press);
                    }
                }
            }
        }
        self.pressed = (0..self.meshes.len())
            .map(|k| {
                // A garment's edge may be lifted in front of what is seen past it.
                if self
                    .presses
                    .iter()
                    .any(|p| p.inner as usize == k || p.outer as usize == k)
                {
                    self.meshes[k].pos.clone()
                } else {
                    Vec::new()
                }
            })
            .collect();
        self.pressing_normals = (0..self.meshes.len())
            .map(|k| {
                if self.presses.iter().any(|p| p.outer as usize == k) {
                    vec![Vec3A::Y; self.meshes[k].len()]
                } else {
                    Vec::new()
                }
            })
            .collect();
        self.pressing_faces = (0..self.meshes.len())
            .map(|k| {
                if self.pressing_normals[k].is_empty() {
                    Vec::new()
                } else {
                    vec![Vec3A::Y; self.meshes[k].triangles.len()]
                }
            })
            .collect();
    }

    /// Mesh `k`'s positions as drawn: the simulation's, except where the mesh lies under a
    /// garment and is pressed behind it, or is a garment whose edge is lifted in front of
    /// what is seen past it (see [`super::press`]).
    pub fn shown(&self, k: usize) -> &[Vec3A] {
        match self.pressed.get(k) {
            Some(p) if !p.is_empty() => p,
            _ => self.meshes.get(k).map_or(&[], |m| &m.pos),
        }
    }

    /// Draws the frame: every inner layer pressed behind the garments over it, and garment
    /// edges lifted in front of what is seen past them (see [`super::press`]), outside in,
    /// on copies of the positions. Call after anything sets the positions (a step does).
    pub fn press(&mut self) {
        for (shown, m) in self.pressed.iter_mut().zip(&self.meshes) {
            if !shown.is_empty() {
                shown.copy_from_slice(&m.pos);
            }
        }
        let mut normals_of = u32::MAX;
        for p in &mut self.presses {
            let (i, o) = (p.inner as usize, p.outer as usize);
            // The garment's normals as drawn: its step's were taken before its constraints,
            // and the garment may be pressed itself.
            let m = &self.meshes[o];
            if p.outer != normals_of {
                normals_of = p.outer;
                let at: &[Vec3A] = match self.pressed.get(o) {
                    Some(v) if !v.is_empty() => v,
                    _ => &m.pos,
                };
                super::press::drawn_normals(
                    (at, &m.triangles, &m.seams),
                    &mut self.pressing_normals[o],
                    &mut self.pressing_faces[o],
                );
            }
            let (shown, over) = pair_mut(&mut self.pressed, i, o);
            p.press(
                (shown, &self.meshes[i]),
                (
                    over,
                    (&self.pressing_normals[o], &self.pressing_faces[o]),
                    m,
                ),
            );
            p.press_fringe(
                (shown, &self.meshes[i]),
                (over, &self.pressing_normals[o], m),
            );
            p.press_triangles((shown, &self.meshes[i]), (over, &self.pressing_normals[o]));
        }
    }

    /// Whether a mesh's stability bound asks for more substeps than `max_substeps` allows.
    pub fn unstable_meshes(&self) -> Vec<&str> {
        self.meshes
            .iter()
            .filter(|m| {
                let h = m.stable_substep(self.solver.integrator);
                h <= 0.0 || (self.solver.frame_dt / h).ceil() as u32 > self.solver.max_substeps
            })
            .map(|m| m.name.as_str())
            .collect()
    }

    /// Total particle count (meshes and face).
    pub fn particle_count(&self) -> usize {
        self.meshes.iter().map(|m| m.len()).sum::<usize>()
            + self.face.as_ref().map_or(0, |f| f.sim.len())
    }

    /// Back to time zero: every particle at its geometric target, then settled in the first
    /// pose for `solver.settle_frames` frames (see [`World::settle`]).
    pub fn reset(&mut self) {
        for w in &mut self.crowd {
            w.reset();
        }
        self.time = 0.0;
        self.frame = 0;
        self.origin = glam::DVec3::ZERO;
        self.pose(0.0);
        for m in &mut self.meshes {
            m.reset(&self.skinning);
        }
        self.settle();
        if let Some(f) = &mut self.face {
            f.sim.goto(0);
        }
    }

    /// Shows the character at rest, for editing its skeleton against its body: every joint
    /// at its rest transform, every particle where its mesh was made, velocities zero. Time
    /// and frame are left as they were, so the caller brings back a frame afterwards (from
    /// a cache, or by [`World::reset`] and stepping).
    pub fn show_rest(&mut self) {
        self.origin = glam::DVec3::ZERO;
        self.joint_world
            .copy_from_slice(&self.body.skeleton.rest_world);
        self.skinning.fill(glam::Affine3A::IDENTITY);
        self.body
            .pose_ellipsoids(&self.skinning, &mut self.ellipsoids);
        for (f, e) in self.frames.iter_mut().zip(&self.ellipsoids) {
            *f = EllipsoidFrame::from(e);
        }
        for m in &mut self.meshes {
            m.reset(&self.skinning);
        }
        self.press();
    }

    /// Simulates the meshes in the current pose for `solver.settle_frames` frames, time
    /// standing still, so frame 1 starts from a settled state: garments hang and fit their
    /// layers, and the strain limit has relaxed the skin where the first pose bends a joint
    /// (the pre-roll of cloth tools). Velocities are zeroed at the end.
    pub fn settle(&mut self) {
        let n = self.solver.settle_frames;
        if n > 0 {
            // The pose stands still: no bone turns.
            self.bone_turns.fill(glam::Mat3A::IDENTITY);
            let diagnostics = self.diagnostics;
            self.diagnostics = false;
            for _ in 0..n {
                self.step_meshes(0.0);
            }
            self.diagnostics = diagnostics;
            for m in &mut self.meshes {
                m.vel.fill(glam::Vec3A::ZERO);
            }
        }
        self.press();
    }

    /// Poses the skeleton and ellipsoids for clip time `t` (seconds of scene time).
    pub fn pose(&mut self, t: f64) {
        let root = self.clip.sample(
            t * f64::from(self.clip_speed) + self.clip_offset,
            &mut self.rotations,
        );
        let root = Vec3A::from((root - self.origin).as_vec3());
        // The face's track may turn the head on its joint (head FAPs), frame for frame.
        if let Some(f) = &self.face {
            let head = &f.sim.track.head;
            let at = (t / f64::from(self.solver.frame_dt)).round().max(0.0) as usize;
            if let (Some(q), Some(r)) = (
                head.get(at.min(head.len().saturating_sub(1))),
                self.rotations.get_mut(f.joint as usize),
            ) {
                *r *= *q;
            }
        }
        let sk = &self.body.skeleton;
        sk.forward_kinematics(&self.rotations, root, &mut self.joint_world);
        sk.skinning_matrices(&self.joint_world, &mut self.skinning);
        self.body
            .pose_ellipsoids(&self.skinning, &mut self.ellipsoids);
        for (f, e) in self.frames.iter_mut().zip(&self.ellipsoids) {
            *f = EllipsoidFrame::from(e);
        }
    }

    /// Moves the simulation's frame under the character when its root has gone more than
    /// [`RECENTRE_M`] from it over the ground: the origin moves by whole metres (exact in
    /// f32 and f64) and every position the world holds moves back by as much, so nothing
    /// changes but the precision. Velocities, rotations and the face (in head space) are
    /// untouched.
    fn recentre(&mut self) {
        let r = self.root_position();
        if r.x.abs().max(r.z.abs()) <= RECENTRE_M {
            return;
        }
        let shift = Vec3A::new(r.x.round(), 0.0, r.z.round());
        self.origin += glam::DVec3::from(glam::Vec3::from(shift));
        for m in &mut self.meshes {
            for p in m.pos.iter_mut().chain(m.target.iter_mut()) {
                *p -= shift;
            }
        }
        for s in self.skinning.iter_mut().chain(self.joint_world.iter_mut()) {
            s.translation -= shift;
        }
        // The ellipsoids follow from the skinning at the next pose; keep this frame's
        // consistent in the meantime.
        self.body
            .pose_ellipsoids(&self.skinning, &mut self.ellipsoids);
        for (f, e) in self.frames.iter_mut().zip(&self.ellipsoids) {
            *f = EllipsoidFrame::from(e);
        }
    }

    /// World transforms of the joints in the current pose.
    pub fn joint_world(&self) -> &[Affine3A] {
        &self.joint_world
    }

    /// Root position of the current pose (for cameras that follow the character).
    pub fn root_position(&self) -> Vec3A {
        self.joint_world
            .first()
            .map_or(Vec3A::ZERO, |m| m.translation)
    }

    /// Advances one frame of `solver.frame_dt`. Allocates nothing.
    ///
    /// A crowd's simulations step beside this one, a character at a time on each thread;
    /// the stats returned add theirs (particles, non-finite resets and stage times summed,
    /// the worst penetration and stretch).
    pub fn step(&mut self) -> FrameStats {
        // Handing the frame to the pool costs a thread's wake-up: only for work to share.
        let shared = !self.crowd.is_empty()
            || self.face.is_some()
            || self
                .meshes
                .iter()
                .any(|m| self.workers.chunk_len(m.len()).is_some());
        let workers = self.workers.clone();
        if !shared || workers.threads() == 1 {
            return self.step_all(&workers);
        }
        workers.install(|| self.step_all(&workers))
    }

    /// [`World::step`] and a crowd's simulations beside it, on `workers`.
    fn step_all(&mut self, workers: &super::Workers) -> FrameStats {
        if self.crowd.is_empty() {
            return self.step_here();
        }
        let mut crowd = std::mem::take(&mut self.crowd);
        let (mut stats, ()) = workers.join(
            || self.step_here(),
            || {
                workers.each(&mut crowd, |w| {
                    w.last = w.step_here();
                })
            },
        );
        self.crowd = crowd;
        for w in &self.crowd {
            stats.add(&w.last);
        }
        self.last = stats;
        stats
    }

    /// Brings a crowd's simulations to this world's frame (after it was restored from a
    /// cache or reset): each is reset if it is past it, then stepped up to it.
    pub fn sync_crowd(&mut self) {
        let frame = self.frame;
        let workers = self.workers.clone();
        let mut crowd = std::mem::take(&mut self.crowd);
        workers.install(|| {
            workers.each(&mut crowd, |w| {
                if w.frame > frame {
                    w.reset();
                }
                while w.frame < frame {
                    w.last = w.step_here();
                }
            })
        });
        self.crowd = crowd;
    }

    /// Steps with `threads` threads from now on (0: one per core, 1: the calling thread
    /// alone). Large meshes are split across them and the face steps beside the body.
    pub fn set_threads(&mut self, threads: usize) {
        let min_chunk = self.workers.min_chunk;
        self.workers = super::Workers::new(threads);
        self.workers.min_chunk = min_chunk;
    }

    /// [`World::step`] on the workers' threads.
    fn step_here(&mut self) -> FrameStats {
        let t0 = Instant::now();
        let t_start = self.time;
        self.time += f64::from(self.solver.frame_dt);
        self.frame += 1;
        self.recentre();
        self.prev_skinning.copy_from_slice(&self.skinning);
        self.pose(self.time);
        step::bone_turns(&self.prev_skinning, &self.skinning, &mut self.bone_turns);
        let mut times = StageTimes {
            pose_ms: ms(t0),
            ..Default::default()
        };
        let mut stats = FrameStats {
            frame: self.frame,
            time: self.time,
            particles: self.particle_count(),
            ..Default::default()
        };
        // The face reads nothing of the meshes: it steps beside them.
        let mut face = self.face.take();
        let diagnostics = self.diagnostics;
        let workers = self.workers.clone();
        let ((t, mesh_stats, press_ms), face_report) = workers.join(
            || {
                let (t, mesh_stats) = self.step_meshes(t_start as f32);
                let t_press = Instant::now();
                self.press();
                (t, mesh_stats, ms(t_press))
            },
            || {
                face.as_mut().map(|f| {
                    let t = Instant::now();
                    f.sim.step();
                    // The face is guarded like every mesh: one bad value must not spread
                    // through its springs and stay for good.
                    let bad = f.sim.repair_nonfinite();
                    f.ms = ms(t);
                    let extra = diagnostics.then(|| (f.sim.max_penetration(), f.sim.fold()));
                    (bad, extra)
                })
            },
        );
        self.face = face;
        times.geometric_ms = t.geometric_ms;
        times.springs_ms = t.springs_ms;
        times.projection_ms = t.projection_ms + press_ms;
        stats.nonfinite = mesh_stats.nonfinite;
        stats.max_penetration_m = mesh_stats.max_penetration_m;
        stats.max_stretch_ratio = mesh_stats.max_stretch_ratio;
        stats.max_layer_penetration_m = mesh_stats.max_layer_penetration_m;
        if let (Some(f), Some((bad, extra))) = (&self.face, face_report) {
            self.face_nonfinite = bad;
            stats.nonfinite += bad;
            times.face_ms = f.ms;
            if let Some((depth, fold)) = extra {
                stats.max_penetration_m = stats.max_penetration_m.max(depth);
                stats.face_max_fold_deg = fold.max_fold_deg;
                stats.face_turned = fold.turned;
            }
        }
        stats.times = times;
        stats
    }
}

impl World {
    /// Every mesh through the three steps, inside out, each followed by its backstops
    /// against the layers beneath and the repair; `t` is the time wind gusts are taken at.
    /// Returns the stage times and, with `diagnostics`, the frame's mesh statistics.
    fn step_meshes(&mut self, t: f32) -> (StageTimes, FrameStats) {
        let mut times = StageTimes::default();
        let mut stats = FrameStats::default();
        for o in 0..self.order.len() {
            let k = self.order[o] as usize;
            let Some(mesh) = self.meshes.get_mut(k) else {
                continue;
            };
            // Normals are for wind on free particles and for the backstops of the layers
            // above; drawing computes its own.
            let normals = self.mesh_is_inner[k] || (self.forces.wind.speed > 0.0 && mesh.has_free);
            let (g, s, p) = step_mesh(
                mesh,
                (&self.bone_turns, &self.skinning),
                &self.frames,
                &self.forces,
                &self.solver,
                (self.mesh_substeps[k], normals, t),
                &self.workers,
            );
            times.geometric_ms += g;
            times.springs_ms += s;
            times.projection_ms += p;
            // Blown-up particles are repaired before the constraints, which would otherwise
            // drag their neighbours after them.
            self.mesh_nonfinite[k] = step::repair_nonfinite(&mut self.meshes[k]);
            stats.nonfinite += self.mesh_nonfinite[k];
            let t_layers = Instant::now();
            let mut layer_depth = 0.0f32;
            self.constrain(k);
            let mesh = &self.meshes[k];
            if self.diagnostics {
                stats.max_penetration_m = stats
                    .max_penetration_m
                    .max(step::max_penetration(mesh, &self.frames));
                stats.max_stretch_ratio = stats.max_stretch_ratio.max(step::max_stretch(mesh));
                for b in self.backstops.iter().filter(|b| b.outer as usize == k) {
                    let (outer, inner) = pair(&mut self.meshes, k, b.inner as usize);
                    layer_depth = layer_depth.max(b.depth(outer, inner, &self.frames));
                }
                stats.max_layer_penetration_m = stats.max_layer_penetration_m.max(layer_depth);
            }
            self.mesh_layer_penetration[k] = layer_depth;
            let l = ms(t_layers);
            times.projection_ms += l;
            self.mesh_ms[k] = g + s + p + l;
        }
        (times, stats)
    }
}

impl World {
    /// The constraints of mesh `k` after its three steps: the long-range tethers, a
    /// projection of what they moved and the backstops against its inner layers, then passes of strain
    /// limiting (the first over every spring, the rest over the springs of the particles
    /// the pass before moved), each followed by projection and the backstops for the
    /// particles it moved: mending a spring can pull a particle into the body or behind an
    /// inner layer, and pushing it out can stretch its springs, so each pass starts from
    /// where the others left off.
    fn constrain(&mut self, k: usize) {
        let solver = &self.solver;
        let mode = self.meshes[k]
            .params
            .projection
            .unwrap_or(solver.projection);
        let project = solver.projection_step;
        let rounds = if solver.spring_step {
            solver.constraint_iterations
        } else {
            0
        };
        step::limit_tethers(&mut self.meshes[k]);
        if project {
            // Step (3) projected everything; only what the tethers moved can be inside.
            step::project_touched(
                &mut self.meshes[k],
                &self.frames,
                mode,
                solver.distance,
                f32::INFINITY,
            );
            for b in self.backstops.iter_mut().filter(|b| b.outer as usize == k) {
                let (outer, inner) = pair(&mut self.meshes, k, b.inner as usize);
                b.apply(outer, inner, &self.frames);
            }
        }
        // Passes go on until no spring is more than 3% over its limit: a deep knee bend
        // takes twenty or more, a walk one or two.
        for round in 0..rounds {
            let worst = step::limit_strain(&mut self.meshes[k], round == 0);
            if project && !self.meshes[k].touched.is_empty() {
                self.push_out_touched(k, mode, (f32::INFINITY, None));
            }
            if worst <= crate::particles::STRAIN_BUSY2 {
                break;
            }
        }
        if rounds == 0 {
            return;
        }
        // The margins (a collision offset, a layer gap) are there for looks and give way to
        // the strain limit; the surfaces themselves do not. Projection and the backstops
        // stretch what they push, so the last passes mend that and keep only the surfaces,
        // and of the body only each particle's own part: where the body leaves the cloth no
        // room (a forearm pressed into the hip under the CMU capture, a thigh against the
        // belly in the squat), cloth pushed out of the other part goes round it and tears
        // (the CMU hem to 1.68 over 36,000 frames, 1.13 kept in), while kept in, it lies
        // pinched under that part's skin.
        // The passes before held off the layers only the particles they moved, each against
        // its layers in turn; first a look at every binding, against the surfaces alone,
        // catches what they left behind one (blouse hem particles 4 mm behind the
        // trousers' seat in the squat without it), and the passes after mend what it pushed.
        if project {
            for b in self.backstops.iter_mut().filter(|b| b.outer as usize == k) {
                let (outer, inner) = pair(&mut self.meshes, k, b.inner as usize);
                b.apply_with_gap(outer, inner, &self.frames, 0.0);
            }
        }
        // In these passes the layers give way to the strain limit too, past a little slack:
        // where the inner layer leaves the cloth no room (the blouse between thigh and belly
        // in the squat), a layer held hard against the strain limit leaves the last word to
        // whichever goes last, and a push of the last backstop tore the blouse to 1.23 over
        // 12,000 frames of the squat (1.11 yielding). Such spots take more than eight passes
        // to settle: the strain limit pulls a particle in, the backstop pushes it as far out
        // as its springs allow, and its neighbours follow over the next passes.
        let cap = self.meshes[k].params.max_stretch.map(|m| m * YIELD_STRETCH);
        for _ in 0..FINAL_PASSES {
            step::limit_strain(&mut self.meshes[k], false);
            if self.meshes[k].touched.is_empty() {
                break;
            }
            if project {
                self.push_out_touched(k, ProjectionMode::ParentOnly, (0.0, cap));
            }
        }
        // What the passes could not settle: every binding once more, yielding.
        if let (true, Some(cap)) = (project, cap) {
            for b in self.backstops.iter_mut().filter(|b| b.outer as usize == k) {
                let (outer, inner) = pair(&mut self.meshes, k, b.inner as usize);
                b.apply_yielding(outer, inner, &self.frames, cap);
            }
        }
    }

    /// Projection and the backstops of the particles of mesh `k` the last strain pass moved,
    /// with shells and layer gaps cut to `margin` metres; with `yield_at`, no backstop push
    /// stretches a spring past that ratio (see [`Backstop::apply_yielding`]).
    fn push_out_touched(
        &mut self,
        k: usize,
        mode: ProjectionMode,
        (margin, yield_at): (f32, Option<f32>),
    ) {
        step::project_touched(
            &mut self.meshes[k],
            &self.frames,
            mode,
            self.solver.distance,
            margin,
        );
        for b in self.backstops.iter_mut().filter(|b| b.outer as usize == k) {
            let (outer, inner) = pair(&mut self.meshes, k, b.inner as usize);
            b.apply_touched(outer, inner, &self.frames, (margin, yield_at));
        }
    }
}

/// Mutable access to two different elements.
fn pair_mut<T>(v: &mut [T], a: usize, b: usize) -> (&mut T, &mut T) {
    if a < b {
        let (lo, hi) = v.split_at_mut(b);
        (&mut lo[a], &mut hi[0])
    } else {
        let (lo, hi) = v.split_at_mut(a);
        (&mut hi[0], &mut lo[b])
    }
}

/// Mutable access to mesh `outer` beside shared access to a different mesh `inner`.
fn pair<T>(meshes: &mut [T], outer: usize, inner: usize) -> (&mut T, &T) {
    let (outer, inner) = pair_mut(meshes, outer, inner);
    (outer, inner)
}

/// Strain-limiting passes after the last projection with the margins, each followed by a
/// projection onto the surfaces alone.
const FINAL_PASSES: u32 = 24;

/// How far past its strain limit (a factor on `max_stretch`) the backstops of the final
/// passes may stretch a spring to hold a particle out of an inner layer: the blouse's 1.06
/// yields at 1.18. At 1.05 (1.11) its hem, pinched between thigh and belly in the squat,
/// stayed up to 2.4 mm behind the trousers in 36,000 frames; at 1.11, under 2 mm.
const YIELD_STRETCH: f32 = 1.11;

fn ms(since: Instant) -> f64 {
    since.elapsed().as_secs_f64() * 1e3
}

/// One mesh through the three steps, given each bone's turn since the last frame and this
/// frame's skinning matrices; returns (geometric, springs, projection) milliseconds.
pub fn step_mesh(
    mesh: &mut ParticleMesh,
    (turns, skinning): (&[glam::Mat3A], &[Affine3A]),
    ellipsoids: &[EllipsoidFrame],
    forces: &Forces,
    solver: &SolverParams,
    (substeps, normals, t): (u32, bool, f32),
    workers: &super::Workers,
) -> (f64, f64, f64) {
    let t0 = Instant::now();
    step::geometric_move(mesh, turns, skinning, solver.geometric_step);
    let t1 = Instant::now();
    if solver.spring_step {
        step::spring_pass(mesh, ellipsoids, forces, solver, (substeps, t), workers);
    }
    let t2 = Instant::now();
    let mode = mesh.params.projection.unwrap_or(solver.projection);
    if solver.projection_step {
        step::project(mesh, ellipsoids, mode, solver.distance, workers);
    }

    if normals {
        compute_normals(&mesh.pos, &mesh.triangles, &mut mesh.normals);
        super::mesh::weld_normals(&mesh.seams, &mut mesh.normals);
    }
    let t3 = Instant::now();
    (
        (t1 - t0).as_secs_f64() * 1e3,
        (t2 - t1).as_secs_f64() * 1e3,
        (t3 - t2).as_secs_f64() * 1e3,
    )
}
