//! The viewer's state and its behaviour, apart from widgets and the GPU: the open document,
//! the frame cache and timeline, the camera, debug views, painting and recording.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::present::scene_camera;
use crate::render::Camera;
use crate::scene::EllipsoidView;
use crate::sim::{seek, Behaviour, FrameCache, FrameStats};
use crate::view::{
    heat, Brush, Document, JointEdit, OrbitCamera, Playback, Reload, Shading, Stroke,
};
use glam::Vec3;

/// Most memory the frame cache may hold.
const CACHE_BYTES: usize = 1 << 30;
/// Frames in the default playback range (ten seconds at 60 Hz).
const DEFAULT_RANGE: u64 = 600;
/// How often the open scene's files are checked for changes, seconds.
const POLL_SECONDS: f64 = 0.5;

/// A garment's behaviour, as the inspector offers it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GarmentMode {
    /// Every vertex sticky.
    Sticky,
    /// Every vertex free.
    Free,
    /// Per vertex, from the scene's groups and maps or from painting.
    Mixed,
}

/// Exponentially smoothed milliseconds of each stage, for the timing panel.
#[derive(Clone, Debug, Default)]
pub struct Timings {
    pub pose: f64,
    pub geometric: f64,
    pub springs: f64,
    pub projection: f64,
    pub face: f64,
    pub upload: f64,
    pub draw: f64,
    pub ui: f64,
    /// Per mesh, all three steps.
    pub meshes: Vec<f64>,
    /// Frames per second of the window.
    pub fps: f64,
}

fn smooth(old: &mut f64, new: f64) {
    *old = if *old == 0.0 {
        new
    } else {
        *old * 0.9 + new * 0.1
    };
}

impl Timings {
    pub fn sim(&mut self, s: &FrameStats, meshes: &[f64]) {
        smooth(&mut self.pose, s.times.pose_ms);
        smooth(&mut self.geometric, s.times.geometric_ms);
        smooth(&mut self.springs, s.times.springs_ms);
        smooth(&mut self.projection, s.times.projection_ms);
        smooth(&mut self.face, s.times.face_ms);
        self.meshes.resize(meshes.len(), 0.0);
        for (a, &b) in self.meshes.iter_mut().zip(meshes) {
            smooth(a, b);
        }
    }

    pub fn render(&mut self, upload: f64, draw: f64, ui: f64) {
        smooth(&mut self.upload, upload);
        smooth(&mut self.draw, draw);
        smooth(&mut self.ui, ui);
    }

    pub fn frame_interval(&mut self, secs: f64) {
        if secs > 0.0 {
            smooth(&mut self.fps, 1.0 / secs);
        }
    }
}

/// Painting state.
pub struct Paint {
    /// Whether left-drag in the view paints (instead of orbiting).
    pub enabled: bool,
    pub brush: Brush,
    pub stroke: Option<Stroke>,
    /// Point of the selected mesh under the cursor.
    pub hover: Option<Vec3>,
}

/// A recording in progress: one frame per redraw.
pub struct Recording {
    pub recorder: crate::dump::Recorder,
    pub end: u64,
    /// Image size, fixed for the whole recording (the view's size when it started).
    pub size: (u32, u32),
}

/// A message in the status bar.
pub struct Status {
    pub text: String,
    pub error: bool,
    pub at: Instant,
}

