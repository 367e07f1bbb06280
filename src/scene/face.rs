//! The face's files: the face description (RON), speech tracks (CSV) and MPEG-4 FAP files,
//! read and checked with file and line in every error, and assembled into a [`FaceModel`].

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::error::LoadError;
use super::source::{self, AssetSource};
use super::{obj, parse_ron};
use crate::face::fdp::{self, Fapu, FpId, FAP_COUNT, FAP_MOTIONS};
use crate::face::{FaceModel, FaceParams, Muscle, Track};
use crate::geometry::{Ellipsoid, TriMesh};

/// A face description: the mask, its feature points, lips, jaw, muscles and ellipsoids.
/// Paths are relative to this file; positions are in face space (origin at the skull's
/// centre, +x the face's left, +y up, +z out of the face; metres).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaceFile {
    /// The mask OBJ.
    pub mask: String,
    /// Eyes, teeth, tongue, mouth and hair, as OBJ groups.
    #[serde(default)]
    pub parts: Option<String>,
    /// Skin texture PNG, mapped by the mask's UVs.
    #[serde(default)]
    pub texture: Option<String>,
    /// Feature point id (`"2.1"`) → mask vertex.
    pub points: Vec<(String, u32)>,
    /// Feature points with no mask vertex (the pupils), at fixed face-space positions.
    #[serde(default)]
    pub fixed_points: Vec<(String, Vec3)>,
    /// Lip vertex → the feature point it follows exactly.
    pub lips: Vec<(u32, String)>,
    /// Vertices carried by the jaw.
    pub jaw_vertices: Vec<u32>,
    /// Vertices joined to the head, which do not move.
    pub border: Vec<u32>,
    /// Pseudo-muscles.
    pub muscles: Vec<MuscleDesc>,
    /// Ellipsoids fixed to the skull.
    pub skull: Vec<FaceEllipsoid>,
    /// Ellipsoids carried by the jaw.
    pub jaw: Vec<FaceEllipsoid>,
    /// Jaw pivot, metres.
    pub jaw_pivot: Vec3,
    /// Jaw rotation axis.
    pub jaw_axis: Vec3,
    /// How each part group looks and whether it rides on the jaw.
    #[serde(default)]
    pub parts_look: Vec<PartDesc>,
    /// Simulation parameters.
    #[serde(default)]
    pub params: FaceParams,
}

/// One muscle.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleDesc {
    /// Name.
    pub name: String,
    /// Attachment feature point.
    pub head: Option<String>,
    /// Moving feature point.
    pub tail: Option<String>,
    /// Vertices it moves.
    pub vertices: Vec<u32>,
    /// Stiffness per vertex, N/m (≥ 0).
    pub stiffness: f32,
}

/// A face ellipsoid.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaceEllipsoid {
    /// Name.
    pub name: String,
    /// Centre, metres.
    pub center: Vec3,
    /// Orientation (x, y, z, w).
    pub rotation: Quat,
    /// Semi-axes, metres (> 0).
    pub radii: Vec3,
}

/// Look of one part group.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartDesc {
    /// OBJ group name in the parts file.
    pub group: String,
    /// Linear RGB.
    pub color: (f32, f32, f32),
    /// Rotates with the jaw (lower teeth, tongue) instead of staying with the skull.
    pub on_jaw: bool,
    /// 0 glossy … 1 matte.
    pub roughness: f32,
    /// Drawn from both sides (thin shells such as hair).
    #[serde(default)]
    pub double_sided: bool,
}

/// A loaded face: the model, its parts and texture, and the files it read.
#[derive(Clone, Debug)]
pub struct LoadedFace {
    /// The generic model.
    pub model: FaceModel,
    /// Simulation parameters.
    pub params: FaceParams,
    /// The parts mesh (may be empty).
    pub parts: TriMesh,
    /// Per part group: its description.
    pub looks: Vec<PartDesc>,
    /// The skin texture, if any.
    pub texture: Option<image::RgbaImage>,
    /// Files read.
    pub files: Vec<PathBuf>,
}

