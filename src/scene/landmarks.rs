//! Face tracks from real trackers, read and made into the face's feature-point track
//! ([`crate::face::landmarks`] does the conversion):
//!
//! - **OpenFace 2.0** `FeatureExtraction` CSV: a header of column names (a space after each
//!   comma), then a row per frame. Read: `timestamp` (seconds), `success` and
//!   `confidence` (a frame with success 0 or confidence under [`MIN_CONFIDENCE`] is lost
//!   and bridged), `face_id` (only the first row's face is read), and the 68 landmarks,
//!   `X_i, Y_i, Z_i` (3D, millimetres, camera space: x right, y down, z away from the
//!   camera) or, without them, `x_i, y_i` (2D, pixels). Every other column is skipped.
//! - **MediaPipe** Face Landmarker, one row per frame: a time column (`timestamp_ms`,
//!   `timestamp` in seconds, or `frame` with a `# fps: N` line), `x_i, y_i, z_i` for the 468
//!   face points (and the iris points up to 477, all or none), normalised to the image (x
//!   right, y down, z depth at the scale of x, smaller nearer the camera), the image's size
//!   (`image_width` and `image_height` columns or a `# image: WIDTHxHEIGHT` line), and
//!   optionally `presence` (under [`MIN_PRESENCE`] the frame is lost). A row whose landmark
//!   fields are empty is a lost frame.
//! - **iBUG `.pts`** (one file, one frame: a neutral face): `version: 1`, `n_points: 68`, then
//!   `{`, 68 lines of `x y` (pixels, y down) or `x y z`, and `}`.
//! - **A folder of `.pts` files**, one a frame, as 300-VW ships a video's `annot` folder
//!   (`000001.pts`, `000002.pts`, …), at a frame rate the scene gives (`track_fps`). A file's
//!   frame is the number its name ends with; a number missing from the run is a dropped frame
//!   (bridged). Names without numbers are taken in name order, one frame each. Files of
//!   other kinds in the folder are skipped.
//! - Drape's own CSV (`frame,fp,x,y,z`, see [`super::face::parse_track`]).
//!
//! Every count is bounded before it is stored: [`MAX_COLUMNS`] columns, the kept landmark
//! positions within [`MAX_POSITIONS`], and the track, resampled, within
//! [`super::face::MAX_FRAMES`].

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use glam::Vec3;

use super::face::{fields_into, shown, MAX_FRAMES};
use super::{AssetSource, LoadError};
use crate::face::fdp::FpId;
use crate::face::landmarks::{to_track, LandmarkTrack, Layout, TrackOptions};
use crate::face::Track;

/// OpenFace frames under this confidence are lost (bridged by interpolation).
pub const MIN_CONFIDENCE: f64 = 0.7;
/// MediaPipe frames under this presence score are lost.
pub const MIN_PRESENCE: f64 = 0.5;
/// The most columns a tracker CSV may have (OpenFace writes about 710).
pub const MAX_COLUMNS: usize = 4096;
/// The most landmark positions a track may keep (frames × kept landmarks): 400 MB.
pub const MAX_POSITIONS: usize = 1 << 25;
/// The largest magnitude of a raw coordinate (pixels, millimetres or normalised).
const MAX_RAW: f64 = 1e7;

/// A track file's format.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TrackFormat {
    Drape,
    OpenFace,
    MediaPipe,
    Pts,
    PtsFrames,
}

impl TrackFormat {
    /// What the file is, from its extension and its header line.
    pub fn of(path: &Path, text: &str) -> Self {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        if ext == "pts" {
            return TrackFormat::Pts;
        }
        let header = text
            .lines()
            .map(str::trim)
            .find(|l| !l.is_empty() && !l.starts_with('#'))
            .unwrap_or("");
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let has = |n: &str| names.contains(&n);
        if has("fp") {
            TrackFormat::Drape
        } else if has("X_0") || (has("x_0") && (has("success") || has("confidence"))) {
            TrackFormat::OpenFace
        } else if has("x_0") && has("z_0") {
            TrackFormat::MediaPipe
        } else {
            // Its parser says what a track must look like.
            TrackFormat::Drape
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            TrackFormat::Drape => "Drape track",
            TrackFormat::OpenFace => "OpenFace track",
            TrackFormat::MediaPipe => "MediaPipe track",
            TrackFormat::Pts => "iBUG .pts landmarks",
            TrackFormat::PtsFrames => "iBUG .pts frames",
        }
    }
}