/// Everything the viewer shows and edits.
pub struct Viewer {
    pub doc: Document,
    pub cache: FrameCache,
    pub playback: Playback,
    pub orbit: OrbitCamera,
    /// Keep the pivot's offset to the walking character.
    pub follow: bool,
    /// Mesh shown in the inspector and painted on.
    pub selected: usize,
    pub visible: Vec<bool>,
    pub ellipsoids: EllipsoidView,
    pub springs: bool,
    pub particles: bool,
    pub skeleton: bool,
    pub shading: Shading,
    pub modes: Vec<GarmentMode>,
    /// Per mesh, the per-vertex map the Mixed mode uses.
    pub mixed: Vec<Vec<Behaviour>>,
    pub paint: Paint,
    pub timings: Timings,
    /// What the timing panel shows: `timings` sampled a few times a second, so the numbers
    /// can be read (and their text is not laid out anew every frame).
    pub shown_timings: Timings,
    shown_at: Instant,
    pub status: Option<Status>,
    pub recording: Option<Recording>,
    /// The error of the last scene that failed to open (the current one stays).
    pub open_error: Option<String>,
    pub open_path: String,
    pub export_dir: String,
    pub record_dir: String,
    /// Where Export writes the playback range's meshes, and in which format.
    pub anim_dir: String,
    pub anim_format: crate::export::ExportFormat,
    /// The scene was replaced: the renderer must be rebuilt for its meshes.
    pub scene_changed: bool,
    /// A full-window screenshot is wanted at this path.
    pub screenshot: Option<PathBuf>,
    /// Size of the 3D view in physical pixels.
    pub view_px: (u32, u32),
    /// The 3D view's origin in the window, physical pixels.
    pub view_origin: (f32, f32),
    /// Frames simulated in the last seek (0 when it came from the cache).
    pub last_simulated: u64,
    pub frames_drawn: u64,
    last_poll: Instant,
    /// Face panel: draw feature points and muscles, and label the points.
    pub face_overlays: bool,
    pub face_labels: bool,
    /// Face panel: the sentence to speak and a track file to load.
    pub speech_text: String,
    pub track_path: String,
    /// Frames a second of a track folder of `.pts` frames.
    pub track_fps: f32,
    /// The motion file field of the Motion panel.
    pub motion_path: String,
    /// The joint editor, for a scene `drape fit` wrote.
    pub joint_edit: Option<JointEdit>,
    /// Whether the world shows the character at rest for the joint editor (anything that
    /// poses it again clears this).
    rest_shown: bool,
}

impl Viewer {
    pub fn new(doc: Document) -> Self {
        let camera = scene_camera(&doc.scene.file, &doc.scene.world);
        let mut v = Self {
            cache: FrameCache::new(&doc.scene.world, CACHE_BYTES),
            playback: Playback::new(DEFAULT_RANGE),
            orbit: OrbitCamera::from_camera(&camera),
            follow: doc.scene.file.camera.follow,
            selected: 0,
            visible: Vec::new(),
            ellipsoids: doc.scene.file.render.ellipsoids,
            springs: doc.scene.file.render.springs,
            particles: doc.scene.file.render.particles,
            skeleton: false,
            shading: Shading::Material,
            modes: Vec::new(),
            mixed: Vec::new(),
            paint: Paint {
                enabled: false,
                brush: Brush::default(),
                stroke: None,
                hover: None,
            },
            timings: Timings::default(),
            shown_timings: Timings::default(),
            shown_at: Instant::now(),
            status: None,
            recording: None,
            open_error: None,
            open_path: String::new(),
            export_dir: "drape-scene".into(),
            record_dir: "drape-record".into(),
            anim_dir: "drape-export".into(),
            anim_format: crate::export::ExportFormat::Pc2,
            scene_changed: true,
            screenshot: None,
            view_px: (1, 1),
            view_origin: (0.0, 0.0),
            last_simulated: 0,
            frames_drawn: 0,
            last_poll: Instant::now(),
            face_overlays: false,
            face_labels: false,
            speech_text: "Hello! I am Drape, and I can talk.".into(),
            track_path: String::new(),
            track_fps: 30.0,
            motion_path: String::new(),
            joint_edit: None,
            rest_shown: false,
            doc,
        };
        v.adopt_scene();
        // The pivot is kept relative to the character's start so `follow` can add its travel.
        v.orbit.pivot -= v.follow_offset();
        v
    }

    /// Per-mesh view state for a newly loaded scene.
    fn adopt_scene(&mut self) {
        let scene = &self.doc.scene;
        self.visible = scene
            .file
            .character
            .meshes
            .iter()
            .map(|m| m.visible)
            .collect();
        self.mixed = scene
            .world
            .meshes
            .iter()
            .map(|m| m.requested.clone())
            .collect();
        self.modes = scene
            .world
            .meshes
            .iter()
            .map(|m| {
                if m.requested.iter().all(|&b| b == Behaviour::Sticky) {
                    GarmentMode::Sticky
                } else if m.requested.iter().all(|&b| b == Behaviour::Free) {
                    GarmentMode::Free
                } else {
                    GarmentMode::Mixed
                }
            })
            .collect();
        self.selected = self
            .selected
            .min(scene.world.meshes.len().saturating_sub(1));
        self.cache = FrameCache::new(&scene.world, CACHE_BYTES);
        self.paint.stroke = None;
        self.scene_changed = true;
        // A refit reloads the scene: editing goes on over the new skeleton.
        let editing = self.joint_editing();
        self.joint_edit = JointEdit::for_scene(&self.doc.scene);
        if let Some(e) = &mut self.joint_edit {
            e.enabled = editing;
        }
        self.rest_shown = false;
    }