fn fp_of(path: &Path, text: &str, s: &str) -> Result<FpId, LoadError> {
    let id = FpId::parse(s).ok_or_else(|| {
        LoadError::near(
            path,
            text,
            &format!("\"{s}\""),
            format!("`{s}` is not a feature point id: expected `group.index`, e.g. \"2.1\""),
        )
    })?;
    if !fdp::is_feature_point(id) {
        return Err(LoadError::near(
            path,
            text,
            &format!("\"{s}\""),
            format!("unknown feature point `{s}`: expected one of the 64 ids the face defines"),
        ));
    }
    Ok(id)
}

fn ellipsoid(path: &Path, text: &str, e: &FaceEllipsoid) -> Result<Ellipsoid, LoadError> {
    if !(e.radii.is_finite() && e.radii.min_element() > 0.0 && e.center.is_finite()) {
        return Err(LoadError::near(
            path,
            text,
            &format!("\"{}\"", e.name),
            format!(
                "ellipsoid `{}`: expected a finite centre and radii above zero",
                e.name
            ),
        ));
    }
    let q = if e.rotation.length() > 1e-6 {
        e.rotation.normalize()
    } else {
        Quat::IDENTITY
    };
    Ok(Ellipsoid::new(e.center, q, e.radii))
}

/// Loads a face description and its mask, parts and texture.
pub fn load_face(src: &dyn AssetSource, path: &Path) -> Result<LoadedFace, LoadError> {
    load_face_with(src, path, None)
}

