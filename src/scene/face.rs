//! The face's files: the face description (RON), speech tracks (CSV) and MPEG-4 FAP files,
//! read and checked with file and line in every error, and assembled into a [`FaceModel`].
//!
//! Every number a file gives is bounded before it is used: the face description's values
//! are range-checked while ron deserialises them (see [`crate::range`]), so ron reports the
//! value's own line and column; tracks and FAP files are checked field by field, with the
//! column of the bad field, and no count read from a file is allocated before it is bounded
//! (by [`MAX_FRAMES`] and by what the file's remaining lines can hold).

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use super::error::{self, LoadError};
use super::source::{self, AssetSource};
use super::{obj, parse_ron, refer};
use crate::face::fdp::{self, Fapu, FpId, FAP_COUNT, FAP_MOTIONS};
use crate::face::{FaceModel, FaceParams, Muscle, Track};
use crate::geometry::{Ellipsoid, TriMesh};
use crate::range::Limit;

/// The most frames a track may have, read from a CSV track or resampled from a FAP file:
/// 5 hours at 60 Hz (a 64-point track of this length is about 830 MB).
pub const MAX_FRAMES: usize = 1_080_000;

/// The rate FAP files are resampled to when a scene loads them: the face simulation's.
/// [`parse_fap`] refuses files whose resampled length at this rate would pass
/// [`MAX_FRAMES`].
pub const TRACK_FPS: f32 = 60.0;

/// The most feature points one track frame may list: the 84 feature points of MPEG-4.
pub const MAX_TRACK_POINTS: usize = 84;

/// A FAP file's frame rate.
pub const FAP_RATE: Limit = Limit {
    min: 1.0,
    max: 1000.0,
    what: "a frame rate in frames per second",
};

/// A FAP value (FAP units are 1/1024 of a facial distance, so this is a hundred times the
/// face's own proportions).
pub const FAP_VALUE: Limit = Limit {
    min: -100_000.0,
    max: 100_000.0,
    what: "a FAP value in FAP units",
};

/// A position in face space (face description and tracks).
pub const FACE_COORD: Limit = Limit {
    min: -10.0,
    max: 10.0,
    what: "a face-space coordinate in metres",
};

/// A muscle's stiffness per vertex.
pub const MUSCLE_STIFFNESS: Limit = crate::range::STIFFNESS;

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
    /// Feature point id (`"2.1"`) → mask vertex; each point once.
    #[serde(deserialize_with = "de::points")]
    pub points: Vec<(String, u32)>,
    /// Feature points with no mask vertex (the pupils), at fixed face-space positions.
    #[serde(default, deserialize_with = "de::fixed_points")]
    pub fixed_points: Vec<(String, Vec3)>,
    /// Lip and eyelid vertices → a feature point naming the lip or lid whose points each
    /// follows ([`crate::face::fdp::follow_group`]; any other point is followed alone).
    #[serde(deserialize_with = "de::lips")]
    pub lips: Vec<(u32, String)>,
    /// Vertices carried by the jaw.
    #[serde(deserialize_with = "de::vertices")]
    pub jaw_vertices: Vec<u32>,
    /// Vertices joined to the head, which do not move.
    #[serde(deserialize_with = "de::vertices")]
    pub border: Vec<u32>,
    /// Pseudo-muscles.
    pub muscles: Vec<MuscleDesc>,
    /// Ellipsoids fixed to the skull.
    pub skull: Vec<FaceEllipsoid>,
    /// Ellipsoids carried by the jaw.
    pub jaw: Vec<FaceEllipsoid>,
    /// Jaw pivot, metres (inside [`FACE_COORD`]).
    #[serde(deserialize_with = "de::face_position")]
    pub jaw_pivot: Vec3,
    /// Jaw rotation axis (non-zero).
    #[serde(deserialize_with = "crate::range::de::direction")]
    pub jaw_axis: Vec3,
    /// How each part group looks and whether it rides on the jaw.
    #[serde(default)]
    pub parts_look: Vec<PartDesc>,
    /// Simulation parameters (each inside its [`crate::face::model::limits`]).
    #[serde(default)]
    pub params: FaceParams,
    /// The mask is a speaker's own head (`drape fit-face`): a track moves it by the track's
    /// motion, scaled to it, and does not fit it to the track's neutral face.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fitted: bool,
}

/// One muscle.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MuscleDesc {
    /// Name.
    pub name: String,
    /// Attachment feature point.
    #[serde(default, deserialize_with = "de::opt_point")]
    pub head: Option<String>,
    /// Moving feature point.
    #[serde(default, deserialize_with = "de::opt_point")]
    pub tail: Option<String>,
    /// Vertices it moves.
    #[serde(deserialize_with = "de::vertices")]
    pub vertices: Vec<u32>,
    /// Stiffness per vertex, N/m (inside [`MUSCLE_STIFFNESS`]).
    #[serde(deserialize_with = "de::muscle_stiffness")]
    pub stiffness: f32,
}

/// A face ellipsoid.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaceEllipsoid {
    /// Name.
    pub name: String,
    /// Centre, metres (inside [`FACE_COORD`]).
    #[serde(deserialize_with = "de::face_position")]
    pub center: Vec3,
    /// Orientation (x, y, z, w), non-zero.
    #[serde(deserialize_with = "crate::range::de::rotation")]
    pub rotation: Quat,
    /// Semi-axes, metres (inside [`crate::range::RADIUS`]).
    #[serde(deserialize_with = "crate::range::de::radii")]
    pub radii: Vec3,
}