    /// Whether the joint editor is on: the view shows the character at rest and left drag
    /// moves joints.
    pub fn joint_editing(&self) -> bool {
        self.joint_edit.as_ref().is_some_and(|e| e.enabled)
    }

    /// Turns the joint editor on (the character is shown at rest, playback holds) or off
    /// (the frame on the timeline comes back).
    pub fn set_joint_editing(&mut self, on: bool) {
        let Some(e) = &mut self.joint_edit else {
            return;
        };
        if e.enabled == on {
            return;
        }
        e.enabled = on;
        e.grabbed = None;
        if on {
            self.playback.playing = false;
            self.paint.enabled = false;
            self.show_rest();
        } else {
            let frame = self.playback.frame;
            let world = &mut self.doc.scene.world;
            world.reset();
            self.last_simulated = seek(world, &mut self.cache, frame);
            self.rest_shown = false;
        }
    }

    fn show_rest(&mut self) {
        self.doc.scene.world.show_rest();
        self.rest_shown = true;
    }

    /// Fits the ellipsoids again to the joints as the editor has them and writes the
    /// skeleton, the skin's map and the joint file into the fit's folder (the scene and the
    /// walk stay as they are), then loads the scene again.
    pub fn refit_joints(&mut self) {
        use crate::scene::fit::{refit_body_file, write_refit, FitRequest};
        let Some(e) = &self.joint_edit else {
            return;
        };
        let req = FitRequest {
            body: &e.body,
            skeleton: None,
            transform: e.transform.clone(),
        };
        let outcome = match refit_body_file(&crate::scene::FsSource, &req, &e.joints) {
            Ok(o) => o,
            Err(err) => {
                self.say(format!("cannot refit: {err}"), true);
                return;
            }
        };
        if let Err(err) = write_refit(&e.dir, &outcome) {
            self.say(format!("cannot refit: {err}"), true);
            return;
        }
        let dir = e.dir.clone();
        match self.doc.reload() {
            Ok(()) => {
                let frame = self.playback.frame;
                self.adopt_scene();
                self.goto(frame);
                self.say(
                    format!(
                        "refitted {} ellipsoids to the joints ({:.0}% of the skin within 1 cm); skeleton, skin map and joints written in {}",
                        outcome.fit.ellipsoids.len(),
                        outcome.fit.within_1cm * 100.0,
                        dir.display()
                    ),
                    false,
                );
            }
            Err(err) => self.say(
                format!("refitted, but the scene does not load: {err}"),
                true,
            ),
        }
    }

    pub fn say(&mut self, text: impl Into<String>, error: bool) {
        let text = text.into();
        if error {
            eprintln!("drape: {text}");
        }
        self.status = Some(Status {
            text,
            error,
            at: Instant::now(),
        });
    }

    /// Character travel to add to the orbit pivot when following; otherwise what keeps a
    /// fixed pivot fixed in the scene as the world's origin follows the character.
    pub fn follow_offset(&self) -> Vec3 {
        if !self.follow {
            return crate::present::origin_shift(&self.doc.scene.world);
        }
        crate::present::follow_shift(&self.doc.scene.world)
    }

    pub fn camera(&self) -> Camera {
        self.orbit.camera(self.follow_offset())
    }

    /// Plays a motion file (BVH, glTF or a Drape clip) on the current character; on failure
    /// the clip playing stays and the error is shown.
    pub fn play_motion(&mut self, path: &Path) {
        match self.doc.play_motion(path) {
            Ok(()) => {
                self.adopt_scene();
                // The timeline covers one play of the clip, at least the usual ten seconds.
                let w = &self.doc.scene.world;
                let frames = (f64::from(w.clip.duration())
                    / f64::from(w.clip_speed)
                    / f64::from(w.solver.frame_dt))
                .ceil() as u64;
                self.playback.set_range(0, frames.max(DEFAULT_RANGE));
                self.playback.set_frame(0);
                self.goto(0);
                let w = self.doc.scene.warnings.len();
                self.say(
                    format!(
                        "playing {}{}",
                        path.display(),
                        if w > 0 {
                            format!(" ({w} warnings, see the log)")
                        } else {
                            String::new()
                        }
                    ),
                    false,
                );
            }
            Err(e) => {
                self.open_error = Some(e.to_string());
                self.say(format!("cannot play: {e}"), true);
            }
        }
    }