/// Like [`load_face`], with the skin texture replaced by another image (a photograph of
/// the speaker mapped by the mask's UVs), given relative to `path`'s folder or absolute.
pub fn load_face_with(
    src: &dyn AssetSource,
    path: &Path,
    texture_override: Option<&Path>,
) -> Result<LoadedFace, LoadError> {
    let path = source::normalize(path);
    let text = src.read(&path)?;
    let f: FaceFile = parse_ron(&path, &text)?;
    let mut files = vec![path.clone()];
    if let Err((field, expected)) = f.params.check() {
        return Err(LoadError::near(
            &path,
            &text,
            field,
            format!("face parameter `{field}`: expected {expected}"),
        ));
    }
    let mask_path = source::resolve(&path, &f.mask);
    let mask_text = src.read(&mask_path)?;
    let mask = obj::parse_obj(&mask_path, &mask_text)?;
    files.push(mask_path.clone());
    let n = mask.positions.len() as u32;
    if mask.uvs.len() != mask.positions.len() {
        return Err(LoadError::file(
            &mask_path,
            "the face mask needs a texture coordinate (`vt`) for every vertex",
        ));
    }
    let vertex = |v: u32, what: &str| -> Result<u32, LoadError> {
        if v < n {
            Ok(v)
        } else {
            Err(LoadError::near(
                &path,
                &text,
                &v.to_string(),
                format!("{what} names vertex {v}, but the mask has {n} vertices"),
            ))
        }
    };
    let mut points = Vec::new();
    for (id, v) in &f.points {
        let fp = fp_of(&path, &text, id)?;
        if points.iter().any(|(p, _)| *p == fp) {
            return Err(LoadError::near(
                &path,
                &text,
                &format!("\"{id}\""),
                format!("feature point `{id}` is listed twice"),
            ));
        }
        points.push((fp, vertex(*v, &format!("feature point {id}"))?));
    }
    for req in [fdp::JAW_TOP, fdp::JAW_CHIN] {
        if !points.iter().any(|(p, _)| *p == req) {
            return Err(LoadError::file(
                &path,
                format!("the face needs feature point {req} (the jaw angle is measured from it)"),
            ));
        }
    }
    let mut fixed_points = Vec::new();
    for (id, p) in &f.fixed_points {
        let fp = fp_of(&path, &text, id)?;
        if points.iter().any(|(q, _)| *q == fp) || !p.is_finite() {
            return Err(LoadError::near(
                &path,
                &text,
                &format!("\"{id}\""),
                format!("fixed feature point `{id}`: expected a finite position for a point without a vertex"),
            ));
        }
        fixed_points.push((fp, *p));
    }
    let mut lips = Vec::new();
    for (v, id) in &f.lips {
        lips.push((vertex(*v, "a lip")?, fp_of(&path, &text, id)?));
    }
    let jaw_vertices = f
        .jaw_vertices
        .iter()
        .map(|&v| vertex(v, "the jaw"))
        .collect::<Result<Vec<_>, _>>()?;
    let border = f
        .border
        .iter()
        .map(|&v| vertex(v, "the border"))
        .collect::<Result<Vec<_>, _>>()?;
    let mut muscles = Vec::new();
    for m in &f.muscles {
        if !(m.stiffness.is_finite() && m.stiffness >= 0.0) {
            return Err(LoadError::near(
                &path,
                &text,
                &format!("\"{}\"", m.name),
                format!("muscle `{}`: expected a non-negative stiffness", m.name),
            ));
        }
        let head = m
            .head
            .as_deref()
            .map(|s| fp_of(&path, &text, s))
            .transpose()?;
        let tail = m
            .tail
            .as_deref()
            .map(|s| fp_of(&path, &text, s))
            .transpose()?;
        let vertices = m
            .vertices
            .iter()
            .map(|&v| vertex(v, &format!("muscle {}", m.name)))
            .collect::<Result<Vec<_>, _>>()?;
        muscles.push(Muscle {
            name: m.name.clone(),
            head,
            tail,
            vertices,
            stiffness: m.stiffness,
        });
    }
    let skull = f
        .skull
        .iter()
        .map(|e| ellipsoid(&path, &text, e))
        .collect::<Result<Vec<_>, _>>()?;
    let jaw = f
        .jaw
        .iter()
        .map(|e| ellipsoid(&path, &text, e))
        .collect::<Result<Vec<_>, _>>()?;
    let axis = f.jaw_axis.try_normalize().ok_or_else(|| {
        LoadError::near(
            &path,
            &text,
            "jaw_axis",
            "jaw_axis: expected a non-zero direction",
        )
    })?;
    let parts = match &f.parts {
        Some(p) => {
            let pp = source::resolve(&path, p);
            let t = src.read(&pp)?;
            let m = obj::parse_obj(&pp, &t)?;
            files.push(pp.clone());
            for look in &f.parts_look {
                if !(look.roughness.is_finite() && (0.0..=1.0).contains(&look.roughness)) {
                    return Err(LoadError::near(
                        &path,
                        &text,
                        &format!("\"{}\"", look.group),
                        format!(
                            "part `{}`: expected a roughness between 0 and 1",
                            look.group
                        ),
                    ));
                }
                if m.group_vertices(&look.group).is_none() {
                    return Err(LoadError::near(
                        &path,
                        &text,
                        &format!("\"{}\"", look.group),
                        format!(
                            "the parts file {} has no group `{}`",
                            pp.display(),
                            look.group
                        ),
                    ));
                }
            }
            m
        }
        None => TriMesh::default(),
    };
    let texture = match texture_override
        .map(|p| p.to_string_lossy().into_owned())
        .or(f.texture.clone())
    {
        Some(t) => {
            let tp = if texture_override.is_some() {
                PathBuf::from(&t)
            } else {
                source::resolve(&path, &t)
            };
            let img = src.read_image(&tp)?;
            files.push(tp);
            Some(img)
        }
        None => None,
    };
    let model = FaceModel {
        positions: mask.positions.clone(),
        triangles: mask.triangles.clone(),
        uvs: mask.uvs.clone(),
        points,
        fixed_points,
        lips,
        jaw_vertices,
        border,
        muscles,
        skull,
        jaw,
        jaw_pivot: f.jaw_pivot,
        jaw_axis: axis,
    };
    Ok(LoadedFace {
        model,
        params: f.params.clone(),
        parts,
        looks: f.parts_look.clone(),
        texture,
        files,
    })
}

/// The documented track format's header line.
pub const TRACK_HEADER: &str = "frame,fp,x,y,z";