/// Look of one part group.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PartDesc {
    /// OBJ group name in the parts file.
    pub group: String,
    /// Linear RGB.
    #[serde(deserialize_with = "crate::range::de::color")]
    pub color: (f32, f32, f32),
    /// Rotates with the jaw (lower teeth, tongue) instead of staying with the skull.
    pub on_jaw: bool,
    /// 0 glossy … 1 matte.
    #[serde(deserialize_with = "crate::range::de::fraction")]
    pub roughness: f32,
    /// Drawn from both sides (thin shells such as hair).
    #[serde(default)]
    pub double_sided: bool,
}

/// `deserialize_with` functions of [`FaceFile`]: each value is checked while ron stands on
/// it, so an error carries ron's line and column of the value.
mod de {
    use std::cell::Cell;
    use std::fmt;
    use std::marker::PhantomData;

    use glam::Vec3;
    use serde::de::{DeserializeSeed, Error as _, SeqAccess, Visitor};
    use serde::{Deserialize, Deserializer};

    use super::{FACE_COORD, MUSCLE_STIFFNESS};
    use crate::face::fdp::FpId;

    thread_local! {
        /// The mask's vertex count while a face file is read again to locate a vertex index
        /// out of range ([`VertexLimit`]); `None` otherwise (any `u32` is accepted).
        static MASK_VERTICES: Cell<Option<u32>> = const { Cell::new(None) };
    }

    /// While alive, vertex indices are checked against a mask of `n` vertices.
    pub(super) struct VertexLimit(Option<u32>);

    impl VertexLimit {
        pub(super) fn set(n: u32) -> Self {
            Self(MASK_VERTICES.with(|c| c.replace(Some(n))))
        }
    }

    impl Drop for VertexLimit {
        fn drop(&mut self) {
            MASK_VERTICES.with(|c| c.set(self.0));
        }
    }

    /// A mask vertex index.
    struct Vertex(u32);

    impl<'de> Deserialize<'de> for Vertex {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let v = i64::deserialize(d)?;
            let n = MASK_VERTICES.with(Cell::get);
            let end = n.map_or(u32::MAX as i64, i64::from);
            if (0..end).contains(&v) {
                return Ok(Self(v as u32));
            }
            Err(D::Error::custom(match n {
                Some(0) => format!("vertex {v} is out of range: the mask has no vertices"),
                Some(n) => format!(
                    "vertex {v} is out of range: expected a vertex of the {n}-vertex mask, from 0 to {}",
                    n - 1
                ),
                None => format!(
                    "vertex {v} is out of range: expected a vertex index from 0 to {}",
                    u32::MAX - 1
                ),
            }))
        }
    }

    /// A feature point id the face defines, as written and parsed.
    struct Point(String, FpId);

    impl<'de> Deserialize<'de> for Point {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let s = String::deserialize(d)?;
            match super::check_point(&s) {
                Ok(id) => Ok(Self(s, id)),
                Err(msg) => Err(D::Error::custom(msg)),
            }
        }
    }

    /// A face-space position.
    struct FacePosition(Vec3);

    impl<'de> Deserialize<'de> for FacePosition {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let v = Vec3::deserialize(d)?;
            crate::range::check_vec3(&FACE_COORD, v).map_err(D::Error::custom)?;
            Ok(Self(v))
        }
    }

    /// A feature point not among those already listed (`seen`).
    struct NewPoint<'a>(&'a [FpId]);

    impl<'de> DeserializeSeed<'de> for NewPoint<'_> {
        type Value = Point;

        fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Point, D::Error> {
            let p = Point::deserialize(d)?;
            if self.0.contains(&p.1) {
                return Err(D::Error::custom(format!(
                    "feature point `{}` is listed twice: expected each point once",
                    p.0
                )));
            }
            Ok(p)
        }
    }

    /// A `(feature point, value)` pair whose point is not among `seen`, so a repeated point
    /// is reported where its id is written.
    struct NewPair<'a, T>(&'a [FpId], PhantomData<T>);

    impl<'de, T: Deserialize<'de>> DeserializeSeed<'de> for NewPair<'_, T> {
        type Value = (Point, T);

        fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<Self::Value, D::Error> {
            d.deserialize_tuple(2, self)
        }
    }

    impl<'de, T: Deserialize<'de>> Visitor<'de> for NewPair<'_, T> {
        type Value = (Point, T);

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a (feature point id, value) pair")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let p = seq
                .next_element_seed(NewPoint(self.0))?
                .ok_or_else(|| A::Error::invalid_length(0, &self))?;
            let v = seq
                .next_element::<T>()?
                .ok_or_else(|| A::Error::invalid_length(1, &self))?;
            Ok((p, v))
        }
    }

    /// A list of (feature point, value) pairs, each point at most once.
    struct PointList<T>(PhantomData<T>);

    impl<'de, T: Deserialize<'de>> Visitor<'de> for PointList<T> {
        type Value = Vec<(Point, T)>;

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("a list of (feature point id, value) pairs")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
            let mut out: Vec<(Point, T)> = Vec::new();
            // At most the 64 distinct ids the face defines, so the checks stay linear.
            let mut seen: Vec<FpId> = Vec::new();
            while let Some((p, v)) = seq.next_element_seed(NewPair::<T>(&seen, PhantomData))? {
                seen.push(p.1);
                out.push((p, v));
            }
            Ok(out)
        }
    }

    pub(super) fn points<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<(String, u32)>, D::Error> {
        let v = d.deserialize_seq(PointList::<Vertex>(PhantomData))?;
        Ok(v.into_iter().map(|(p, v)| (p.0, v.0)).collect())
    }

    pub(super) fn fixed_points<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Vec<(String, Vec3)>, D::Error> {
        let v = d.deserialize_seq(PointList::<FacePosition>(PhantomData))?;
        Ok(v.into_iter().map(|(p, v)| (p.0, v.0)).collect())
    }

    pub(super) fn lips<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<(u32, String)>, D::Error> {
        let v = Vec::<(Vertex, Point)>::deserialize(d)?;
        Ok(v.into_iter().map(|(v, p)| (v.0, p.0)).collect())
    }

    pub(super) fn vertices<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<u32>, D::Error> {
        let v = Vec::<Vertex>::deserialize(d)?;
        Ok(v.into_iter().map(|v| v.0).collect())
    }

    pub(super) fn opt_point<'de, D: Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
        Ok(Option::<Point>::deserialize(d)?.map(|p| p.0))
    }

    pub(super) fn face_position<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
        Ok(FacePosition::deserialize(d)?.0)
    }

    pub(super) fn muscle_stiffness<'de, D: Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
        let v = f64::deserialize(d)?;
        MUSCLE_STIFFNESS.check(v).map_err(D::Error::custom)?;
        Ok(v as f32)
    }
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
    /// The mask is a speaker's own head ([`FaceFile::fitted`]).
    pub fitted: bool,
    /// The speech's sound, when the scene names one.
    pub audio: Option<std::sync::Arc<crate::face::audio::Audio>>,
}