    /// Opens another scene, or plays a motion file (BVH, glTF) on the current character;
    /// on failure the current scene stays and the error is shown.
    pub fn open(&mut self, path: &Path) {
        use crate::scene::motion::MotionFormat;
        if MotionFormat::of(path) != MotionFormat::Drape {
            self.play_motion(path);
            return;
        }
        match Document::open(path) {
            Ok(doc) => {
                self.doc = doc;
                self.open_error = None;
                self.adopt_scene();
                self.playback.set_frame(0);
                let cam = scene_camera(&self.doc.scene.file, &self.doc.scene.world);
                self.orbit = OrbitCamera::from_camera(&cam);
                self.follow = self.doc.scene.file.camera.follow;
                self.say(format!("opened {}", path.display()), false);
            }
            Err(e) => {
                self.open_error = Some(e.to_string());
                self.say(format!("cannot open: {e}"), true);
            }
        }
    }

    /// Fits the skeleton and its ellipsoids to a body mesh as `drape fit` does (the body as
    /// its file has it: metres, Y up), writes the files into `NAME-fit/` beside it and opens
    /// the scene they make. A folder that already holds a fit is not overwritten.
    pub fn fit_body(&mut self, body: &Path) {
        use crate::scene::fit::{fit_body_file, write_fitted, FitRequest};
        let outcome = match fit_body_file(
            &crate::scene::FsSource,
            &FitRequest {
                body,
                skeleton: None,
                transform: Default::default(),
            },
        ) {
            Ok(o) => o,
            Err(e) => {
                self.open_error = Some(e.to_string());
                self.say(format!("cannot fit: {e}"), true);
                return;
            }
        };
        let stem = body
            .file_stem()
            .map_or_else(|| "body".into(), |s| s.to_string_lossy().into_owned());
        let dir = body.with_file_name(format!("{stem}-fit"));
        match write_fitted(&dir, &outcome, body, false) {
            Ok(_) => {
                self.open(&dir.join("scene.ron"));
                if self.open_error.is_none() {
                    self.say(
                        format!(
                            "fitted {} ellipsoids to {} ({:.0}% of the skin within 1 cm); files in {}",
                            outcome.fit.ellipsoids.len(),
                            body.display(),
                            outcome.fit.within_1cm * 100.0,
                            dir.display()
                        ),
                        false,
                    );
                }
            }
            Err(e) => {
                self.open_error = Some(e.to_string());
                self.say(format!("cannot fit: {e}"), true);
            }
        }
    }

    /// Per-redraw work: reload on change, advance playback and bring the world to the
    /// frame shown.
    pub fn tick(&mut self, dt: f64) {
        if self.shown_at.elapsed().as_secs_f64() >= 0.25 {
            self.shown_at = Instant::now();
            self.shown_timings = self.timings.clone();
        }
        if self.last_poll.elapsed().as_secs_f64() >= POLL_SECONDS {
            self.last_poll = Instant::now();
            match self.doc.poll() {
                Reload::Unchanged => {}
                Reload::Reloaded => {
                    let frame = self.playback.frame;
                    self.adopt_scene();
                    self.goto(frame);
                    self.say(format!("reloaded {}", self.doc.path().display()), false);
                }
                Reload::Failed => {
                    let e = self
                        .doc
                        .error
                        .as_ref()
                        .map(|e| e.to_string())
                        .unwrap_or_default();
                    self.say(
                        format!("reload failed, keeping the last good scene: {e}"),
                        true,
                    );
                }
            }
        }
        if self.recording.is_some() {
            return;
        }
        if self.joint_editing() {
            if !self.rest_shown {
                self.show_rest();
            }
            return;
        }
        let frame = self
            .playback
            .advance(dt, self.doc.scene.world.solver.frame_dt);
        self.goto(frame);
    }

    /// Shows `frame`: from the cache, or simulated up to it.
    pub fn goto(&mut self, frame: u64) {
        self.playback.set_frame(frame);
        if self.joint_editing() {
            // The world stands at rest; the frame is shown when editing ends.
            return;
        }
        let world = &mut self.doc.scene.world;
        if self.cache.is_empty() && world.frame == 0 {
            self.cache.store(world);
        }
        if world.frame == frame {
            return;
        }
        // Playing forward a few frames past the cache: step here, so each frame's stage
        // times reach the timing panel. Anything else (scrubbing, jumps) goes through seek.
        let ahead = frame.saturating_sub(world.frame);
        let continues = world.frame + 1 >= self.cache.len() as u64;
        let simulated = if frame > world.frame
            && ahead <= crate::view::playback::MAX_FRAMES_PER_ADVANCE
            && continues
            && !self.cache.contains(frame)
        {
            while world.frame < frame {
                let s = world.step();
                self.cache.store(world);
                self.timings.sim(&s, &world.mesh_ms);
            }
            ahead
        } else {
            seek(world, &mut self.cache, frame)
        };
        self.last_simulated = simulated;
    }