/// Parses a speech track: CSV, `#` comments, an `# fps: 60` line, the header
/// `frame,fp,x,y,z`, then one row per feature point per frame (metres, face space). Every
/// frame lists the same points; frames count up from 0 without gaps.
pub fn parse_track(path: &Path, text: &str, fps: f32) -> Result<Track, LoadError> {
    let mut declared = None;
    let mut header_seen = false;
    let mut ids: Vec<FpId> = Vec::new();
    let mut frames: Vec<Vec<Vec3>> = Vec::new();
    let mut current: Vec<(FpId, Vec3)> = Vec::new();
    let mut current_frame: Option<usize> = None;
    let mut last_line = 0;
    let finish = |current: &mut Vec<(FpId, Vec3)>,
                  ids: &mut Vec<FpId>,
                  frames: &mut Vec<Vec<Vec3>>,
                  line: usize|
     -> Result<(), LoadError> {
        if current.is_empty() {
            return Ok(());
        }
        if frames.is_empty() {
            *ids = current.iter().map(|(f, _)| *f).collect();
        } else {
            let these: Vec<FpId> = current.iter().map(|(f, _)| *f).collect();
            if these != *ids {
                let missing: Vec<String> = ids
                    .iter()
                    .filter(|i| !these.contains(i))
                    .map(|i| i.to_string())
                    .collect();
                return Err(LoadError::at(
                    path,
                    line,
                    None,
                    if missing.is_empty() {
                        format!(
                            "frame {} lists its feature points differently from frame 0: expected {} points in the same order",
                            frames.len(),
                            ids.len()
                        )
                    } else {
                        format!(
                            "frame {} is missing feature points {}: expected every frame to list the same points (a truncated file?)",
                            frames.len(),
                            missing.join(", ")
                        )
                    },
                ));
            }
        }
        frames.push(current.iter().map(|(_, p)| *p).collect());
        current.clear();
        Ok(())
    };
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        last_line = line;
        let l = raw.trim();
        if l.is_empty() {
            continue;
        }
        if let Some(c) = l.strip_prefix('#') {
            if let Some(v) = c.trim().strip_prefix("fps:") {
                let f: f32 = v.trim().parse().map_err(|_| {
                    LoadError::at(path, line, None, format!("`{}`: expected `# fps: 60`", l))
                })?;
                declared = Some(f);
            }
            continue;
        }
        if !header_seen {
            if l.replace(' ', "") != TRACK_HEADER {
                return Err(LoadError::at(
                    path,
                    line,
                    None,
                    format!("expected the header `{TRACK_HEADER}`, found `{l}`"),
                ));
            }
            header_seen = true;
            continue;
        }
        let cols: Vec<&str> = l.split(',').map(str::trim).collect();
        if cols.len() != 5 {
            return Err(LoadError::at(
                path,
                line,
                None,
                format!(
                    "expected 5 columns (frame, fp, x, y, z), found {}",
                    cols.len()
                ),
            ));
        }
        let frame: usize = cols[0].parse().map_err(|_| {
            LoadError::at(
                path,
                line,
                Some(1),
                format!("frame `{}` is not a whole number", cols[0]),
            )
        })?;
        let id = FpId::parse(cols[1])
            .filter(|i| fdp::is_feature_point(*i))
            .ok_or_else(|| {
                LoadError::at(
                    path,
                    line,
                    Some(2),
                    format!("unknown feature point `{}`: expected an id such as 2.1 that the face defines", cols[1]),
                )
            })?;
        let mut xyz = [0.0f32; 3];
        for (a, c) in xyz.iter_mut().zip(&cols[2..]) {
            *a = c
                .parse()
                .ok()
                .filter(|v: &f32| v.is_finite())
                .ok_or_else(|| {
                    LoadError::at(
                        path,
                        line,
                        None,
                        format!("coordinate `{c}` is not a finite number (metres)"),
                    )
                })?;
        }
        match current_frame {
            Some(f) if f == frame => {}
            Some(f) if frame == f + 1 => {
                finish(&mut current, &mut ids, &mut frames, line)?;
            }
            None if frame == 0 => {}
            _ => {
                let expected = current_frame.map_or(0, |f| f + 1);
                return Err(LoadError::at(
                    path,
                    line,
                    Some(1),
                    format!("frame {frame} out of order: expected frame {expected}"),
                ));
            }
        }
        current_frame = Some(frame);
        if current.iter().any(|(f, _)| *f == id) {
            return Err(LoadError::at(
                path,
                line,
                Some(2),
                format!("feature point {id} appears twice in frame {frame}"),
            ));
        }
        current.push((id, Vec3::from(xyz)));
    }
    finish(&mut current, &mut ids, &mut frames, last_line)?;
    let declared = declared.ok_or_else(|| {
        LoadError::file(path, "no `# fps: 60` line: expected the track's frame rate")
    })?;
    if (declared - fps).abs() > 1e-3 {
        return Err(LoadError::file(
            path,
            format!("frame rate {declared} does not match the face's {fps} Hz: resample the track to {fps} frames a second"),
        ));
    }
    if frames.is_empty() {
        return Err(LoadError::file(path, "the track has no frames"));
    }
    Ok(Track {
        fps: declared,
        points: ids,
        frames,
    })
}