/// A track file of any format, as the face plays it: feature points in the mask's face
/// space at `fps` frames a second. `neutral` is the mask's neutral feature points (a
/// tracker's landmarks are put onto it). Returns the track, the format and warnings.
pub fn load_track(
    path: &Path,
    text: &str,
    neutral: &[(FpId, Vec3)],
    fps: f32,
) -> Result<(Track, TrackFormat, Vec<LoadError>), LoadError> {
    let format = TrackFormat::of(path, text);
    let mut warnings = Vec::new();
    let lt = match format {
        TrackFormat::Drape => {
            return Ok((super::face::parse_track(path, text, fps)?, format, warnings))
        }
        TrackFormat::OpenFace => parse_openface(path, text, &mut warnings)?,
        TrackFormat::MediaPipe => parse_mediapipe(path, text)?,
        // `of` never names a folder; a file is one frame.
        TrackFormat::Pts | TrackFormat::PtsFrames => parse_pts(path, text)?,
    };
    let track = landmarks_to_track(path, &lt, neutral, fps)?;
    Ok((track, format, warnings))
}

/// A tracker's landmarks as the face's track at `fps`, refused when too long or when no
/// frame holds a face.
fn landmarks_to_track(
    path: &Path,
    lt: &LandmarkTrack,
    neutral: &[(FpId, Vec3)],
    fps: f32,
) -> Result<Track, LoadError> {
    let (t0, t1) = (lt.times[0], lt.times[lt.times.len() - 1]);
    if (t1 - t0) * f64::from(fps) >= MAX_FRAMES as f64 {
        return Err(LoadError::file(
            path,
            format!(
                "the track lasts {:.0} s: expected at most {MAX_FRAMES} frames at {fps} Hz",
                t1 - t0
            ),
        ));
    }
    let options = TrackOptions {
        fps,
        ..Default::default()
    };
    let lost = lt.valid.iter().filter(|v| !**v).count();
    let track = to_track(lt, neutral, &options).ok_or_else(|| {
        LoadError::file(
            path,
            if lost == lt.valid.len() {
                "no frame found the face (every frame is lost: success 0, confidence or presence too low, or no landmarks): expected a track of a face".to_string()
            } else {
                "the eye corners and nose of the first good frame lie in one place: expected a face's landmarks".to_string()
            },
        )
    })?;
    if lost > 0 {
        log::info!(
            "{}: {lost} of {} frames lost by the tracker, bridged",
            path.display(),
            lt.valid.len()
        );
    }
    Ok(track)
}

/// The most `.pts` files a folder track may hold (a frame each).
pub const MAX_PTS_FILES: usize = MAX_FRAMES;

/// A track at `path`, a file of any format or a folder of `.pts` frames, read through
/// `src`. `frames_fps` is the rate of a folder's frames (a file gives its own times, so it
/// must be `None` for one). Returns the track, the format, warnings and the files read.
pub fn load_track_from(
    src: &dyn AssetSource,
    path: &Path,
    neutral: &[(FpId, Vec3)],
    fps: f32,
    frames_fps: Option<f32>,
) -> Result<(Track, TrackFormat, Vec<LoadError>, Vec<PathBuf>), LoadError> {
    if let Some(entries) = src.list(path)? {
        let Some(rate) = frames_fps else {
            return Err(LoadError::file(
                path,
                "is a folder: expected a track file, or a folder of .pts frames with its frame rate (`track_fps` in the scene)",
            ));
        };
        let (lt, files) = read_pts_frames(src, path, &entries, f64::from(rate))?;
        let track = landmarks_to_track(path, &lt, neutral, fps)?;
        return Ok((track, TrackFormat::PtsFrames, Vec::new(), files));
    }
    if frames_fps.is_some() {
        return Err(LoadError::file(
            path,
            "is a file, which gives its own times: `track_fps` is only for a folder of .pts frames",
        ));
    }
    let text = src.read(path)?;
    let (track, format, warnings) = load_track(path, &text, neutral, fps)?;
    Ok((track, format, warnings, vec![path.to_path_buf()]))
}

/// The number a file's name ends with (`000123.pts`, `frame_12.pts`), if it has one.
fn frame_number(path: &Path) -> Option<u64> {
    let stem = path.file_stem()?.to_str()?;
    let digits = stem.len() - stem.trim_end_matches(|c: char| c.is_ascii_digit()).len();
    // More digits than a u64 holds is not a frame number.
    stem[stem.len() - digits..].parse().ok()
}

