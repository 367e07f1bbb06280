//! The scene's motion: a Drape clip, or a BVH or glTF animation retargeted onto the
//! character, with the clip tools (trim, loop, cross-fade) applied.

use std::path::{Path, PathBuf};

use serde::Serialize;

use super::format::{ClipTime, MotionDesc};
use super::gltf_motion::{self, AnimationChoice};
use super::source::{AssetSource, FsSource};
use super::{build_clip, bvh, LoadError};
use crate::rig::retarget::{self, unit_name, RetargetError, RetargetOptions, CLIP_FPS};
use crate::rig::{Body, Clip, SourceMotion, UpAxis};

/// What an imported motion became, for `drape check` and the viewer.
#[derive(Clone, Debug, Serialize)]
pub struct MotionReport {
    /// The motion file.
    pub file: PathBuf,
    /// What was read: `BVH`, or `glTF animation "Walk"`.
    pub format: String,
    /// The file's animations (glTF), by name.
    pub animations: Vec<String>,
    /// Joints in the file.
    pub source_joints: usize,
    /// Frames in the file and its frame rate.
    pub source_frames: usize,
    /// Frames per second of the file.
    pub source_fps: f64,
    /// Source frames played, `start..end`.
    pub played: (usize, usize),
    /// Source joint → character joint, in character joint order.
    pub mapped: Vec<(String, String)>,
    /// Source joints that drive no character joint.
    pub dropped: Vec<String>,
    /// Character joints that keep their rest pose.
    pub undriven: Vec<String>,
    /// The source's unit and how it was found.
    pub unit: String,
    /// The source's up axis and how it was found.
    pub up: String,
    /// Scale of the root travel (character leg length over the source's).
    pub leg_scale: f32,
    /// Turn about the vertical applied to face the character's forward, degrees.
    pub yaw_deg: f32,
    /// Frames each foot (left, right) was held planted.
    pub planted_frames: [usize; 2],
    /// Length of the clip as it plays, seconds (one loop).
    pub duration_s: f32,
}

/// A loaded motion.
#[derive(Clone, Debug)]
pub struct LoadedMotion {
    /// The clip, fitted to the skeleton.
    pub clip: Clip,
    /// For imported files, what the import did.
    pub report: Option<MotionReport>,
    /// Problems that did not stop the load (a frame count that disagrees with the data).
    pub warnings: Vec<LoadError>,
}

/// The kinds of motion file, by extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MotionFormat {
    /// A Drape clip (RON).
    Drape,
    /// BVH motion capture.
    Bvh,
    /// glTF 2.0 (`.gltf` or `.glb`).
    Gltf,
}

impl MotionFormat {
    /// The format a file's extension names; Drape clips for anything else.
    pub fn of(path: &Path) -> Self {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("bvh") => Self::Bvh,
            Some("gltf" | "glb") => Self::Gltf,
            _ => Self::Drape,
        }
    }
}