/// Writes a track in the format [`parse_track`] reads.
pub fn write_track(track: &Track) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Drape speech track: 3D feature point positions, metres, face space"
    );
    let _ = writeln!(s, "# fps: {}", track.fps);
    let _ = writeln!(s, "{TRACK_HEADER}");
    for (f, frame) in track.frames.iter().enumerate() {
        for (id, p) in track.points.iter().zip(frame) {
            let _ = writeln!(s, "{f},{id},{:.5},{:.5},{:.5}", p.x, p.y, p.z);
        }
    }
    s
}

/// A parsed FAP file: per frame, the value of each of the 68 FAPs (`None` when masked out).
#[derive(Clone, Debug, PartialEq)]
pub struct FapFile {
    /// Format version from the header.
    pub version: String,
    /// Sequence name.
    pub name: String,
    /// Frames per second.
    pub fps: f32,
    /// Per frame, FAPs 1–68.
    pub frames: Vec<Vec<Option<i32>>>,
}

/// Extra values FAP 1 (viseme) and FAP 2 (expression) carry when present.
const FAP1_VALUES: usize = 4;
const FAP2_VALUES: usize = 6;

/// Parses the MPEG-4 FAP text format: a header `version name fps frames`, then per frame a
/// mask line of 68 zeros and ones and a line with the frame number and the value of each
/// masked FAP (FAP 1 takes four values, FAP 2 six). `#` starts a comment.
pub fn parse_fap(path: &Path, text: &str) -> Result<FapFile, LoadError> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(k, l)| (k + 1, l.split('#').next().unwrap_or("").trim()))
        .filter(|(_, l)| !l.is_empty());
    let (hl, header) = lines.next().ok_or_else(|| {
        LoadError::file(
            path,
            "empty FAP file: expected a header `version name fps frames`",
        )
    })?;
    let h: Vec<&str> = header.split_whitespace().collect();
    if h.len() != 4 {
        return Err(LoadError::at(
            path,
            hl,
            None,
            format!(
                "expected the header `version name fps frames`, found {} fields",
                h.len()
            ),
        ));
    }
    let fps: f32 = h[2]
        .parse()
        .ok()
        .filter(|f: &f32| f.is_finite() && *f > 0.0)
        .ok_or_else(|| {
            LoadError::at(
                path,
                hl,
                None,
                format!("frame rate `{}`: expected a number above zero", h[2]),
            )
        })?;
    let count: usize = h[3].parse().map_err(|_| {
        LoadError::at(
            path,
            hl,
            None,
            format!("frame count `{}`: expected a whole number", h[3]),
        )
    })?;
    let mut frames = Vec::with_capacity(count);
    let mut last = hl;
    while let Some((ml, mask_line)) = lines.next() {
        let mask: Vec<&str> = mask_line.split_whitespace().collect();
        if mask.len() != FAP_COUNT || mask.iter().any(|m| *m != "0" && *m != "1") {
            return Err(LoadError::at(
                path,
                ml,
                None,
                format!(
                    "expected a mask line of {FAP_COUNT} zeros and ones, found {} fields",
                    mask.len()
                ),
            ));
        }
        let (vl, values_line) = lines.next().ok_or_else(|| {
            LoadError::at(
                path,
                ml,
                None,
                "mask line without a values line: the file is truncated",
            )
        })?;
        last = vl;
        let vals: Vec<&str> = values_line.split_whitespace().collect();
        let on: Vec<usize> = (0..FAP_COUNT).filter(|&k| mask[k] == "1").collect();
        let expected = 1 + on
            .iter()
            .map(|&k| match k {
                0 => FAP1_VALUES,
                1 => FAP2_VALUES,
                _ => 1,
            })
            .sum::<usize>();
        if vals.len() != expected {
            return Err(LoadError::at(
                path,
                vl,
                None,
                format!(
                    "expected the frame number and {} values for the {} masked FAPs, found {} fields",
                    expected - 1,
                    on.len(),
                    vals.len()
                ),
            ));
        }
        let num: usize = vals[0].parse().map_err(|_| {
            LoadError::at(
                path,
                vl,
                Some(1),
                format!("frame number `{}` is not a whole number", vals[0]),
            )
        })?;
        if num != frames.len() {
            return Err(LoadError::at(
                path,
                vl,
                Some(1),
                format!("frame number {num}: expected {}", frames.len()),
            ));
        }
        let mut frame = vec![None; FAP_COUNT];
        let mut at = 1;
        for &k in &on {
            let width = match k {
                0 => FAP1_VALUES,
                1 => FAP2_VALUES,
                _ => 1,
            };
            if k >= 2 {
                let v: i32 = vals[at].parse().map_err(|_| {
                    LoadError::at(
                        path,
                        vl,
                        None,
                        format!("FAP {} value `{}` is not an integer", k + 1, vals[at]),
                    )
                })?;
                frame[k] = Some(v);
            }
            at += width;
        }
        frames.push(frame);
    }
    if frames.len() != count {
        return Err(LoadError::at(
            path,
            last,
            None,
            format!(
                "the header promises {count} frames but the file has {}: truncated or miscounted",
                frames.len()
            ),
        ));
    }
    Ok(FapFile {
        version: h[0].to_string(),
        name: h[1].to_string(),
        fps,
        frames,
    })
}