/// Reads a folder's `.pts` files as frames at `fps` (see the module docs).
pub fn read_pts_frames(
    src: &dyn AssetSource,
    folder: &Path,
    entries: &[PathBuf],
    fps: f64,
) -> Result<(LandmarkTrack, Vec<PathBuf>), LoadError> {
    let mut files: Vec<&PathBuf> = entries
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("pts")))
        .collect();
    if files.is_empty() {
        return Err(LoadError::file(
            folder,
            format!(
                "holds no .pts files ({} other entries): expected a folder of iBUG .pts frames",
                entries.len()
            ),
        ));
    }
    if files.len() > MAX_PTS_FILES {
        return Err(LoadError::file(
            folder,
            format!(
                "holds {} .pts files: expected at most {MAX_PTS_FILES} frames",
                files.len()
            ),
        ));
    }
    let numbers: Option<Vec<u64>> = files.iter().map(|p| frame_number(p)).collect();
    let times: Vec<f64> = match numbers {
        Some(mut n) => {
            // Numbered frames: in number order, a missing number a dropped frame.
            let mut order: Vec<usize> = (0..files.len()).collect();
            order.sort_by_key(|&k| n[k]);
            files = order.iter().map(|&k| files[k]).collect();
            n = order.iter().map(|&k| n[k]).collect();
            if let Some(w) = n.windows(2).position(|w| w[0] == w[1]) {
                return Err(LoadError::file(
                    files[w + 1],
                    format!(
                        "is frame {} as `{}` is: expected one file a frame",
                        n[w],
                        files[w].display()
                    ),
                ));
            }
            n.iter().map(|&k| (k - n[0]) as f64 / fps).collect()
        }
        None => {
            files.sort();
            (0..files.len()).map(|k| k as f64 / fps).collect()
        }
    };
    let layout = Layout::Ibug68;
    let kept = layout.used(68);
    let mut frames = Vec::with_capacity(files.len());
    let mut first_three = None;
    for p in &files {
        let text = src.read(p)?;
        let (points, three, first) = read_pts(p, &text)?;
        match first_three {
            None => first_three = Some(three),
            Some(t) if t != three => {
                return Err(LoadError::at(
                    p,
                    first,
                    Some(1),
                    format!(
                        "has {} points but `{}` has {}: expected every frame alike",
                        if three { "3D" } else { "2D" },
                        files[0].display(),
                        if t { "3D" } else { "2D" }
                    ),
                ));
            }
            Some(_) => {}
        }
        // Image space (y down, z away) → the face frame's orientation.
        frames.push(
            kept.iter()
                .map(|&l| {
                    let q = points[l as usize];
                    Vec3::new(q.x, -q.y, -q.z)
                })
                .collect(),
        );
    }
    let valid = vec![true; frames.len()];
    let lt = LandmarkTrack {
        layout,
        count: 68,
        kept,
        times,
        frames,
        valid,
        metric: false,
    };
    Ok((lt, files.into_iter().cloned().collect()))
}

/// A CSV with a header of column names: each name's column, and where the header is.
struct Header<'a> {
    line: usize,
    names: Vec<&'a str>,
    index: HashMap<&'a str, usize>,
}

impl<'a> Header<'a> {
    fn read(path: &Path, text: &'a str, what: &str) -> Result<Self, LoadError> {
        let mut cols = Vec::new();
        for (k, raw) in text.lines().enumerate() {
            let l = raw.trim();
            if l.is_empty() || l.starts_with('#') {
                continue;
            }
            fields_into(raw, Some(','), MAX_COLUMNS + 1, &mut cols);
            if cols.len() > MAX_COLUMNS {
                return Err(LoadError::at(
                    path,
                    k + 1,
                    Some(cols[MAX_COLUMNS].0),
                    format!("more than {MAX_COLUMNS} columns: expected {what}"),
                ));
            }
            let names: Vec<&str> = cols.iter().map(|c| c.1).collect();
            let mut index = HashMap::with_capacity(names.len());
            for (i, (col, n)) in cols.iter().enumerate() {
                if index.insert(*n, i).is_some() {
                    return Err(LoadError::at(
                        path,
                        k + 1,
                        Some(*col),
                        format!("column `{}` appears twice in the header", shown(n)),
                    ));
                }
            }
            return Ok(Self {
                line: k + 1,
                names,
                index,
            });
        }
        Err(LoadError::at(
            path,
            text.lines().count().max(1),
            Some(1),
            format!("no header: expected {what}"),
        ))
    }

    fn get(&self, name: &str) -> Option<usize> {
        self.index.get(name).copied()
    }

    /// The columns `{prefix}{i}` for `i` in `0..n`, all present, or `None` when the first
    /// is missing; a later one missing is an error.
    fn series(&self, path: &Path, prefix: &str, n: usize) -> Result<Option<Vec<usize>>, LoadError> {
        if self.get(&format!("{prefix}0")).is_none() {
            return Ok(None);
        }
        (0..n)
            .map(|i| {
                let name = format!("{prefix}{i}");
                self.get(&name).ok_or_else(|| {
                    LoadError::at(
                        path,
                        self.line,
                        Some(1),
                        format!("the header has `{prefix}0` but no `{name}`: expected the columns `{prefix}0` … `{prefix}{}`", n - 1),
                    )
                })
            })
            .collect::<Result<Vec<_>, _>>()
            .map(Some)
    }
}

/// A data row: its line and its fields (column, text).
type Row<'a> = (usize, Vec<(usize, &'a str)>);