    /// A parameter changed at the current frame: later cached frames are stale.
    pub fn invalidate(&mut self) {
        self.cache.invalidate_after(self.doc.scene.world.frame);
    }

    /// Applies mesh `k`'s mode (and its per-vertex map when mixed) to the simulation.
    pub fn apply_mode(&mut self, k: usize) {
        let Some(m) = self.doc.scene.world.meshes.get_mut(k) else {
            return;
        };
        let map = match self.modes[k] {
            GarmentMode::Sticky => vec![Behaviour::Sticky; m.len()],
            GarmentMode::Free => vec![Behaviour::Free; m.len()],
            GarmentMode::Mixed => self.mixed[k].clone(),
        };
        let params = m.params.clone();
        self.doc.scene.world.reconfigure_mesh(k, &params, &map);
        self.invalidate();
    }

    /// Paints under the cursor ray on the selected mesh; returns whether the ray hit it.
    pub fn paint_at(&mut self, origin: Vec3, dir: Vec3, dab: bool) -> bool {
        let k = self.selected;
        let Some(m) = self.doc.scene.world.meshes.get(k) else {
            return false;
        };
        let hit = crate::view::pick(&m.pos, &m.triangles, origin, dir);
        self.paint.hover = hit.map(|(_, p)| p);
        let Some((_, p)) = hit else {
            return false;
        };
        if dab {
            let stroke = self
                .paint
                .stroke
                .get_or_insert_with(|| Stroke::new(m.len()));
            let changed = stroke.dab(&self.paint.brush, p, &m.pos, &mut self.mixed[k]);
            if changed > 0 {
                self.modes[k] = GarmentMode::Mixed;
                self.apply_mode(k);
            }
        }
        true
    }

    /// Frames the character: every visible mesh.
    pub fn frame_all(&mut self) {
        let world = &self.doc.scene.world;
        let meshes = world
            .meshes
            .iter()
            .zip(&self.visible)
            .filter(|(_, v)| **v)
            .map(|(m, _)| m);
        if let Some((lo, hi)) = heat::bounds(meshes) {
            let aspect = self.view_px.0 as f32 / self.view_px.1.max(1) as f32;
            self.orbit.frame(lo.into(), hi.into(), aspect);
            self.orbit.pivot -= self.follow_offset();
        }
    }

    /// Starts recording the playback range into `record_dir`.
    pub fn start_recording(&mut self) {
        self.set_joint_editing(false);
        let start = self.playback.start;
        let end = self.playback.end;
        let dir = PathBuf::from(&self.record_dir);
        match crate::dump::Recorder::new(&dir, (end - start) as u32) {
            Ok(mut recorder) => {
                // Frames start+1..=end are written.
                recorder.set_audio(&self.doc.scene, start + 1, end - start);
                self.playback.playing = false;
                self.goto(start);
                self.recording = Some(Recording {
                    recorder,
                    end,
                    size: self.view_px,
                });
                self.say(
                    format!("recording frames {start}..={end} to {}", dir.display()),
                    false,
                );
            }
            Err(e) => self.say(format!("cannot record: {e}"), true),
        }
    }

    /// Writes the playback range's meshes into `anim_dir` as `anim_format`, as
    /// `drape export` does, and comes back to the frame shown.
    pub fn export_animation(&mut self) {
        self.set_joint_editing(false);
        let (start, end) = (
            self.playback.start,
            self.playback.end.max(self.playback.start),
        );
        let shown = self.doc.scene.world.frame;
        let dir = PathBuf::from(&self.anim_dir);
        let count = u32::try_from(end - start + 1).unwrap_or(u32::MAX);
        let result = match crate::export::Exporter::new(
            &self.doc.scene,
            &dir,
            self.anim_format,
            count,
            start,
        ) {
            Ok(mut exporter) => {
                let mut result = Ok(());
                for f in start..=end {
                    self.goto(f);
                    result = exporter.record(&self.doc.scene, &self.doc.scene.world);
                    if result.is_err() {
                        break;
                    }
                }
                result.and_then(|()| exporter.finish())
            }
            Err(e) => Err(e),
        };
        self.goto(shown);
        match result {
            Ok(files) => self.say(
                format!(
                    "exported frames {start}..={end} ({} files) to {}",
                    files.len(),
                    dir.display()
                ),
                false,
            ),
            Err(e) => self.say(format!("export failed: {e}"), true),
        }
    }