/// Writes a FAP file in the format [`parse_fap`] reads (low-level FAPs only).
pub fn write_fap(f: &FapFile) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let _ = writeln!(s, "{} {} {} {}", f.version, f.name, f.fps, f.frames.len());
    for (n, frame) in f.frames.iter().enumerate() {
        let mask: Vec<&str> = frame
            .iter()
            .map(|v| if v.is_some() { "1" } else { "0" })
            .collect();
        let _ = writeln!(s, "{}", mask.join(" "));
        let mut vals = vec![n.to_string()];
        vals.extend(frame.iter().flatten().map(|v| v.to_string()));
        let _ = writeln!(s, "{}", vals.join(" "));
    }
    s
}

/// Converts FAP frames into a feature-point track at `fps`: each FAP moves its point from
/// the neutral position by value × FAPU along its axis; the FAP file's own rate is resampled
/// by linear interpolation.
pub fn fap_to_track(f: &FapFile, neutral: &[(FpId, Vec3)], fapu: &Fapu, fps: f32) -> Track {
    let points: Vec<FpId> = neutral.iter().map(|(id, _)| *id).collect();
    let offsets = |frame: &[Option<i32>]| -> Vec<Vec3> {
        let mut out: Vec<Vec3> = neutral.iter().map(|(_, p)| *p).collect();
        for m in FAP_MOTIONS {
            let Some(Some(v)) = frame.get(m.fap as usize - 1) else {
                continue;
            };
            if let Some(k) = points.iter().position(|p| *p == m.point) {
                out[k][m.axis] += m.sign * *v as f32 * fapu.metres(m.unit);
            }
        }
        out
    };
    let src: Vec<Vec<Vec3>> = f.frames.iter().map(|fr| offsets(fr)).collect();
    let duration = (src.len().max(1) - 1) as f32 / f.fps;
    let n = (duration * fps).floor() as usize + 1;
    let frames = (0..n)
        .map(|k| {
            let t = k as f32 / fps * f.fps;
            let i = (t.floor() as usize).min(src.len().saturating_sub(1));
            let j = (i + 1).min(src.len().saturating_sub(1));
            let a = t - i as f32;
            src[i]
                .iter()
                .zip(&src[j])
                .map(|(p, q)| p.lerp(*q, a))
                .collect()
        })
        .collect();
    Track {
        fps,
        points,
        frames,
    }
}