/// The data rows after the header, each checked to have the header's column count.
fn rows<'a>(
    path: &'a Path,
    text: &'a str,
    header: &'a Header<'a>,
) -> impl Iterator<Item = Result<Row<'a>, LoadError>> + 'a {
    text.lines()
        .enumerate()
        .skip(header.line)
        .filter(|(_, raw)| {
            let l = raw.trim();
            !l.is_empty() && !l.starts_with('#')
        })
        .map(move |(k, raw)| {
            let mut cols = Vec::new();
            let n = header.names.len();
            fields_into(raw, Some(','), n + 1, &mut cols);
            if cols.len() != n {
                let found = raw.matches(',').count() + 1;
                let col = cols
                    .get(n)
                    .map_or_else(|| raw.trim_end().chars().count() + 1, |c| c.0);
                return Err(LoadError::at(
                    path,
                    k + 1,
                    Some(col),
                    format!("expected {n} columns, as the header has, found {found}"),
                ));
            }
            Ok((k + 1, cols))
        })
}

/// The number in field `i` of a row, finite and within [`MAX_RAW`].
fn number(
    path: &Path,
    line: usize,
    cols: &[(usize, &str)],
    i: usize,
    name: &str,
) -> Result<f64, LoadError> {
    let (col, s) = cols[i];
    s.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite() && v.abs() <= MAX_RAW)
        .ok_or_else(|| {
            LoadError::at(
                path,
                line,
                Some(col),
                format!(
                    "`{}` in column `{name}`: expected a finite number within ±{MAX_RAW:e}",
                    shown(s)
                ),
            )
        })
}

/// Landmark `l`'s coordinates in a row, from the columns `axes` gives (x, y and, when it has
/// a third list, z; otherwise z is 0).
fn landmark(
    path: &Path,
    line: usize,
    cols: &[(usize, &str)],
    header: &Header,
    axes: &[Vec<usize>; 3],
    l: usize,
) -> Result<[f64; 3], LoadError> {
    let mut out = [0.0; 3];
    for (o, axis) in out.iter_mut().zip(axes) {
        if let Some(&c) = axis.get(l) {
            *o = number(path, line, cols, c, header.names[c])?;
        }
    }
    Ok(out)
}

/// Checks the time of a new frame: after the last one.
fn check_time(
    path: &Path,
    line: usize,
    col: usize,
    t: f64,
    times: &[f64],
) -> Result<(), LoadError> {
    if let Some(&last) = times.last() {
        if t <= last {
            return Err(LoadError::at(
                path,
                line,
                Some(col),
                format!("time {t} s does not come after the previous frame's {last} s: expected the frames in order, each once"),
            ));
        }
    }
    Ok(())
}

/// Checks that one more frame of `kept` positions stays within the bounds.
fn check_size(path: &Path, line: usize, frames: usize, kept: usize) -> Result<(), LoadError> {
    if frames >= MAX_FRAMES || (frames + 1) * kept > MAX_POSITIONS {
        return Err(LoadError::at(
            path,
            line,
            Some(1),
            format!("more than {} frames: expected at most that many (each keeps {kept} landmarks, at most {MAX_POSITIONS} positions in all)", (MAX_POSITIONS / kept.max(1)).min(MAX_FRAMES)),
        ));
    }
    Ok(())
}

/// The track read, refused when it has no frames.
fn finish(lt: LandmarkTrack, path: &Path, text: &str) -> Result<LandmarkTrack, LoadError> {
    if lt.frames.is_empty() {
        return Err(LoadError::at(
            path,
            text.lines().count().max(1),
            Some(1),
            "the track has no frames: expected a row per frame after the header",
        ));
    }
    Ok(lt)
}