/// The feature point `s` names, or what was expected.
fn check_point(s: &str) -> Result<FpId, String> {
    let id = FpId::parse(s).ok_or_else(|| {
        format!(
            "`{}` is not a feature point id: expected `group.index`, e.g. \"2.1\"",
            shown(s)
        )
    })?;
    if !fdp::is_feature_point(id) {
        return Err(format!(
            "unknown feature point `{}`: expected one of the 64 ids the face defines",
            shown(s)
        ));
    }
    Ok(id)
}

/// The feature point `s` names (checked while parsing; this is the fallback).
fn fp_of(path: &Path, text: &str, s: &str) -> Result<FpId, LoadError> {
    check_point(s).map_err(|msg| LoadError::near(path, text, &format!("\"{s}\""), msg))
}

/// At most 40 characters of a token a file gave, for messages.
pub(crate) fn shown(s: &str) -> String {
    match s.char_indices().nth(40) {
        Some((k, _)) => format!("{}…", &s[..k]),
        None => s.to_string(),
    }
}

/// The position of `field:` inside the block `block:` of a RON text (the block's own
/// position when the field is not written, the file's start when neither is).
fn block_field(text: &str, block: &str, field: Option<&str>) -> (usize, usize) {
    let Some(b) = error::field_offset(text, block) else {
        return (1, 1);
    };
    let o = field
        .and_then(|f| error::field_offset(&text[b..], f))
        .map_or(b, |o| b + o);
    error::position(text, o)
}

/// The position of the first `needle` after the block `block:` (the block's position when
/// the needle is not there).
fn in_block(text: &str, block: &str, needle: &str) -> Option<(usize, usize)> {
    let b = error::field_offset(text, block)?;
    let o = text[b..].find(needle).map_or(b, |o| b + o);
    Some(error::position(text, o))
}