    /// Saves the scene (or exports the built-in one).
    pub fn save(&mut self) {
        self.sync_view_to_file();
        let result = if self.doc.builtin {
            self.doc.export_builtin(Path::new(&self.export_dir))
        } else {
            self.doc.save()
        };
        match result {
            Ok(p) => self.say(
                format!(
                    "saved {} (previous version in {})",
                    p.display(),
                    crate::view::backup_path(&p).display()
                ),
                false,
            ),
            Err(e) => self.say(format!("save failed: {e}"), true),
        }
    }

    /// View settings that belong in the scene file.
    fn sync_view_to_file(&mut self) {
        let file = &mut self.doc.scene.file;
        for (d, &v) in file.character.meshes.iter_mut().zip(&self.visible) {
            d.visible = v;
        }
        file.render.ellipsoids = self.ellipsoids;
        file.render.springs = self.springs;
        file.render.particles = self.particles;
    }
}

impl Viewer {
    /// Writes the contact sheet and stats of the recording in progress.
    pub fn finish_recording(&mut self) {
        if let Some(r) = self.recording.take() {
            let out = r.recorder.out().to_path_buf();
            let n = r.recorder.written();
            match r.recorder.finish() {
                Ok(()) => self.say(format!("recorded {n} frames to {}", out.display()), false),
                Err(e) => self.say(format!("recording failed: {e}"), true),
            }
        }
    }
}

impl Viewer {
    /// Drives the face with a new track: the face is set up again for it (fitted to the
    /// track's first frame) and the simulation restarts from frame 0.
    pub fn set_face_track(&mut self, track: crate::face::Track, what: &str) {
        let Some(model) = self
            .doc
            .scene
            .face
            .as_ref()
            .map(|f| (f.model.clone(), f.params.clone()))
        else {
            self.say("this scene has no face", true);
            return;
        };
        let world = &mut self.doc.scene.world;
        let Some(face) = world.face.as_mut() else {
            return;
        };
        face.sim = crate::face::FaceSim::new(&model.0, model.1, track);
        let frames = face.sim.track.len();
        world.reset();
        self.cache.clear();
        self.playback.set_frame(0);
        self.playback.playing = true;
        self.say(
            format!("the face now plays {what} ({frames} frames)"),
            false,
        );
    }

    /// Speaks `speech_text` with the current speaker's neutral face.
    pub fn speak(&mut self) {
        let Some(f) = self.doc.scene.world.face.as_ref() else {
            self.say("this scene has no face", true);
            return;
        };
        // The speaker's neutral face: the current track's first frame, completed by the
        // fitted rest positions for points the track does not carry.
        let neutral: Vec<(crate::face::fdp::FpId, Vec3)> = f
            .sim
            .points
            .iter()
            .map(|(id, v)| {
                let p = f
                    .sim
                    .track
                    .position(0, *id)
                    .unwrap_or(f.sim.rest[*v as usize].into());
                (*id, p)
            })
            .collect();
        let track = crate::face::speech::speech_track(
            &self.speech_text,
            &neutral,
            f.sim.jaw_pivot,
            f.sim.jaw_axis,
            60.0,
        );
        let text = self.speech_text.clone();
        self.set_face_track(track, &format!("\"{text}\""));
    }

    /// Loads a track file for the face; errors go to the status line.
    pub fn load_track(&mut self) {
        let path = PathBuf::from(&self.track_path);
        let neutral = self
            .doc
            .scene
            .face
            .as_ref()
            .map(|f| f.model.neutral())
            .unwrap_or_default();
        let fitted = self
            .doc
            .scene
            .face
            .as_ref()
            .filter(|f| f.fitted)
            .map(|f| f.model.neutral_with_pupils());
        // A folder's frames take the rate beside the path; a file gives its own.
        let folder = path.is_dir().then_some(self.track_fps);
        let result = crate::scene::landmarks::load_track_from(
            &crate::scene::FsSource,
            &path,
            &neutral,
            60.0,
            folder,
        )
        .map(|(t, _, _, _)| match &fitted {
            Some(points) => crate::face::landmarks::retarget(&t, points),
            None => t,
        })
        .map_err(|e| e.to_string());
        match result {
            Ok(track) => self.set_face_track(track, &path.display().to_string()),
            Err(e) => self.say(e, true),
        }
    }
}