/// Reads an OpenFace 2.0 `FeatureExtraction` CSV (see the module docs).
pub fn parse_openface(
    path: &Path,
    text: &str,
    warnings: &mut Vec<LoadError>,
) -> Result<LandmarkTrack, LoadError> {
    const WHAT: &str =
        "OpenFace's header (frame, face_id, timestamp, confidence, success, …, X_0 … Z_67)";
    let header = Header::read(path, text, WHAT)?;
    let layout = Layout::Ibug68;
    let kept = layout.used(68);
    let (axes, metric) = match header.series(path, "X_", 68)? {
        Some(x) => {
            let y = header.series(path, "Y_", 68)?;
            let z = header.series(path, "Z_", 68)?;
            match (y, z) {
                (Some(y), Some(z)) => ([x, y, z], true),
                _ => {
                    return Err(LoadError::at(
                        path,
                        header.line,
                        Some(1),
                        "the header has `X_0` but not `Y_0` and `Z_0`: expected OpenFace's 3D landmarks X_i, Y_i, Z_i",
                    ))
                }
            }
        }
        None => match (header.series(path, "x_", 68)?, header.series(path, "y_", 68)?) {
            (Some(x), Some(y)) => ([x, y, Vec::new()], false),
            _ => {
                return Err(LoadError::at(
                    path,
                    header.line,
                    Some(1),
                    format!("no landmark columns: expected {WHAT}, with the 3D landmarks X_i, Y_i, Z_i or the 2D x_i, y_i"),
                ))
            }
        },
    };
    let Some(time_col) = header.get("timestamp") else {
        return Err(LoadError::at(
            path,
            header.line,
            Some(1),
            format!("no `timestamp` column: expected {WHAT}"),
        ));
    };
    let (success, confidence, face_id) = (
        header.get("success"),
        header.get("confidence"),
        header.get("face_id"),
    );
    let (mut times, mut frames, mut valid) = (Vec::new(), Vec::new(), Vec::new());
    let mut face: Option<f64> = None;
    let mut other_faces = 0usize;
    for row in rows(path, text, &header) {
        let (line, cols) = row?;
        if let Some(f) = face_id {
            let id = number(path, line, &cols, f, "face_id")?;
            match face {
                None => face = Some(id),
                Some(first) if first != id => {
                    other_faces += 1;
                    continue;
                }
                _ => {}
            }
        }
        check_size(path, line, frames.len(), kept.len())?;
        let t = number(path, line, &cols, time_col, "timestamp")?;
        check_time(path, line, cols[time_col].0, t, &times)?;
        let ok_success = match success {
            Some(s) => number(path, line, &cols, s, "success")? != 0.0,
            None => true,
        };
        let ok_conf = match confidence {
            Some(c) => number(path, line, &cols, c, "confidence")? >= MIN_CONFIDENCE,
            None => true,
        };
        let mut frame = Vec::with_capacity(kept.len());
        for &l in &kept {
            let [x, y, z] = landmark(path, line, &cols, &header, &axes, l as usize)?;
            let p = if metric {
                // Camera space (x right, y down, z away), millimetres → face frame, metres.
                Vec3::new(x as f32, -y as f32, -z as f32) * 0.001
            } else {
                Vec3::new(x as f32, -y as f32, 0.0)
            };
            frame.push(p);
        }
        times.push(t);
        frames.push(frame);
        valid.push(ok_success && ok_conf);
    }
    if other_faces > 0 {
        warnings.push(LoadError::file(
            path,
            format!(
                "{other_faces} rows of other faces (face_id other than the first row's {}) were skipped",
                face.unwrap_or(0.0)
            ),
        ));
    }
    let lt = LandmarkTrack {
        layout,
        count: 68,
        kept,
        times,
        frames,
        valid,
        metric,
    };
    finish(lt, path, text)
}