fn ellipsoid(e: &FaceEllipsoid) -> Ellipsoid {
    // Centre, radii and rotation were range-checked while parsing.
    let q = if e.rotation.length() > 1e-6 {
        e.rotation.normalize()
    } else {
        Quat::IDENTITY
    };
    Ellipsoid::new(e.center, q, e.radii)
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
    // Every value is range-checked here, at ron's own position (see `de`).
    let f: FaceFile = parse_ron(&path, &text)?;
    let mut files = vec![path.clone()];
    // Relations between fields (the fitting's iteration budget).
    if let Err((field, msg)) = f.params.check() {
        let (line, col) = block_field(&text, "params", Some(field));
        return Err(LoadError::at(
            &path,
            line,
            Some(col),
            format!("face parameter `{field}`: {msg}"),
        ));
    }
    let mask_path = source::resolve(&path, &f.mask);
    let mask_text = src
        .read(&mask_path)
        .map_err(|e| refer(&path, &text, &f.mask, e))?;
    let mask = obj::parse_obj(&mask_path, &mask_text)?;
    files.push(mask_path.clone());
    if mask.uvs.len() != mask.positions.len() {
        return Err(LoadError::file(
            &mask_path,
            "the face mask needs a texture coordinate (`vt`) for every vertex",
        ));
    }
    let n = u32::try_from(mask.positions.len()).unwrap_or(u32::MAX);
    let mut indices = f
        .points
        .iter()
        .map(|p| p.1)
        .chain(f.lips.iter().map(|l| l.0))
        .chain(f.jaw_vertices.iter().copied())
        .chain(f.border.iter().copied())
        .chain(f.muscles.iter().flat_map(|m| m.vertices.iter().copied()));
    if indices.any(|v| v >= n) {
        // Read the file again with the mask's size known, so ron names the first index
        // out of range where it is written.
        let _limit = de::VertexLimit::set(n);
        return Err(match parse_ron::<FaceFile>(&path, &text) {
            Err(mut e) => {
                e.message = format!("{} (`{}`)", e.message, mask_path.display());
                e
            }
            Ok(_) => LoadError::file(
                &path,
                format!("a vertex index is past the mask's {n} vertices"),
            ),
        });
    }
    let mut points = Vec::new();
    for (id, v) in &f.points {
        points.push((fp_of(&path, &text, id)?, *v));
    }
    for req in [fdp::JAW_TOP, fdp::JAW_CHIN] {
        if !points.iter().any(|(p, _)| *p == req) {
            let (line, col) = block_field(&text, "points", None);
            return Err(LoadError::at(
                &path,
                line,
                Some(col),
                format!("the face needs feature point {req} (the jaw angle is measured from it)"),
            ));
        }
    }
    let mut fixed_points = Vec::new();
    for (id, p) in &f.fixed_points {
        let fp = fp_of(&path, &text, id)?;
        if points.iter().any(|(q, _)| *q == fp) {
            let msg = format!(
                "fixed feature point `{id}` also has a vertex in `points`: expected a point without a vertex"
            );
            return Err(
                match in_block(&text, "fixed_points", &format!("\"{id}\"")) {
                    Some((line, col)) => LoadError::at(&path, line, Some(col), msg),
                    None => LoadError::file(&path, msg),
                },
            );
        }
        fixed_points.push((fp, *p));
    }
    let mut lips = Vec::new();
    for (v, id) in &f.lips {
        lips.push((*v, fp_of(&path, &text, id)?));
    }
    let mut muscles = Vec::new();
    for m in &f.muscles {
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
        muscles.push(Muscle {
            name: m.name.clone(),
            head,
            tail,
            vertices: m.vertices.clone(),
            stiffness: m.stiffness,
        });
    }
    let skull = f.skull.iter().map(ellipsoid).collect();
    let jaw = f.jaw.iter().map(ellipsoid).collect();
    let axis = f.jaw_axis.try_normalize().ok_or_else(|| {
        let (line, col) = error::field_of(&text, "jaw_axis").unwrap_or((1, 1));
        LoadError::at(
            &path,
            line,
            Some(col),
            "jaw_axis: expected a non-zero direction",
        )
    })?;
    let parts = match &f.parts {
        Some(p) => {
            let pp = source::resolve(&path, p);
            let t = src.read(&pp).map_err(|e| refer(&path, &text, p, e))?;
            let m = obj::parse_obj(&pp, &t)?;
            files.push(pp.clone());
            for look in &f.parts_look {
                if m.group_vertices(&look.group).is_none() {
                    let msg = format!(
                        "the parts file {} has no group `{}`",
                        pp.display(),
                        look.group
                    );
                    let quoted = ron::to_string(&look.group)
                        .unwrap_or_else(|_| format!("\"{}\"", look.group));
                    return Err(match in_block(&text, "parts_look", &quoted) {
                        Some((line, col)) => LoadError::at(&path, line, Some(col), msg),
                        None => LoadError::file(&path, msg),
                    });
                }
            }
            m
        }
        None => TriMesh::default(),
    };
    let texture = match texture_override {
        Some(t) => {
            let img = src.read_image(t)?;
            files.push(t.to_path_buf());
            Some(img)
        }
        None => match &f.texture {
            Some(t) => {
                let tp = source::resolve(&path, t);
                let img = src.read_image(&tp).map_err(|e| refer(&path, &text, t, e))?;
                files.push(tp);
                Some(img)
            }
            None => None,
        },
    };
    let model = FaceModel {
        positions: mask.positions.clone(),
        triangles: mask.triangles.clone(),
        uvs: mask.uvs.clone(),
        points,
        fixed_points,
        lips,
        jaw_vertices: f.jaw_vertices.clone(),
        border: f.border.clone(),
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
        fitted: f.fitted,
        audio: None,
    })
}

/// The fields of a line: split at `sep` (each field trimmed) or, when `sep` is `None`, at
/// whitespace; at most `max` of them (so a huge line costs no more than `max` entries),
/// each with the 1-based column (in characters) where it starts.
fn fields(raw: &str, sep: Option<char>, max: usize) -> Vec<(usize, &str)> {
    let mut out = Vec::new();
    fields_into(raw, sep, max, &mut out);
    out
}

/// [`fields`] into a buffer the caller reuses (cleared first).
pub(crate) fn fields_into<'a>(
    raw: &'a str,
    sep: Option<char>,
    max: usize,
    out: &mut Vec<(usize, &'a str)>,
) {
    out.clear();
    match sep {
        Some(sep) => {
            let mut col = 1;
            for piece in raw.split(sep) {
                if out.len() == max {
                    break;
                }
                let lead = piece.len() - piece.trim_start().len();
                out.push((col + piece[..lead].chars().count(), piece.trim()));
                col += piece.chars().count() + 1;
            }
        }
        None => {
            let mut start: Option<(usize, usize)> = None;
            for (k, (i, c)) in raw.char_indices().enumerate() {
                if c.is_whitespace() {
                    if let Some((s, col)) = start.take() {
                        out.push((col, &raw[s..i]));
                        if out.len() == max {
                            return;
                        }
                    }
                } else if start.is_none() {
                    start = Some((i, k + 1));
                }
            }
            if let Some((s, col)) = start {
                if out.len() < max {
                    out.push((col, &raw[s..]));
                }
            }
        }
    }
}