/// Loads the motion `desc` names (at `clip_path`) for `body`. `scene` is the scene's path
/// and text, for errors that point at the scene's lines.
pub fn load_motion(
    src: &dyn AssetSource,
    (scene_path, scene_text): (&Path, &str),
    desc: &MotionDesc,
    clip_path: &Path,
    body: &Body,
) -> Result<LoadedMotion, LoadError> {
    let refer = |e: LoadError| super::refer(scene_path, scene_text, &desc.clip, e);
    let (source, format, animations, mut warnings) = match MotionFormat::of(clip_path) {
        MotionFormat::Drape => {
            let text = src.read(clip_path).map_err(refer)?;
            let mut clip = build_clip(clip_path, &text, &body.skeleton)?;
            let fps = f64::from(clip.fps);
            let n = clip.frames();
            let first = desc.start.map_or(0, |t| frame_of(t, fps));
            let last = desc.end.map_or(n, |t| frame_of(t, fps));
            if last.min(n) <= first {
                return Err(range_error(scene_path, scene_text, first, last.min(n)));
            }
            clip.trim(first, last);
            if let Some(l) = desc.looping {
                clip.looping = l;
            }
            if clip.looping {
                clip.blend_loop(desc.loop_blend.unwrap_or(0) as usize);
            }
            return Ok(LoadedMotion {
                clip,
                report: None,
                warnings: Vec::new(),
            });
        }
        MotionFormat::Bvh => {
            let text = src.read(clip_path).map_err(refer)?;
            let (m, w) = bvh::parse_bvh(clip_path, &text)?;
            (m, "BVH".to_string(), Vec::new(), w)
        }
        MotionFormat::Gltf => {
            let bytes = src.read_bytes(clip_path).map_err(refer)?;
            let choice = match desc.animation.as_deref() {
                None => AnimationChoice::First,
                Some(a) => match a.parse::<usize>() {
                    Ok(i) => AnimationChoice::Index(i),
                    Err(_) => AnimationChoice::Name(a),
                },
            };
            let g = gltf_motion::load_gltf_motion(src, clip_path, &bytes, choice, CLIP_FPS)?;
            let format = format!("glTF animation \"{}\"", g.animation);
            (g.motion, format, g.animations, g.warnings)
        }
    };
    let opts = options(desc, &source);
    let r = retarget::retarget(&source, body, &opts)
        .map_err(|e| retarget_error(scene_path, scene_text, clip_path, &e))?;
    if r.mapped.len() < 6 {
        warnings.push(LoadError::file(
            clip_path,
            format!(
                "only {} of the character's {} joints could be matched to the file's joints ({}); add a joint_map to the scene's motion",
                r.mapped.len(),
                body.skeleton.len(),
                r.mapped
                    .iter()
                    .map(|m| format!("{} → {}", m.source, m.target))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    let up = match (r.up, r.up_guessed) {
        (UpAxis::Y, true) => "Y (guessed from the skeleton)",
        (UpAxis::Z, true) => "Z (guessed from the skeleton)",
        (UpAxis::Y, false) => "Y",
        (UpAxis::Z, false) => "Z",
    };
    let report = MotionReport {
        file: clip_path.to_path_buf(),
        format,
        animations,
        source_joints: source.joints(),
        source_frames: source.frames(),
        source_fps: source.fps,
        played: r.source_frames,
        mapped: r
            .mapped
            .iter()
            .map(|m| (m.source.clone(), m.target.clone()))
            .collect(),
        dropped: r.dropped.clone(),
        undriven: r.undriven.clone(),
        unit: format!("{} ({})", unit_name(r.metres_per_unit), r.unit_source),
        up: up.to_string(),
        leg_scale: r.leg_scale,
        yaw_deg: r.yaw_deg,
        planted_frames: r.planted_frames,
        duration_s: r.clip.duration(),
    };
    Ok(LoadedMotion {
        clip: r.clip,
        report: Some(report),
        warnings,
    })
}

/// The retargeting options a scene's motion asks for.
fn options(desc: &MotionDesc, source: &SourceMotion) -> RetargetOptions {
    let fps = source.fps;
    RetargetOptions {
        joint_map: desc
            .joint_map
            .iter()
            .map(|(s, t)| (s.clone(), t.clone()))
            .collect(),
        metres_per_unit: desc.units.map(|u| u.metres()),
        up: desc.up,
        root_motion: desc.root_motion,
        yaw_deg: desc.yaw_deg,
        foot_lock: desc.foot_lock,
        rest_frame: desc.rest_frame.map(|f| f as usize),
        frames: match (desc.start, desc.end) {
            (None, None) => None,
            (a, b) => Some((
                a.map_or(0, |t| frame_of(t, fps)),
                b.map_or(usize::MAX, |t| frame_of(t, fps)),
            )),
        },
        looping: desc.looping.unwrap_or(true),
        loop_blend: desc.loop_blend.unwrap_or(6) as usize,
    }
}

/// A clip time as a frame index at `fps`.
fn frame_of(t: ClipTime, fps: f64) -> usize {
    match t {
        ClipTime::Frame(f) => f as usize,
        ClipTime::Seconds(s) => (f64::from(s) * fps).round().max(0.0) as usize,
    }
}

fn range_error(scene_path: &Path, scene_text: &str, first: usize, last: usize) -> LoadError {
    LoadError::near(
        scene_path,
        scene_text,
        "start",
        format!("the motion's start (frame {first}) is not before its end (frame {last}): expected a range with frames in it"),
    )
}

fn retarget_error(
    scene_path: &Path,
    scene_text: &str,
    clip_path: &Path,
    e: &RetargetError,
) -> LoadError {
    match e {
        RetargetError::UnknownSource(name, _) | RetargetError::UnknownTarget(name, _) => {
            LoadError::near(
                scene_path,
                scene_text,
                &format!("\"{name}\""),
                e.to_string(),
            )
        }
        RetargetError::RestFrame(..) => {
            LoadError::near(scene_path, scene_text, "rest_frame", e.to_string())
        }
        RetargetError::NoFrames(..) => {
            LoadError::near(scene_path, scene_text, "start", e.to_string())
        }
        _ => LoadError::file(clip_path, e.to_string()),
    }
}

/// An asset source that reads a motion named on the command line from the file system, and
/// everything else from `base` (the built-in scene's files, say), falling back on the file
/// system for what `base` lacks (a glTF file's buffers beside it).
pub struct WithMotion<'a> {
    /// Where the scene and its other files come from.
    pub base: &'a dyn AssetSource,
    /// The motion file.
    pub motion: PathBuf,
}

impl AssetSource for WithMotion<'_> {
    fn read(&self, path: &Path) -> Result<String, LoadError> {
        if path == self.motion {
            FsSource.read(path)
        } else {
            self.base
                .read(path)
                .or_else(|e| FsSource.read(path).map_err(|_| e))
        }
    }

    fn read_bytes(&self, path: &Path) -> Result<Vec<u8>, LoadError> {
        if path == self.motion {
            FsSource.read_bytes(path)
        } else {
            self.base
                .read_bytes(path)
                .or_else(|e| FsSource.read_bytes(path).map_err(|_| e))
        }
    }

    fn read_image(&self, path: &Path) -> Result<image::RgbaImage, LoadError> {
        self.base.read_image(path)
    }

    fn list(&self, path: &Path) -> Result<Option<Vec<PathBuf>>, LoadError> {
        match self.base.list(path)? {
            Some(files) => Ok(Some(files)),
            None => FsSource.list(path),
        }
    }
}