/// Reads a MediaPipe Face Landmarker CSV (see the module docs).
pub fn parse_mediapipe(path: &Path, text: &str) -> Result<LandmarkTrack, LoadError> {
    const WHAT: &str = "a time column (timestamp_ms, timestamp or frame), x_0, y_0, z_0 … x_467, y_467, z_467 (and the irises to 477), and the image size";
    let header = Header::read(path, text, WHAT)?;
    let count = if header.get("x_468").is_some() {
        478
    } else {
        468
    };
    let cols_of = |p: &str| header.series(path, p, count);
    let axes = match (cols_of("x_")?, cols_of("y_")?, cols_of("z_")?) {
        (Some(x), Some(y), Some(z)) => [x, y, z],
        _ => {
            return Err(LoadError::at(
                path,
                header.line,
                Some(1),
                format!("no landmark columns: expected {WHAT}"),
            ))
        }
    };
    // Comments: the image size and the frame rate.
    let mut image: Option<(f64, f64)> = None;
    let mut fps: Option<f64> = None;
    for (k, raw) in text.lines().enumerate().take(header.line) {
        let Some(c) = raw.trim().strip_prefix('#') else {
            continue;
        };
        let c = c.trim();
        let col = raw.len() - raw.trim_start().len() + 1;
        if let Some(v) = c.strip_prefix("image:") {
            let wh = v.trim().split_once(['x', 'X']).and_then(|(w, h)| {
                Some((w.trim().parse::<f64>().ok()?, h.trim().parse::<f64>().ok()?))
            });
            match wh {
                Some((w, h)) if w >= 1.0 && h >= 1.0 && w <= 1e5 && h <= 1e5 => {
                    image = Some((w, h))
                }
                _ => {
                    return Err(LoadError::at(
                        path,
                        k + 1,
                        Some(col),
                        format!(
                        "image size `{}`: expected `# image: WIDTHxHEIGHT` in pixels, 1 to 100000",
                        shown(v.trim())
                    ),
                    ))
                }
            }
        } else if let Some(v) = c.strip_prefix("fps:") {
            match v.trim().parse::<f64>() {
                Ok(f) if (1.0..=1000.0).contains(&f) => fps = Some(f),
                _ => {
                    return Err(LoadError::at(
                        path,
                        k + 1,
                        Some(col),
                        format!(
                            "frame rate `{}`: expected `# fps: N`, 1 to 1000",
                            shown(v.trim())
                        ),
                    ))
                }
            }
        }
    }
    let size_cols = (header.get("image_width"), header.get("image_height"));
    if image.is_none() && size_cols.0.is_none() {
        return Err(LoadError::at(
            path,
            header.line,
            Some(1),
            "no image size: expected `image_width` and `image_height` columns or a `# image: WIDTHxHEIGHT` line before the header (MediaPipe's coordinates are fractions of the image)",
        ));
    }
    enum Clock {
        Ms(usize),
        S(usize),
        Frame(usize, f64),
    }
    let clock = match (header.get("timestamp_ms"), header.get("timestamp"), header.get("frame")) {
        (Some(c), _, _) => Clock::Ms(c),
        (None, Some(c), _) => Clock::S(c),
        (None, None, Some(c)) => match fps {
            Some(f) => Clock::Frame(c, f),
            None => {
                return Err(LoadError::at(
                    path,
                    header.line,
                    Some(1),
                    "a `frame` column but no `# fps: N` line: expected the frame rate before the header, or a timestamp_ms or timestamp column",
                ))
            }
        },
        _ => {
            return Err(LoadError::at(
                path,
                header.line,
                Some(1),
                format!("no time column: expected {WHAT}"),
            ))
        }
    };
    let presence = header
        .get("presence")
        .or_else(|| header.get("face_presence"))
        .or_else(|| header.get("score"));
    let layout = Layout::MediaPipe;
    let kept = layout.used(count);
    let (mut times, mut frames, mut valid) = (Vec::new(), Vec::new(), Vec::new());
    for row in rows(path, text, &header) {
        let (line, cols) = row?;
        check_size(path, line, frames.len(), kept.len())?;
        let (tc, t) = match clock {
            Clock::Ms(c) => (c, number(path, line, &cols, c, "timestamp_ms")? * 1e-3),
            Clock::S(c) => (c, number(path, line, &cols, c, "timestamp")?),
            Clock::Frame(c, f) => (c, number(path, line, &cols, c, "frame")? / f),
        };
        check_time(path, line, cols[tc].0, t, &times)?;
        // No face in this frame: its landmark fields are empty.
        if cols[axes[0][0]].1.is_empty() {
            let last = frames
                .last()
                .cloned()
                .unwrap_or_else(|| vec![Vec3::ZERO; kept.len()]);
            times.push(t);
            frames.push(last);
            valid.push(false);
            continue;
        }
        let (w, h) = match image {
            Some(wh) => wh,
            None => {
                let (Some(wc), Some(hc)) = size_cols else {
                    return Err(LoadError::at(
                        path,
                        header.line,
                        Some(1),
                        "an `image_width` column but no `image_height`",
                    ));
                };
                (
                    number(path, line, &cols, wc, "image_width")?,
                    number(path, line, &cols, hc, "image_height")?,
                )
            }
        };
        let ok = match presence {
            Some(c) => number(path, line, &cols, c, "presence")? >= MIN_PRESENCE,
            None => true,
        };
        let mut frame = Vec::with_capacity(kept.len());
        for &l in &kept {
            let [x, y, z] = landmark(path, line, &cols, &header, &axes, l as usize)?;
            // Image fractions (x right, y down, z away at x's scale) → face frame, pixels.
            frame.push(Vec3::new((x * w) as f32, (-y * h) as f32, (-z * w) as f32));
        }
        times.push(t);
        frames.push(frame);
        valid.push(ok);
    }
    let lt = LandmarkTrack {
        layout,
        count,
        kept,
        times,
        frames,
        valid,
        metric: false,
    };
    finish(lt, path, text)
}

/// Reads an iBUG `.pts` file: one frame (see the module docs).
pub fn parse_pts(path: &Path, text: &str) -> Result<LandmarkTrack, LoadError> {
    let (points, ..) = read_pts(path, text)?;
    let layout = Layout::Ibug68;
    let kept = layout.used(68);
    // Image space (y down, z away) → the face frame's orientation.
    let frame = kept
        .iter()
        .map(|&l| {
            let p = points[l as usize];
            Vec3::new(p.x, -p.y, -p.z)
        })
        .collect();
    Ok(LandmarkTrack {
        layout,
        count: 68,
        kept,
        times: vec![0.0],
        frames: vec![frame],
        valid: vec![true],
        metric: false,
    })
}