/// The column just after a line's last non-blank character (where a missing field goes).
fn end_col(raw: &str) -> usize {
    raw.trim_end().chars().count() + 1
}

/// The documented track format's header line.
pub const TRACK_HEADER: &str = "frame,fp,x,y,z";

/// Parses a speech track and resamples it to `fps`: CSV, `#` comments, an `# fps: N` line
/// (any rate inside [`TRACK_RATE`]), the header
/// `frame,fp,x,y,z`, then one row per feature point per frame (metres, face space, each
/// coordinate inside [`FACE_COORD`]). Every frame lists the same points (at most
/// [`MAX_TRACK_POINTS`]); frames count up from 0 without gaps, at most [`MAX_FRAMES`].
/// Errors name the line and the column of the bad field.
pub fn parse_track(path: &Path, text: &str, fps: f32) -> Result<Track, LoadError> {
    let at = |line: usize, col: usize, msg: String| LoadError::at(path, line, Some(col), msg);
    let mut declared = None;
    let mut header_line = None;
    let mut ids: Vec<FpId> = Vec::new();
    let mut frames: Vec<Vec<Vec3>> = Vec::new();
    let mut current: Vec<(FpId, Vec3)> = Vec::new();
    let mut current_frame: Option<u64> = None;
    let mut last_line = 1;
    let mut cols = Vec::with_capacity(6);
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
        } else if !current.iter().map(|(f, _)| f).eq(ids.iter()) {
            let missing: Vec<String> = ids
                .iter()
                .filter(|i| !current.iter().any(|(f, _)| f == *i))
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
            if let Some(v) = c.trim_start().strip_prefix("fps:") {
                // `v` ends where the trimmed line ends; its value starts after the blanks.
                let start = raw.trim_end().len() - v.len() + (v.len() - v.trim_start().len());
                let col = raw[..start].chars().count() + 1;
                let value = v.trim();
                let f: f32 = value.parse().map_err(|_| {
                    at(
                        line,
                        col,
                        format!(
                            "frame rate `{}`: expected `# fps: N`, such as `# fps: {fps}`",
                            shown(value)
                        ),
                    )
                })?;
                TRACK_RATE
                    .check(f64::from(f))
                    .map_err(|e| at(line, col, format!("frame rate {e}")))?;
                declared = Some(f);
            }
            continue;
        }
        if header_line.is_none() {
            if !l.chars().filter(|c| *c != ' ').eq(TRACK_HEADER.chars()) {
                return Err(at(
                    line,
                    end_col(raw) - l.chars().count(),
                    format!("expected the header `{TRACK_HEADER}`, found `{}`", shown(l)),
                ));
            }
            header_line = Some(line);
            continue;
        }
        fields_into(raw, Some(','), 6, &mut cols);
        if cols.len() != 5 {
            let found = raw.matches(',').count() + 1;
            let col = cols.get(5).map_or_else(|| end_col(raw), |c| c.0);
            return Err(at(
                line,
                col,
                format!("expected 5 columns (frame, fp, x, y, z), found {found}"),
            ));
        }
        let (fcol, fs) = cols[0];
        let frame: u64 = fs.parse().map_err(|_| {
            at(
                line,
                fcol,
                format!("frame `{}` is not a whole number", shown(fs)),
            )
        })?;
        let (icol, is) = cols[1];
        let id = FpId::parse(is)
            .filter(|i| fdp::is_feature_point(*i))
            .ok_or_else(|| {
                at(
                    line,
                    icol,
                    format!(
                        "unknown feature point `{}`: expected an id such as 2.1 that the face defines",
                        shown(is)
                    ),
                )
            })?;
        let mut xyz = [0.0f32; 3];
        for (a, &(col, c)) in xyz.iter_mut().zip(&cols[2..]) {
            let v: f64 = c
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    at(
                        line,
                        col,
                        format!("coordinate `{}` is not a finite number (metres)", shown(c)),
                    )
                })?;
            FACE_COORD
                .check(v)
                .map_err(|e| at(line, col, format!("coordinate `{}`: {e}", shown(c))))?;
            *a = v as f32;
        }
        match current_frame {
            Some(f) if f == frame => {}
            Some(f) if frame == f + 1 => {
                if frame >= MAX_FRAMES as u64 {
                    return Err(at(
                        line,
                        fcol,
                        format!("frame {frame}: expected at most {MAX_FRAMES} frames (5 hours at 60 Hz)"),
                    ));
                }
                finish(&mut current, &mut ids, &mut frames, line)?;
            }
            None if frame == 0 => {}
            _ => {
                let expected = current_frame.map_or(0, |f| f + 1);
                return Err(at(
                    line,
                    fcol,
                    format!("frame {frame} out of order: expected frame {expected}"),
                ));
            }
        }
        current_frame = Some(frame);
        if current.iter().any(|(f, _)| *f == id) {
            return Err(at(
                line,
                icol,
                format!("feature point {id} appears twice in frame {frame}"),
            ));
        }
        if current.len() >= MAX_TRACK_POINTS {
            return Err(at(
                line,
                icol,
                format!("frame {frame} lists more than {MAX_TRACK_POINTS} feature points: expected at most the {MAX_TRACK_POINTS} of MPEG-4"),
            ));
        }
        current.push((id, Vec3::from(xyz)));
    }
    finish(&mut current, &mut ids, &mut frames, last_line)?;
    let Some(header) = header_line else {
        return Err(at(
            last_line,
            1,
            format!("the track ends before its header: expected `# fps: {fps}` and the header `{TRACK_HEADER}`"),
        ));
    };
    let declared = declared.ok_or_else(|| {
        at(
            header,
            1,
            format!("no `# fps:` line: expected the track's frame rate (such as `# fps: {fps}`) before the header"),
        )
    })?;
    if frames.is_empty() {
        return Err(at(
            last_line,
            1,
            "the track has no frames: expected rows `frame,fp,x,y,z` after the header".into(),
        ));
    }
    let track = Track {
        head: Vec::new(),
        fps: declared,
        points: ids,
        frames,
    };
    if (declared - fps).abs() <= 1e-3 {
        return Ok(track);
    }
    if resampled_len(track.len(), declared, fps).is_none() {
        return Err(at(
            header,
            1,
            format!("{} frames at {declared} Hz are more than {MAX_FRAMES} at {fps} Hz: expected a shorter track", track.len()),
        ));
    }
    Ok(resample_track(&track, fps))
}