/// The 68 points of a `.pts` file as written (z 0 for 2D files), whether they are 3D, and
/// the line of the first.
fn read_pts(path: &Path, text: &str) -> Result<(Vec<Vec3>, bool, usize), LoadError> {
    let mut first = 0;
    let mut three = false;
    let mut n_points: Option<usize> = None;
    let mut open = false;
    let mut closed = false;
    let mut points: Vec<Vec3> = Vec::new();
    let mut last = 1;
    let mut cols = Vec::new();
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        last = line;
        let l = raw.trim();
        if l.is_empty() {
            continue;
        }
        let col = raw.len() - raw.trim_start().len() + 1;
        if closed {
            return Err(LoadError::at(
                path,
                line,
                Some(col),
                format!(
                    "`{}` after the closing `}}`: expected the end of the file",
                    shown(l)
                ),
            ));
        }
        if !open {
            if let Some(v) = l.strip_prefix("version:") {
                if v.trim() != "1" {
                    return Err(LoadError::at(
                        path,
                        line,
                        Some(col),
                        format!("version `{}`: expected `version: 1`", shown(v.trim())),
                    ));
                }
            } else if let Some(v) = l.strip_prefix("n_points:") {
                match v.trim().parse::<usize>() {
                    Ok(68) => n_points = Some(68),
                    _ => {
                        return Err(LoadError::at(
                            path,
                            line,
                            Some(col),
                            format!(
                                "n_points `{}`: expected 68 (the iBUG 68-point layout)",
                                shown(v.trim())
                            ),
                        ));
                    }
                }
            } else if l == "{" {
                if n_points.is_none() {
                    return Err(LoadError::at(path, line, Some(col), "`{` before `n_points: 68`: expected the header `version: 1`, `n_points: 68`"));
                }
                open = true;
            } else {
                return Err(LoadError::at(
                    path,
                    line,
                    Some(col),
                    format!(
                        "`{}`: expected `version: 1`, `n_points: 68` or `{{`",
                        shown(l)
                    ),
                ));
            }
            continue;
        }
        if l == "}" {
            closed = true;
            continue;
        }
        fields_into(raw, None, 4, &mut cols);
        if cols.len() < 2 || cols.len() > 3 {
            return Err(LoadError::at(
                path,
                line,
                Some(cols.get(3).map_or(col, |c| c.0)),
                format!(
                    "expected a point `x y` or `x y z`, found {} numbers",
                    if cols.len() > 3 {
                        "more than 3".to_string()
                    } else {
                        cols.len().to_string()
                    }
                ),
            ));
        }
        if points.len() == 68 {
            return Err(LoadError::at(
                path,
                line,
                Some(col),
                "a 69th point: expected 68 and then `}`",
            ));
        }
        three |= cols.len() == 3;
        if points.is_empty() {
            first = line;
        }
        let mut v = [0.0f32; 3];
        for (i, (c, s)) in cols.iter().enumerate() {
            let x: f64 = s
                .parse()
                .ok()
                .filter(|x: &f64| x.is_finite() && x.abs() <= MAX_RAW)
                .ok_or_else(|| {
                    LoadError::at(
                        path,
                        line,
                        Some(*c),
                        format!(
                            "`{}`: expected a finite number within ±{MAX_RAW:e}",
                            shown(s)
                        ),
                    )
                })?;
            v[i] = x as f32;
        }
        points.push(Vec3::from(v));
    }
    if !closed || points.len() != 68 {
        return Err(LoadError::at(
            path,
            last,
            Some(1),
            format!(
                "the file ends after {} points{}: expected 68 points between `{{` and `}}`",
                points.len(),
                if open { "" } else { " and no `{`" }
            ),
        ));
    }
    Ok((points, three, first))
}

/// Where each part of the 68-point layout starts, by the labels menpo's LJSON files give
/// them (menpo names the parts by the image's left and right: its `left_eyebrow` is the
/// face's right brow, points 17–21).
pub const LJSON_PARTS: [(&str, usize, usize); 9] = [
    ("jaw", 0, 17),
    ("left_eyebrow", 17, 5),
    ("right_eyebrow", 22, 5),
    ("nose", 27, 9),
    ("left_eye", 36, 6),
    ("right_eye", 42, 6),
    ("mouth", 48, 20),
    ("outer_mouth", 48, 12),
    ("inner_mouth", 60, 8),
];

/// A scan's 68 landmarks in the iBUG order, in the scan's coordinates: an iBUG `.pts` file
/// with `x y z` points, a menpo LJSON (version 2: `{"groups": {NAME: {"landmarks":
/// {"points": [[x, y, z], …]}, "labels": [{"label": "mouth", "mask": [indices…]}, …]}}}`,
/// the first group; its points are placed by the labels, not by their order), or a JSON
/// list of 68 `[x, y, z]` in the iBUG order.
pub fn parse_scan_landmarks(path: &Path, text: &str) -> Result<Vec<Vec3>, LoadError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    if ext == "pts" {
        let (points, three, _) = read_pts(path, text)?;
        if !three {
            return Err(LoadError::file(
                path,
                "the points are 2D (x y): expected a scan's landmarks in 3D (x y z)",
            ));
        }
        return Ok(points);
    }
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| {
        super::fit::json_error(
            path,
            &e,
            "expected a menpo LJSON file or a JSON list of 68 [x, y, z]",
        )
    })?;
    let point = |v: &serde_json::Value, what: &str| -> Result<Vec3, LoadError> {
        let near = |m: String| LoadError::near(path, text, &v.to_string(), m);
        let a = v.as_array().filter(|a| a.len() == 3).ok_or_else(|| {
            near(format!(
                "{what} is `{}`: expected [x, y, z]",
                shown(&v.to_string())
            ))
        })?;
        let mut out = [0.0f32; 3];
        for (o, x) in out.iter_mut().zip(a) {
            let f = x
                .as_f64()
                .filter(|f| f.is_finite() && f.abs() <= MAX_RAW)
                .ok_or_else(|| {
                    near(format!(
                        "{what}: `{x}` is not a finite number within ±{MAX_RAW:e}"
                    ))
                })?;
            *o = f as f32;
        }
        Ok(Vec3::from(out))
    };
    if let Some(list) = value.as_array() {
        if list.len() != 68 {
            return Err(LoadError::at(
                path,
                1,
                Some(1),
                format!(
                    "a list of {} points: expected the 68 of the iBUG layout, in its order",
                    list.len()
                ),
            ));
        }
        return list
            .iter()
            .enumerate()
            .map(|(k, v)| point(v, &format!("point {k}")))
            .collect();
    }
    let group = value
        .get("groups")
        .and_then(|g| g.as_object())
        .and_then(|g| g.values().next())
        .ok_or_else(|| {
            LoadError::at(path, 1, Some(1), "no `groups`: expected menpo's LJSON version 2 ({\"groups\": {NAME: {\"landmarks\": {\"points\": …}, \"labels\": …}}}) or a JSON list of 68 [x, y, z]")
        })?;
    let points = group
        .get("landmarks")
        .and_then(|l| l.get("points"))
        .and_then(|p| p.as_array())
        .ok_or_else(|| {
            LoadError::near(
                path,
                text,
                "\"landmarks\"",
                "no `landmarks.points` list in the group: expected [[x, y, z], …]",
            )
        })?;
    if points.len() > super::MAX_JOINTS {
        return Err(LoadError::near(
            path,
            text,
            "\"points\"",
            format!(
                "{} points: expected at most {}",
                points.len(),
                super::MAX_JOINTS
            ),
        ));
    }
    let points: Vec<Vec3> = points
        .iter()
        .enumerate()
        .map(|(k, v)| point(v, &format!("point {k}")))
        .collect::<Result<_, _>>()?;
    let labels = group
        .get("labels")
        .and_then(|l| l.as_array())
        .ok_or_else(|| LoadError::near(path, text, "\"landmarks\"", "no `labels` in the group: expected the parts (jaw, left_eyebrow, …, mouth) with their masks"))?;
    let mut out: Vec<Option<Vec3>> = vec![None; 68];
    for l in labels {
        let name = l.get("label").and_then(|n| n.as_str()).unwrap_or("");
        let Some(&(_, start, len)) = LJSON_PARTS.iter().find(|p| p.0 == name) else {
            continue;
        };
        let mask = l.get("mask").and_then(|m| m.as_array()).ok_or_else(|| {
            LoadError::near(
                path,
                text,
                &format!("\"{name}\""),
                format!("label `{name}` has no `mask` list of point indices"),
            )
        })?;
        if mask.len() != len {
            return Err(LoadError::near(
                path,
                text,
                &format!("\"{name}\""),
                format!("label `{name}` has {} points: expected {len}", mask.len()),
            ));
        }
        for (k, m) in mask.iter().enumerate() {
            let i = m
                .as_u64()
                .map(|i| i as usize)
                .filter(|&i| i < points.len())
                .ok_or_else(|| {
                    LoadError::near(
                        path,
                        text,
                        &format!("\"{name}\""),
                        format!(
                            "label `{name}`: index `{m}` is none of the {} points",
                            points.len()
                        ),
                    )
                })?;
            out[start + k] = Some(points[i]);
        }
    }
    let missing: Vec<String> = out
        .iter()
        .enumerate()
        .filter(|(_, p)| p.is_none())
        .map(|(k, _)| k.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(LoadError::near(path, text, "\"labels\"", format!("the labels leave out points {} of the 68: expected jaw, left_eyebrow, right_eyebrow, nose, left_eye, right_eye and mouth (or outer_mouth and inner_mouth)", missing.join(", "))));
    }
    Ok(out.into_iter().flatten().collect())
}

/// The MPEG-4 feature points of 68 iBUG landmarks (each the mean of its landmarks).
pub fn ibug_feature_points(points: &[Vec3]) -> Vec<(FpId, Vec3)> {
    crate::face::landmarks::IBUG68_POINTS
        .iter()
        .filter(|pm| pm.landmarks.iter().all(|&l| (l as usize) < points.len()))
        .map(|pm| {
            let sum: Vec3 = pm.landmarks.iter().map(|&l| points[l as usize]).sum();
            (pm.fp, sum / pm.landmarks.len() as f32)
        })
        .collect()
}