/// A track's frame rate (`# fps:`); tracks at another rate than the face's are resampled.
pub const TRACK_RATE: Limit = Limit {
    min: 1.0,
    max: 1000.0,
    what: "a frame rate in frames per second",
};

/// `head` (turns at `from` Hz) at `to` Hz for `count` frames, each slerped between the two
/// source turns around its time; empty stays empty.
fn resample_head(head: &[glam::Quat], from: f32, to: f32, count: usize) -> Vec<glam::Quat> {
    if head.is_empty() {
        return Vec::new();
    }
    let n = head.len();
    (0..count)
        .map(|k| {
            let x = f64::from(k as f32) / f64::from(to.max(1e-3)) * f64::from(from);
            let a = (x.floor() as usize).min(n - 1);
            let b = (a + 1).min(n - 1);
            head[a].slerp(head[b], (x - a as f64) as f32)
        })
        .collect()
}

/// `track` at `fps` frames a second, each frame linearly interpolated between the two
/// source frames around its time.
pub fn resample_track(track: &Track, fps: f32) -> Track {
    let from = f64::from(track.fps.max(1e-3));
    let to = f64::from(fps.max(1e-3));
    let n = track.len();
    let count = if n == 0 {
        0
    } else {
        ((n - 1) as f64 / from * to).floor() as usize + 1
    };
    let frames = (0..count)
        .map(|k| {
            let x = k as f64 / to * from;
            let a = (x.floor() as usize).min(n - 1);
            let b = (a + 1).min(n - 1);
            let w = (x - a as f64) as f32;
            track.frames[a]
                .iter()
                .zip(&track.frames[b])
                .map(|(p, q)| *p + (*q - *p) * w)
                .collect()
        })
        .collect();
    Track {
        head: resample_head(&track.head, track.fps, fps, count),
        fps,
        points: track.points.clone(),
        frames,
    }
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

/// How many values FAP `k + 1` takes on a values line.
fn fap_width(k: usize) -> usize {
    match k {
        0 => FAP1_VALUES,
        1 => FAP2_VALUES,
        _ => 1,
    }
}

/// The index of the last frame of a track of `count` frames at `from` Hz resampled to `to`
/// Hz, as [`fap_to_track`] computes it (may be infinite or NaN for rates out of range).
fn last_resampled(count: usize, from: f32, to: f32) -> f32 {
    let duration = (count.max(1) - 1) as f32 / from;
    (duration * to).floor()
}

/// How many frames [`fap_to_track`] makes of `count` frames at `from` Hz resampled to `to`
/// Hz; `None` when that is more than [`MAX_FRAMES`] or not a number.
pub fn resampled_len(count: usize, from: f32, to: f32) -> Option<usize> {
    let last = last_resampled(count, from, to);
    (last >= 0.0 && last < MAX_FRAMES as f32).then(|| last as usize + 1)
}

/// Parses the MPEG-4 FAP text format: a header `version name fps frames`, then per frame a
/// mask line of 68 zeros and ones and a line with the frame number and the value of each
/// masked FAP (FAP 1 takes four values, FAP 2 six). `#` starts a comment. The rate must be
/// inside [`FAP_RATE`], the frame count from 1 to [`MAX_FRAMES`] and short enough that
/// resampling to [`TRACK_FPS`] stays within [`MAX_FRAMES`], each value inside
/// [`FAP_VALUE`]. Errors name the line and the column of the bad field.
pub fn parse_fap(path: &Path, text: &str) -> Result<FapFile, LoadError> {
    let at = |line: usize, col: usize, msg: String| LoadError::at(path, line, Some(col), msg);
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(k, l)| (k + 1, l.split('#').next().unwrap_or("")))
        .filter(|(_, l)| !l.trim().is_empty());
    let (hl, header) = lines.next().ok_or_else(|| {
        LoadError::file(
            path,
            "empty FAP file: expected a header `version name fps frames`",
        )
    })?;
    let h = fields(header, None, 5);
    if h.len() != 4 {
        let found = header.split_whitespace().count();
        return Err(at(
            hl,
            h.get(4).map_or_else(|| end_col(header), |f| f.0),
            format!("expected the header `version name fps frames`, found {found} fields"),
        ));
    }
    let (rate_col, rate_s) = h[2];
    let rate: f64 = rate_s.parse().map_err(|_| {
        at(
            hl,
            rate_col,
            format!(
                "frame rate `{}` is not a number: {}",
                shown(rate_s),
                FAP_RATE.expected()
            ),
        )
    })?;
    FAP_RATE
        .check(rate)
        .map_err(|e| at(hl, rate_col, format!("frame rate `{}`: {e}", shown(rate_s))))?;
    let fps = rate as f32;
    let (count_col, count_s) = h[3];
    let count: u64 = count_s.parse().map_err(|_| {
        at(
            hl,
            count_col,
            format!(
                "frame count `{}`: expected a whole number of frames from 1 to {MAX_FRAMES}",
                shown(count_s)
            ),
        )
    })?;
    if count == 0 || count > MAX_FRAMES as u64 {
        return Err(at(
            hl,
            count_col,
            format!("frame count {count} is out of range: expected from 1 to {MAX_FRAMES} frames (5 hours at 60 Hz)"),
        ));
    }
    let count = count as usize;
    if resampled_len(count, fps, TRACK_FPS).is_none() {
        return Err(at(
            hl,
            count_col,
            format!(
                "{count} frames at {rate} Hz last {:.0} s: expected at most {} s (5 hours), {MAX_FRAMES} frames at {TRACK_FPS} Hz",
                (count - 1) as f64 / rate,
                MAX_FRAMES as f32 / TRACK_FPS
            ),
        ));
    }
    // Never more than the file's remaining lines can hold (two a frame).
    let room = text.lines().count().saturating_sub(hl) / 2;
    let mut frames: Vec<Vec<Option<i32>>> = Vec::with_capacity(count.min(room));
    let mut last = hl;
    while let Some((ml, mask_line)) = lines.next() {
        if frames.len() == count {
            return Err(at(
                ml,
                end_col(mask_line) - mask_line.trim().chars().count(),
                format!("the header (line {hl}) promises {count} frames but the file has more: miscounted"),
            ));
        }
        let mask = fields(mask_line, None, FAP_COUNT + 1);
        if let Some(&(col, m)) = mask.iter().find(|(_, m)| *m != "0" && *m != "1") {
            return Err(at(
                ml,
                col,
                format!(
                    "mask field `{}`: expected 0 or 1 (a mask line of {FAP_COUNT} zeros and ones)",
                    shown(m)
                ),
            ));
        }
        if mask.len() != FAP_COUNT {
            let found = mask_line.split_whitespace().count();
            return Err(at(
                ml,
                mask.get(FAP_COUNT)
                    .map_or_else(|| end_col(mask_line), |f| f.0),
                format!("expected a mask line of {FAP_COUNT} zeros and ones, found {found} fields"),
            ));
        }
        let (vl, values_line) = lines.next().ok_or_else(|| {
            at(
                ml,
                end_col(mask_line),
                "mask line without a values line: the file is truncated".into(),
            )
        })?;
        last = vl;
        let on: Vec<usize> = (0..FAP_COUNT).filter(|&k| mask[k].1 == "1").collect();
        let expected = 1 + on.iter().map(|&k| fap_width(k)).sum::<usize>();
        let vals = fields(values_line, None, expected + 1);
        if vals.len() != expected {
            let found = values_line.split_whitespace().count();
            return Err(at(
                vl,
                vals.get(expected).map_or_else(|| end_col(values_line), |f| f.0),
                format!(
                    "expected the frame number and {} values for the {} masked FAPs, found {found} fields",
                    expected - 1,
                    on.len(),
                ),
            ));
        }
        let (ncol, ns) = vals[0];
        let num: u64 = ns.parse().map_err(|_| {
            at(
                vl,
                ncol,
                format!("frame number `{}` is not a whole number", shown(ns)),
            )
        })?;
        if num != frames.len() as u64 {
            return Err(at(
                vl,
                ncol,
                format!("frame number {num}: expected {}", frames.len()),
            ));
        }
        let mut frame = vec![None; FAP_COUNT];
        let mut next = 1;
        for &k in &on {
            let width = fap_width(k);
            for &(col, s) in &vals[next..next + width] {
                let v: i64 = s.parse().map_err(|_| {
                    at(
                        vl,
                        col,
                        format!("FAP {} value `{}` is not an integer", k + 1, shown(s)),
                    )
                })?;
                FAP_VALUE
                    .check(v as f64)
                    .map_err(|e| at(vl, col, format!("FAP {} value: {e}", k + 1)))?;
                // FAPs 1 and 2 (viseme, expression) are checked but not used.
                if k >= 2 {
                    frame[k] = Some(v as i32);
                }
            }
            next += width;
        }
        frames.push(frame);
    }
    if frames.len() != count {
        return Err(at(
            last,
            1,
            format!(
                "the header (line {hl}) promises {count} frames but the file has {}: truncated or miscounted",
                frames.len()
            ),
        ));
    }
    Ok(FapFile {
        version: h[0].1.to_string(),
        name: h[1].1.to_string(),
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
/// by linear interpolation. Never more than [`MAX_FRAMES`] frames (which [`parse_fap`]
/// guarantees at [`TRACK_FPS`]); a file without frames gives the neutral face.
pub fn fap_to_track(f: &FapFile, neutral: &[(FpId, Vec3)], fapu: &Fapu, fps: f32) -> Track {
    // An outer-lip FAP (51–60) the file leaves out takes its inner-lip counterpart's value
    // (4–13), as MPEG-4 decoders do: a stream of inner-lip FAPs alone would otherwise hold
    // the outer lip still while the inner lip moves past it.
    let value = |frame: &[Option<i32>], fap: u8| -> Option<i32> {
        let get = |n: u8| frame.get(n as usize - 1).copied().flatten();
        match get(fap) {
            None if (51..=60).contains(&fap) => get(fap - 47),
            v => v,
        }
    };
    // The track drives the points the file's FAPs move (and the jaw's two reference
    // points); the rest move with the skin around them, as with a tracker's points, instead
    // of being held at neutral where a FAP the file never sends would leave them.
    let mut present = [false; FAP_COUNT + 1];
    for frame in &f.frames {
        for (fap, p) in present.iter_mut().enumerate().skip(1) {
            *p |= value(frame, fap as u8).is_some();
        }
    }
    let eyes = fdp::EYEBALL_FAPS
        .iter()
        .any(|&(a, b)| present[a as usize] || present[b as usize]);
    let neutral: Vec<(FpId, Vec3)> = neutral
        .iter()
        .copied()
        .filter(|(id, _)| {
            *id == fdp::JAW_TOP
                || *id == fdp::JAW_CHIN
                || (eyes && fdp::PUPILS.contains(id))
                || FAP_MOTIONS
                    .iter()
                    .any(|m| m.point == *id && present[m.fap as usize])
        })
        .collect();
    let neutral = &neutral[..];
    let points: Vec<FpId> = neutral.iter().map(|(id, _)| *id).collect();
    let offsets = |frame: &[Option<i32>]| -> Vec<Vec3> {
        let mut out: Vec<Vec3> = neutral.iter().map(|(_, p)| *p).collect();
        for m in FAP_MOTIONS {
            let Some(v) = value(frame, m.fap) else {
                continue;
            };
            if let Some(k) = points.iter().position(|p| *p == m.point) {
                out[k][m.axis] += m.sign * v as f32 * fapu.metres(m.unit);
            }
        }
        // The eyeballs turn: their pupils move over the eyeball.
        let angle = |fap: u8| fdp::fap_angle(frame, fap);
        for (pupil, (yaw, pitch)) in fdp::PUPILS.iter().zip(fdp::EYEBALL_FAPS) {
            if let Some(k) = points.iter().position(|p| p == pupil) {
                out[k] += fdp::pupil_shift(angle(yaw), angle(pitch), fapu.eyeball_radius());
            }
        }
        out
    };
    let Some(last_src) = f.frames.len().checked_sub(1) else {
        return Track {
            head: Vec::new(),
            fps,
            points,
            frames: vec![neutral.iter().map(|(_, p)| *p).collect()],
        };
    };
    // Saturating: NaN gives one frame, anything past the bound `MAX_FRAMES`.
    let last = last_resampled(f.frames.len(), f.fps, fps);
    let n = if last >= MAX_FRAMES as f32 {
        MAX_FRAMES
    } else if last >= 0.0 {
        last as usize + 1
    } else {
        1
    };
    // Source frames are converted as the resampling reaches them (two at a time), so the
    // conversion holds no copy of the whole file.
    let mut pair: Option<(usize, Vec<Vec3>, Vec<Vec3>)> = None;
    let mut frames = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f32 / fps * f.fps;
        let i = (t.floor() as usize).min(last_src);
        let j = (i + 1).min(last_src);
        let a = t - i as f32;
        let (p, q) = match &pair {
            Some((pi, p, q)) if *pi == i => (p, q),
            _ => {
                let p = offsets(&f.frames[i]);
                let q = offsets(&f.frames[j]);
                let (_, p, q) = pair.insert((i, p, q));
                (&*p, &*q)
            }
        };
        frames.push(p.iter().zip(q).map(|(p, q)| p.lerp(*q, a)).collect());
    }
    // The head FAPs, when the file has any.
    let turns = f.frames.iter().any(|fr| {
        fdp::HEAD_FAPS
            .iter()
            .any(|&h| fr.get(h as usize - 1).copied().flatten().is_some())
    });
    let head = if turns {
        (0..n)
            .map(|k| {
                let t = k as f32 / fps * f.fps;
                let i = (t.floor() as usize).min(last_src);
                let j = (i + 1).min(last_src);
                fdp::head_turn(&f.frames[i]).slerp(fdp::head_turn(&f.frames[j]), t - i as f32)
            })
            .collect()
    } else {
        Vec::new()
    };
    Track {
        head,
        fps,
        points,
        frames,
    }
}
