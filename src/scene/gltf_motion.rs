//! glTF 2.0 animations (`.gltf` JSON or `.glb` binary) read into a [`SourceMotion`].
//!
//! What is read, in order:
//!
//! 1. The container: a `.glb` (found by its `glTF` magic, whatever the file is called) is
//!    split into its JSON and BIN chunks, every length checked against the file; anything
//!    else is JSON text. JSON errors carry the line and column of a `.gltf`.
//! 2. The skeleton: the joints of the file's first skin, or without a skin every node a
//!    translation, rotation or scale channel of any animation targets, plus the nodes that
//!    connect them, parents first. Nodes above the topmost joints (an `Armature` node with
//!    Blender's Z-up rotation and 0.01 scale) are not joints: their transform is folded into
//!    each top joint (its rotation premultiplied onto the joint's rotations, its whole
//!    transform applied to the joint's translations). A joint's own uniform scale is folded
//!    into its descendants' translations; non-uniform and animated scales are ignored with
//!    one warning.
//! 3. The chosen animation's channels: their accessors are decoded (float, or normalized
//!    integers, with `byteStride`, `byteOffset` and sparse substitution) from buffers read
//!    through the [`AssetSource`] (a `.glb`'s BIN chunk, a base64 `data:` URI, or a file
//!    beside the glTF file), each read bounded by the buffer it reads.
//! 4. Sampling: every joint at the caller's rate from the earliest key of any channel to the
//!    latest, LINEAR (slerp for rotations), STEP or CUBICSPLINE (Hermite), holding the first
//!    and last keys outside a channel's own range.
//!
//! glTF is in metres and Y-up, which the motion records. Every count is checked before
//! anything is allocated for it, and a file is refused, never a panic.

use std::collections::{HashMap, HashSet};
use std::path::{Component, Path, PathBuf};
use std::rc::Rc;

use glam::{Mat4, Quat, Vec3, Vec4};
use gltf::json::accessor::{ComponentType, Type};
use gltf::json::animation::{Interpolation, Property};
use gltf::json::validation::Checked;
use gltf::json::Root;

use super::error::{self, LoadError};
use super::source::{self, AssetSource};
use super::{MAX_CLIP_ROTATIONS, MAX_JOINTS};
use crate::rig::{SourceMotion, UpAxis, NO_PARENT};

/// The longest animation read, in seconds (at the caller's rate).
pub const MAX_SECONDS: f64 = 3600.0;
/// The highest sampling rate accepted, in frames per second.
pub const MAX_FPS: f64 = 1000.0;
/// The most accessor values (components: a rotation key is four) decoded from one file:
/// 32M values, 128 MB, about ten minutes of a 60-joint capture at 120 keys a second.
pub const MAX_KEY_VALUES: usize = 4 * MAX_CLIP_ROTATIONS;
/// The most values of one accessor that has no buffer view (all zeros, maybe with sparse
/// substitutions): such an accessor costs no file bytes, so it has its own, smaller bound.
pub const MAX_ZERO_VALUES: usize = 1 << 20;

/// Which animation of a file to play.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AnimationChoice<'a> {
    /// The first animation in the file.
    First,
    /// The animation with this name (or `#N`, the N-th from 0, when no animation is called
    /// that).
    Name(&'a str),
    /// The N-th animation, from 0.
    Index(usize),
}

/// An animation read from a glTF file.
#[derive(Clone, Debug)]
pub struct GltfMotion {
    /// The chosen animation, sampled.
    pub motion: SourceMotion,
    /// The chosen animation's name, or `#N` when it has none.
    pub animation: String,
    /// The names of all animations in the file, in file order (`#N` for unnamed ones).
    pub animations: Vec<String>,
    /// What was read but not used (scale channels, morph weights, channels on nodes outside
    /// the skeleton): not fatal, for the user to see.
    pub warnings: Vec<LoadError>,
}

/// Reads the animations of a `.gltf` or `.glb` file (`bytes` as read; `path` names it, and
/// relative buffer URIs resolve against it through `src`). Returns the chosen animation as a
/// [`SourceMotion`] sampled at `fps`, the names of all animations in the file, and warnings.
pub fn load_gltf_motion(
    src: &dyn AssetSource,
    path: &Path,
    bytes: &[u8],
    choice: AnimationChoice,
    fps: f64,
) -> Result<GltfMotion, LoadError> {
    if !(fps.is_finite() && fps > 0.0 && fps <= MAX_FPS) {
        return Err(LoadError::file(
            path,
            format!("sampling rate {fps} fps: expected a rate above 0 and at most {MAX_FPS}"),
        ));
    }
    let (root, ctx, bin) = open(path, bytes)?;

    let animations: Vec<String> = root
        .animations
        .iter()
        .enumerate()
        .map(|(i, a)| animation_name(a.name.as_deref(), i))
        .collect();
    let chosen = choose(&ctx, &animations, choice)?;
    let mut warnings = Vec::new();

    let parents = node_parents(&ctx, &root)?;
    let skeleton = Skeleton::select(&ctx, &root, &parents, &mut warnings)?;
    let mut reader = Reader {
        ctx: &ctx,
        root: &root,
        src,
        bin,
        buffers: HashMap::new(),
        inputs: HashMap::new(),
        budget: MAX_KEY_VALUES,
    };
    let anim = Anim::read(&mut reader, &skeleton, chosen, &animations, &mut warnings)?;
    if let Some(w) = skeleton.scale_warning(&anim) {
        warnings.push(LoadError::file(path, w));
    }
    let motion = sample(&ctx, &skeleton, &anim, fps)?;
    let animation = animations.get(chosen).cloned().unwrap_or_default();
    Ok(GltfMotion {
        motion,
        animation,
        animations,
        warnings,
    })
}

fn animation_name(name: Option<&str>, index: usize) -> String {
    match name {
        Some(n) if !n.is_empty() => n.to_string(),
        _ => format!("#{index}"),
    }
}

/// Names as a list for a message: `` `Walk`, `Jump` ``, cut after 20.
fn name_list(names: &[String]) -> String {
    let mut s: Vec<String> = names.iter().take(20).map(|n| format!("`{n}`")).collect();
    if names.len() > 20 {
        s.push(format!("… ({} in all)", names.len()));
    }
    s.join(", ")
}

fn choose(ctx: &Ctx, names: &[String], choice: AnimationChoice) -> Result<usize, LoadError> {
    if names.is_empty() {
        return Err(ctx.err(
            &[K("animations")],
            "the file has no animations: expected at least one (export with animation enabled)",
        ));
    }
    match choice {
        AnimationChoice::First => Ok(0),
        AnimationChoice::Index(i) if i < names.len() => Ok(i),
        AnimationChoice::Index(i) => Err(ctx.err(
            &[K("animations")],
            format!(
                "animation #{i} does not exist: the file has {} animation{} ({})",
                names.len(),
                if names.len() == 1 { "" } else { "s" },
                name_list(names)
            ),
        )),
        AnimationChoice::Name(want) => names
            .iter()
            .position(|n| n == want)
            .or_else(|| {
                let i: usize = want.strip_prefix('#')?.parse().ok()?;
                (i < names.len()).then_some(i)
            })
            .ok_or_else(|| {
                ctx.err(
                    &[K("animations")],
                    format!(
                        "no animation is called `{want}`: the file has {}",
                        name_list(names)
                    ),
                )
            }),
    }
}

// ---------------------------------------------------------------------------------------
// Container and JSON

const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;

/// The first `N` bytes of `b` (zero-padded when shorter, which the callers rule out).
fn arr<const N: usize>(b: &[u8]) -> [u8; N] {
    let mut a = [0u8; N];
    for (d, s) in a.iter_mut().zip(b) {
        *d = *s;
    }
    a
}

fn u32_at(bytes: &[u8], at: usize) -> Option<u32> {
    let end = at.checked_add(4)?;
    bytes.get(at..end).map(|b| u32::from_le_bytes(arr(b)))
}

/// Splits a `.glb` into its JSON chunk and BIN chunk (if any); unknown chunks are skipped,
/// as the format asks.
fn split_glb<'a>(path: &Path, bytes: &'a [u8]) -> Result<(&'a [u8], Option<&'a [u8]>), LoadError> {
    let err = |msg: String| LoadError::file(path, msg);
    let (Some(version), Some(length)) = (u32_at(bytes, 4), u32_at(bytes, 8)) else {
        return Err(err(format!(
            "is {} bytes, too short for a .glb header (12 bytes): the file is truncated",
            bytes.len()
        )));
    };
    if version != 2 {
        return Err(err(format!(
            "is a version {version} .glb: expected version 2 (glTF 2.0)"
        )));
    }
    let length = length as usize;
    if length > bytes.len() {
        return Err(err(format!(
            "the .glb header says the file is {length} bytes but it is {} bytes: the file is truncated",
            bytes.len()
        )));
    }
    let data = bytes.get(..length).unwrap_or(bytes);
    let mut pos = 12usize;
    let mut json = None;
    let mut bin = None;
    let mut k = 0usize;
    while pos < data.len() {
        let (Some(clen), Some(ctype)) = (u32_at(data, pos), u32_at(data, pos + 4)) else {
            return Err(err(format!(
                "chunk {k} at byte {pos}: the chunk header (8 bytes) runs past the end of the .glb ({} bytes): the file is truncated",
                data.len()
            )));
        };
        let kind = match ctype {
            CHUNK_JSON => "JSON",
            CHUNK_BIN => "BIN",
            _ => "unknown",
        };
        let start = pos + 8;
        let end = start.saturating_add(clen as usize);
        let Some(body) = data.get(start..end) else {
            return Err(err(format!(
                "chunk {k} ({kind}) at byte {pos} says it holds {clen} bytes but only {} remain in the .glb: the file is truncated or damaged",
                data.len() - start.min(data.len())
            )));
        };
        match (k, ctype) {
            (0, CHUNK_JSON) => json = Some(body),
            (0, _) => {
                return Err(err(format!(
                    "the first chunk is of type {ctype:#010x} ({kind}): expected the JSON chunk"
                )))
            }
            (1, CHUNK_BIN) => bin = Some(body),
            _ => {}
        }
        pos = end;
        k += 1;
    }
    let json = json.ok_or_else(|| err("the .glb has no JSON chunk".to_string()))?;
    Ok((json, bin))
}

/// Character column of a serde_json error (which counts bytes on its line).
fn char_column(text: &[u8], line: usize, byte_col: usize) -> usize {
    let mut start = 0usize;
    for _ in 1..line {
        match text
            .get(start..)
            .and_then(|t| t.iter().position(|&b| b == b'\n'))
        {
            Some(p) => start += p + 1,
            None => break,
        }
    }
    let end = start
        .saturating_add(byte_col.saturating_sub(1))
        .min(text.len());
    let prefix = text.get(start..end).unwrap_or(&[]);
    String::from_utf8_lossy(prefix).chars().count() + 1
}

fn parse_json(path: &Path, json: &[u8], glb: bool, bom: bool) -> Result<Root, LoadError> {
    Root::from_slice(json).map_err(|e| {
        let full = e.to_string();
        let msg = match full.rfind(" at line ") {
            Some(k) => &full[..k],
            None => full.as_str(),
        };
        let line = e.line().max(1);
        if glb {
            LoadError::file(
                path,
                format!(
                    "JSON chunk, line {line} column {}: {msg}",
                    e.column().max(1)
                ),
            )
        } else {
            let mut col = char_column(json, line, e.column());
            if bom && line == 1 {
                col += 1;
            }
            LoadError::at(
                path,
                line,
                Some(col),
                format!("{msg}: expected glTF 2.0 JSON"),
            )
        }
    })
}

/// A step of a JSON path: an object member or an array element.
#[derive(Clone, Copy, Debug)]
enum Seg {
    K(&'static str),
    I(usize),
}
use Seg::{I, K};

/// Reads the container and the document, shared by bodies and animations: a `.glb` (found
/// by its magic) split into its chunks, a UTF-8 byte-order mark set aside, the JSON parsed
/// and its asset version checked. Returns the document, where its errors point, and the
/// BIN chunk.
fn open<'a>(
    path: &'a Path,
    bytes: &'a [u8],
) -> Result<(Root, Ctx<'a>, Option<&'a [u8]>), LoadError> {
    let glb = bytes.starts_with(b"glTF");
    let (json, bin) = if glb {
        split_glb(path, bytes)?
    } else {
        (bytes, None)
    };
    let (json, bom) = match json.strip_prefix(b"\xEF\xBB\xBF") {
        Some(rest) => (rest, true),
        None => (json, false),
    };
    let root = parse_json(path, json, glb, bom)?;
    let ctx = Ctx {
        path,
        // A successful parse means valid UTF-8.
        text: if glb {
            None
        } else {
            std::str::from_utf8(json).ok()
        },
        bom,
    };
    check_asset(&ctx, &root)?;
    Ok((root, ctx, bin))
}

/// Where errors point: the file, and for a `.gltf` its text, so an error about
/// `animations[0].channels[2]` gets that element's line.
struct Ctx<'a> {
    path: &'a Path,
    text: Option<&'a str>,
    bom: bool,
}

impl Ctx<'_> {
    fn err(&self, at: &[Seg], msg: impl Into<String>) -> LoadError {
        match self.text {
            Some(text) => {
                let offset = locate(text.as_bytes(), at);
                let (line, mut col) = error::position(text, offset);
                if self.bom && line == 1 {
                    col += 1;
                }
                LoadError::at(self.path, line, Some(col), msg)
            }
            None => LoadError::file(self.path, msg),
        }
    }
}

fn skip_ws(b: &[u8], mut i: usize) -> usize {
    while b
        .get(i)
        .is_some_and(|c| matches!(c, b' ' | b'\t' | b'\r' | b'\n'))
    {
        i += 1;
    }
    i
}

/// `b[i]` is a `"`: the offset after the closing quote.
fn skip_string(b: &[u8], mut i: usize) -> usize {
    i += 1;
    while let Some(&c) = b.get(i) {
        match c {
            b'\\' => i += 2,
            b'"' => return i + 1,
            _ => i += 1,
        }
    }
    b.len()
}

/// The offset after the JSON value at `i` (the text parsed, so it is well formed).
fn skip_value(b: &[u8], mut i: usize) -> usize {
    match b.get(i) {
        Some(b'"') => skip_string(b, i),
        Some(b'{' | b'[') => {
            let mut depth = 0usize;
            while let Some(&c) = b.get(i) {
                match c {
                    b'"' => {
                        i = skip_string(b, i);
                        continue;
                    }
                    b'{' | b'[' => depth += 1,
                    b'}' | b']' => {
                        depth = depth.saturating_sub(1);
                        if depth == 0 {
                            return i + 1;
                        }
                    }
                    _ => {}
                }
                i += 1;
            }
            b.len()
        }
        _ => {
            while b
                .get(i)
                .is_some_and(|c| !matches!(c, b',' | b'}' | b']' | b' ' | b'\t' | b'\r' | b'\n'))
            {
                i += 1;
            }
            i
        }
    }
}

/// Byte offset of the value at `path` in well-formed JSON, or of the deepest part of the
/// path that exists.
fn locate(b: &[u8], path: &[Seg]) -> usize {
    let mut at = skip_ws(b, 0);
    for seg in path {
        let found = match *seg {
            K(key) => {
                if b.get(at) != Some(&b'{') {
                    None
                } else {
                    let mut i = skip_ws(b, at + 1);
                    let mut found = None;
                    while b.get(i) == Some(&b'"') {
                        let end = skip_string(b, i);
                        let name = b.get(i + 1..end.saturating_sub(1)).unwrap_or(&[]);
                        i = skip_ws(b, end);
                        if b.get(i) != Some(&b':') {
                            break;
                        }
                        i = skip_ws(b, i + 1);
                        if name == key.as_bytes() {
                            found = Some(i);
                            break;
                        }
                        i = skip_ws(b, skip_value(b, i));
                        if b.get(i) != Some(&b',') {
                            break;
                        }
                        i = skip_ws(b, i + 1);
                    }
                    found
                }
            }
            I(n) => {
                if b.get(at) != Some(&b'[') {
                    None
                } else {
                    let mut i = skip_ws(b, at + 1);
                    let mut found = None;
                    let mut k = 0usize;
                    while i < b.len() && b.get(i) != Some(&b']') {
                        if k == n {
                            found = Some(i);
                            break;
                        }
                        i = skip_ws(b, skip_value(b, i));
                        if b.get(i) != Some(&b',') {
                            break;
                        }
                        i = skip_ws(b, i + 1);
                        k += 1;
                    }
                    found
                }
            }
        };
        match found {
            Some(i) => at = i,
            None => break,
        }
    }
    at.min(b.len())
}

fn check_asset(ctx: &Ctx, root: &Root) -> Result<(), LoadError> {
    let version = &root.asset.version;
    if version.split('.').next() != Some("2") {
        return Err(ctx.err(
            &[K("asset"), K("version")],
            format!("glTF version `{version}`: expected 2.x"),
        ));
    }
    for (i, ext) in root.extensions_required.iter().enumerate() {
        if ext.ends_with("_meshopt_compression") {
            return Err(ctx.err(
                &[K("extensionsRequired"), I(i)],
                format!(
                    "the file requires `{ext}`, which Drape does not decode: export without compression"
                ),
            ));
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Bodies

/// The most vertices a glTF body may have (indices are decoded exactly up to 2^24).
pub const MAX_BODY_VERTICES: usize = 1 << 24;

/// A body read from a glTF file, for `drape fit`: its meshes and its first skin's joints.
#[derive(Clone, Debug)]
pub struct GltfBody {
    /// Every triangle primitive of every mesh node, merged, in the file's space (metres, Y
    /// up): a skinned mesh posed by its skin at the nodes' rest transforms, any other by its
    /// node's world transform.
    pub mesh: crate::geometry::TriMesh,
    /// The first skin's joints (node names, or `node N`), parents first as the file lists
    /// them: empty without a skin.
    pub joint_names: Vec<String>,
    /// Parent of each joint within `joint_names` ([`NO_PARENT`] for a top joint).
    pub joint_parents: Vec<u32>,
    /// Rest world position of each joint, metres.
    pub joint_positions: Vec<Vec3>,
    /// Per vertex of `mesh`, its skin weights as the file has them: up to four (index into
    /// `joint_names`, weight), unused slots at weight 0. A vertex of a primitive of another
    /// skin is weighted to the first skin's joints at or above that skin's joints; one of
    /// an unskinned mesh node, wholly to the joint at or above its node; all zero where the
    /// first skin has none. Empty without a skin.
    pub weights: Vec<[(u32, f32); 4]>,
    /// How many animations the file has (`motion.clip` can play them).
    pub animations: usize,
    /// Primitives left out (points, lines) and the like.
    pub warnings: Vec<LoadError>,
}

/// Reads the meshes and the first skin of a `.gltf` or `.glb` body.
pub fn load_gltf_body(
    src: &dyn AssetSource,
    path: &Path,
    bytes: &[u8],
) -> Result<GltfBody, LoadError> {
    use gltf::json::mesh::{Mode, Semantic};
    let (root, ctx, bin) = open(path, bytes)?;
    let parents = node_parents(&ctx, &root)?;
    let mut memo = HashMap::new();
    let mut world = Vec::with_capacity(root.nodes.len());
    for i in 0..root.nodes.len() {
        world.push(world_of(&ctx, &root, &parents, i, &mut memo)?.0);
    }
    let mut reader = Reader {
        ctx: &ctx,
        root: &root,
        src,
        bin,
        buffers: HashMap::new(),
        inputs: HashMap::new(),
        budget: MAX_KEY_VALUES,
    };
    let mut warnings = Vec::new();
    let mut mesh = crate::geometry::TriMesh::default();
    let (joint_names, joint_parents, joint_positions) = skin_joints(&ctx, &root, &parents, &world)?;
    // Each node's joint of the first skin: itself or its nearest ancestor among them.
    let first: Vec<usize> = root
        .skins
        .first()
        .map(|s| s.joints.iter().map(|j| j.value()).collect())
        .unwrap_or_default();
    let joint_of_node = |n: usize| -> Option<u32> {
        let mut p = Some(n);
        while let Some(q) = p {
            if let Some(k) = first.iter().position(|&f| f == q) {
                return Some(k as u32);
            }
            p = parents.get(q).copied().flatten();
        }
        None
    };
    let mut weights: Vec<[(u32, f32); 4]> = Vec::new();
    // Per vertex, TEXCOORD_0 (OBJ's convention, v up), while every primitive has one.
    let mut uvs: Option<Vec<glam::Vec2>> = Some(Vec::new());
    for (ni, node) in root.nodes.iter().enumerate() {
        let Some(mi) = node.mesh.map(|m| m.value()) else {
            continue;
        };
        let Some(m) = root.meshes.get(mi) else {
            return Err(ctx.err(
                &[K("nodes"), I(ni), K("mesh")],
                format!(
                    "node {ni} names mesh {mi}, but the file has {} meshes",
                    root.meshes.len()
                ),
            ));
        };
        // A skinned mesh is posed by its joints: joint world × inverse bind matrix.
        let skin = match node.skin.map(|s| s.value()) {
            Some(si) => {
                let Some(skin) = root.skins.get(si) else {
                    return Err(ctx.err(
                        &[K("nodes"), I(ni), K("skin")],
                        format!(
                            "node {ni} names skin {si}, but the file has {} skins",
                            root.skins.len()
                        ),
                    ));
                };
                let ibm = match skin.inverse_bind_matrices.map(|a| a.value()) {
                    Some(a) => {
                        let at = [K("skins"), I(si), K("inverseBindMatrices")];
                        let (v, layout) = reader.read(a, &at)?;
                        if layout.comps != 16 || layout.count < skin.joints.len() {
                            return Err(ctx.err(
                                &at,
                                format!(
                                    "skin {si}: inverseBindMatrices holds {} × {}: expected {} MAT4",
                                    layout.count,
                                    type_name(layout.ty),
                                    skin.joints.len()
                                ),
                            ));
                        }
                        v.chunks_exact(16).map(Mat4::from_cols_slice).collect()
                    }
                    None => vec![Mat4::IDENTITY; skin.joints.len()],
                };
                let mut mats = Vec::with_capacity(skin.joints.len());
                let mut to_first = Vec::with_capacity(skin.joints.len());
                for (k, j) in skin.joints.iter().enumerate() {
                    let Some(w) = world.get(j.value()) else {
                        return Err(ctx.err(
                            &[K("skins"), I(si), K("joints"), I(k)],
                            format!(
                                "skin {si} names joint node {}, but the file has {} nodes",
                                j.value(),
                                root.nodes.len()
                            ),
                        ));
                    };
                    mats.push(*w * ibm[k]);
                    to_first.push(joint_of_node(j.value()));
                }
                Some((mats, to_first))
            }
            None => None,
        };
        let node_joint = joint_of_node(ni);
        for (pi, prim) in m.primitives.iter().enumerate() {
            let here = |f: &'static str| [K("meshes"), I(mi), K("primitives"), I(pi), K(f)];
            match prim.mode {
                Checked::Valid(Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) => {}
                _ => {
                    warnings.push(ctx.err(
                        &here("mode"),
                        format!(
                            "mesh {mi} primitive {pi} is points or lines: left out of the body"
                        ),
                    ));
                    continue;
                }
            }
            let attr = |s: Semantic| prim.attributes.get(&Checked::Valid(s)).map(|a| a.value());
            let Some(pa) = attr(Semantic::Positions) else {
                return Err(ctx.err(
                    &here("attributes"),
                    format!("mesh {mi} primitive {pi} has no POSITION: expected vertex positions"),
                ));
            };
            let (pos, layout) = reader.read(pa, &here("attributes"))?;
            if layout.comps != 3 {
                return Err(ctx.err(
                    &here("attributes"),
                    format!(
                        "mesh {mi} primitive {pi}: POSITION is {}: expected VEC3",
                        type_name(layout.ty)
                    ),
                ));
            }
            let n = layout.count;
            let base = mesh.positions.len();
            if base + n > MAX_BODY_VERTICES {
                return Err(ctx.err(
                    &here("attributes"),
                    format!("the body has more than {MAX_BODY_VERTICES} vertices: expected at most that many"),
                ));
            }
            let skinned = match (&skin, attr(Semantic::Joints(0)), attr(Semantic::Weights(0))) {
                (Some((mats, to_first)), Some(ja), Some(wa)) => {
                    let (js, jl) = reader.read(ja, &here("attributes"))?;
                    let (ws, wl) = reader.read(wa, &here("attributes"))?;
                    if jl.comps != 4 || wl.comps != 4 || jl.count != n || wl.count != n {
                        return Err(ctx.err(
                            &here("attributes"),
                            format!("mesh {mi} primitive {pi}: JOINTS_0 and WEIGHTS_0 must be VEC4 with one element per vertex ({n})"),
                        ));
                    }
                    Some((mats, to_first, js, ws))
                }
                _ => None,
            };
            for v in 0..n {
                let p = Vec3::new(pos[3 * v], pos[3 * v + 1], pos[3 * v + 2]);
                let mut own = [(0u32, 0.0f32); 4];
                let placed = match &skinned {
                    Some((mats, to_first, js, ws)) => {
                        let mut acc = Vec3::ZERO;
                        let mut total = 0.0;
                        for k in 0..4 {
                            let w = ws[4 * v + k];
                            let j = js[4 * v + k] as usize;
                            // NaN and negative weights count as none.
                            if w > 0.0 {
                                let Some(m) = mats.get(j) else {
                                    return Err(ctx.err(
                                        &here("attributes"),
                                        format!("mesh {mi} primitive {pi}: vertex {v} names joint {j} of a skin with {}", mats.len()),
                                    ));
                                };
                                acc += m.transform_point3(p) * w;
                                total += w;
                                if let Some(Some(f)) = to_first.get(j) {
                                    own[k] = (*f, w);
                                }
                            }
                        }
                        if total > 1e-6 {
                            acc / total
                        } else {
                            world[ni].transform_point3(p)
                        }
                    }
                    None => {
                        if let Some(f) = node_joint {
                            own[0] = (f, 1.0);
                        }
                        world[ni].transform_point3(p)
                    }
                };
                if !placed.is_finite() || placed.abs().max_element() > 1e4 {
                    return Err(ctx.err(
                        &here("attributes"),
                        format!("mesh {mi} primitive {pi}: vertex {v} lands at ({:.1}, {:.1}, {:.1}): expected a body within 10 km of the origin", placed.x, placed.y, placed.z),
                    ));
                }
                mesh.positions.push(placed);
                if !first.is_empty() {
                    weights.push(own);
                }
            }
            match (attr(Semantic::TexCoords(0)), uvs.as_mut()) {
                (Some(ta), Some(list)) => {
                    let (t, tl) = reader.read(ta, &here("attributes"))?;
                    if tl.comps != 2 || tl.count != n {
                        return Err(ctx.err(
                            &here("attributes"),
                            format!("mesh {mi} primitive {pi}: TEXCOORD_0 must be VEC2 with one element per vertex ({n})"),
                        ));
                    }
                    list.extend(t.chunks_exact(2).map(|c| glam::Vec2::new(c[0], 1.0 - c[1])));
                }
                _ => uvs = None,
            }
            let idx: Vec<u32> = match prim.indices.map(|a| a.value()) {
                Some(ia) => {
                    let (iv, il) = reader.read(ia, &here("indices"))?;
                    if il.comps != 1 {
                        return Err(ctx.err(
                            &here("indices"),
                            format!("mesh {mi} primitive {pi}: indices must be SCALAR"),
                        ));
                    }
                    let mut out = Vec::with_capacity(iv.len());
                    for (k, x) in iv.iter().enumerate() {
                        if !(x.is_finite() && *x >= 0.0 && (*x as usize) < n) {
                            return Err(ctx.err(
                                &here("indices"),
                                format!("mesh {mi} primitive {pi}: index {k} is {x}, but the primitive has {n} vertices"),
                            ));
                        }
                        out.push(*x as u32);
                    }
                    out
                }
                None => (0..n as u32).collect(),
            };
            let tri = |a: u32, b: u32, c: u32| [a + base as u32, b + base as u32, c + base as u32];
            match prim.mode {
                Checked::Valid(Mode::TriangleStrip) => {
                    for k in 2..idx.len() {
                        let (a, b, c) = (idx[k - 2], idx[k - 1], idx[k]);
                        mesh.triangles.push(if k % 2 == 0 {
                            tri(a, b, c)
                        } else {
                            tri(b, a, c)
                        });
                    }
                }
                Checked::Valid(Mode::TriangleFan) => {
                    for k in 2..idx.len() {
                        mesh.triangles.push(tri(idx[0], idx[k - 1], idx[k]));
                    }
                }
                _ => {
                    for t in idx.chunks_exact(3) {
                        mesh.triangles.push(tri(t[0], t[1], t[2]));
                    }
                }
            }
        }
    }
    weld(&mut mesh, &mut weights, uvs);
    if mesh.triangles.is_empty() {
        return Err(ctx.err(
            &[K("meshes")],
            "no triangles in any mesh node: expected a body mesh",
        ));
    }
    Ok(GltfBody {
        mesh,
        joint_names,
        joint_parents,
        joint_positions,
        weights,
        animations: root.animations.len(),
        warnings,
    })
}

/// Joins the vertices exporters split where a UV or a normal changes (at the same place,
/// to a micrometre), so the cloth made of the mesh does not open along its seams: each
/// triangle then names the first of the coincident vertices, which keeps its weights. The
/// UVs, when every primitive has them, stay per corner (seams kept apart for drawing and
/// export). Triangles left with a repeated vertex are dropped.
fn weld(
    mesh: &mut crate::geometry::TriMesh,
    weights: &mut Vec<[(u32, f32); 4]>,
    uvs: Option<Vec<glam::Vec2>>,
) {
    let mut first: HashMap<[i64; 3], u32> = HashMap::with_capacity(mesh.positions.len());
    let mut remap = Vec::with_capacity(mesh.positions.len());
    let mut positions = Vec::new();
    let mut kept_weights = Vec::new();
    for (i, p) in mesh.positions.iter().enumerate() {
        // Positions are bounded (10 km) before they get here, so the keys fit.
        let key = (*p * 1e6).round().as_i64vec3().to_array();
        let next = positions.len() as u32;
        let k = *first.entry(key).or_insert(next);
        if k == next {
            positions.push(*p);
            if let Some(w) = weights.get(i) {
                kept_weights.push(*w);
            }
        }
        remap.push(k);
    }
    let uvs = uvs.filter(|u| u.len() == mesh.positions.len());
    let mut triangles = Vec::with_capacity(mesh.triangles.len());
    let mut corner_uvs = Vec::new();
    for t in &mesh.triangles {
        let w = t.map(|i| remap[i as usize]);
        if w[0] == w[1] || w[1] == w[2] || w[0] == w[2] {
            continue;
        }
        triangles.push(w);
        if let Some(u) = &uvs {
            corner_uvs.push(t.map(|i| u[i as usize]));
        }
    }
    let mut vertex_uvs = Vec::new();
    if uvs.is_some() {
        // One UV per welded vertex, the last a corner gave it (as the OBJ reader does).
        vertex_uvs = vec![glam::Vec2::ZERO; positions.len()];
        for (t, c) in triangles.iter().zip(&corner_uvs) {
            for (v, uv) in t.iter().zip(c) {
                vertex_uvs[*v as usize] = *uv;
            }
        }
    }
    mesh.positions = positions;
    mesh.triangles = triangles;
    mesh.corner_uvs = corner_uvs;
    mesh.uvs = vertex_uvs;
    *weights = kept_weights;
}

/// A skeleton for a bare body mesh, from a `.gltf` or `.glb` file.
#[derive(Clone, Debug)]
pub struct GltfSkeleton {
    /// Joint names (node names, or `node N`), parents first.
    pub names: Vec<String>,
    /// Parent of each joint within `names` ([`NO_PARENT`] for a top joint).
    pub parents: Vec<u32>,
    /// Rest world position of each joint, in the file's space.
    pub positions: Vec<Vec3>,
}

/// Reads the joints of a `.gltf` or `.glb` skeleton at their rest transforms: the first
/// skin's joints, or, in a file without a skin (an armature exported alone), every node that
/// carries no mesh or camera. Meshes, animations and buffers are not read.
pub fn load_gltf_skeleton(path: &Path, bytes: &[u8]) -> Result<GltfSkeleton, LoadError> {
    let (root, ctx, _) = open(path, bytes)?;
    let parents = node_parents(&ctx, &root)?;
    let mut memo = HashMap::new();
    let mut world = Vec::with_capacity(root.nodes.len());
    for i in 0..root.nodes.len() {
        world.push(world_of(&ctx, &root, &parents, i, &mut memo)?.0);
    }
    let (names, parents, positions) = if root.skins.is_empty() {
        let nodes: Vec<usize> = (0..root.nodes.len())
            .filter(|&i| root.nodes[i].mesh.is_none() && root.nodes[i].camera.is_none())
            .collect();
        if nodes.len() > MAX_JOINTS {
            return Err(ctx.err(
                &[K("nodes")],
                format!(
                    "{} nodes would be joints: expected at most {MAX_JOINTS}",
                    nodes.len()
                ),
            ));
        }
        joints_of_nodes(&root, &parents, &world, &nodes)
    } else {
        skin_joints(&ctx, &root, &parents, &world)?
    };
    if names.is_empty() {
        return Err(ctx.err(
            &[K("nodes")],
            "no joints: expected a skin or a node hierarchy (an armature)",
        ));
    }
    Ok(GltfSkeleton {
        names,
        parents,
        positions,
    })
}

type Joints = (Vec<String>, Vec<u32>, Vec<Vec3>);

/// The first skin's joints (none without a skin), bounded by [`MAX_JOINTS`].
fn skin_joints(
    ctx: &Ctx,
    root: &Root,
    parents: &[Option<usize>],
    world: &[Mat4],
) -> Result<Joints, LoadError> {
    let Some(skin) = root.skins.first() else {
        return Ok(Default::default());
    };
    if skin.joints.len() > MAX_JOINTS {
        return Err(ctx.err(
            &[K("skins"), I(0), K("joints")],
            format!(
                "skin 0 has {} joints: expected at most {MAX_JOINTS}",
                skin.joints.len()
            ),
        ));
    }
    let nodes: Vec<usize> = skin.joints.iter().map(|j| j.value()).collect();
    Ok(joints_of_nodes(root, parents, world, &nodes))
}

/// Names, parents (the nearest ancestor among `nodes`) and rest world positions of `nodes`.
fn joints_of_nodes(
    root: &Root,
    parents: &[Option<usize>],
    world: &[Mat4],
    nodes: &[usize],
) -> Joints {
    let mut out: Joints = Default::default();
    for &j in nodes {
        out.0
            .push(match root.nodes.get(j).and_then(|n| n.name.clone()) {
                Some(n) if !n.is_empty() => n,
                _ => format!("node {j}"),
            });
        let mut p = parents.get(j).copied().flatten();
        let mut parent = NO_PARENT;
        while let Some(q) = p {
            if let Some(k) = nodes.iter().position(|&n| n == q) {
                parent = k as u32;
                break;
            }
            p = parents.get(q).copied().flatten();
        }
        out.1.push(parent);
        out.2
            .push(world.get(j).map_or(Vec3::ZERO, |w| w.w_axis.truncate()));
    }
    out
}

// ---------------------------------------------------------------------------------------
// Nodes and the skeleton

/// The display name of node `i` in messages.
fn node_label(root: &Root, i: usize) -> String {
    match root.nodes.get(i).and_then(|n| n.name.as_deref()) {
        Some(n) if !n.is_empty() => format!("`{n}`"),
        _ => format!("node {i}"),
    }
}

/// Each node's parent, checking that the nodes form trees.
fn node_parents(ctx: &Ctx, root: &Root) -> Result<Vec<Option<usize>>, LoadError> {
    let n = root.nodes.len();
    let mut parent: Vec<Option<usize>> = vec![None; n];
    for (p, node) in root.nodes.iter().enumerate() {
        for (k, c) in node.children.iter().flatten().enumerate() {
            let c = c.value();
            let at = [K("nodes"), I(p), K("children"), I(k)];
            if c >= n {
                return Err(ctx.err(
                    &at,
                    format!(
                        "{} names child node {c}, but the file has {n} nodes",
                        node_label(root, p)
                    ),
                ));
            }
            if c == p {
                return Err(ctx.err(
                    &at,
                    format!("{} names itself as its child", node_label(root, p)),
                ));
            }
            if let Some(q) = parent.get(c).copied().flatten() {
                if q == p {
                    return Err(ctx.err(
                        &at,
                        format!(
                            "{} lists {} as its child twice",
                            node_label(root, p),
                            node_label(root, c)
                        ),
                    ));
                }
                return Err(ctx.err(
                    &at,
                    format!(
                        "{} is a child of both {} and {}: expected each node to have at most one parent",
                        node_label(root, c),
                        node_label(root, q),
                        node_label(root, p)
                    ),
                ));
            }
            if let Some(slot) = parent.get_mut(c) {
                *slot = Some(p);
            }
        }
    }
    // With one parent each, a node that never reaches a root is on a cycle.
    let mut state = vec![0u8; n]; // 0 unseen, 1 on the current walk, 2 reaches a root
    let mut walk = Vec::new();
    for start in 0..n {
        walk.clear();
        let mut i = Some(start);
        while let Some(j) = i {
            match state.get(j).copied() {
                Some(0) => {
                    if let Some(s) = state.get_mut(j) {
                        *s = 1;
                    }
                    walk.push(j);
                    i = parent.get(j).copied().flatten();
                }
                Some(1) => {
                    return Err(ctx.err(
                        &[K("nodes"), I(j)],
                        format!(
                            "{} is its own ancestor: the node hierarchy has a cycle",
                            node_label(root, j)
                        ),
                    ))
                }
                _ => break,
            }
        }
        for &j in &walk {
            if let Some(s) = state.get_mut(j) {
                *s = 2;
            }
        }
    }
    Ok(parent)
}

/// A node's rest transform.
#[derive(Clone, Copy, Debug)]
struct Local {
    mat: Mat4,
    t: Vec3,
    r: Quat,
    s: Vec3,
}

fn node_local(ctx: &Ctx, root: &Root, i: usize) -> Result<Local, LoadError> {
    let Some(node) = root.nodes.get(i) else {
        return Err(ctx.err(&[K("nodes")], format!("node {i} does not exist")));
    };
    let label = || node_label(root, i);
    if let Some(m) = node.matrix {
        let at = [K("nodes"), I(i), K("matrix")];
        if m.iter().any(|v| !v.is_finite()) {
            return Err(ctx.err(
                &at,
                format!("{}: the matrix has a value that is not finite", label()),
            ));
        }
        let mat = Mat4::from_cols_array(&m);
        let det = glam::Mat3::from_mat4(mat).determinant();
        if det.is_nan() || det.abs() <= 1e-12 {
            return Err(ctx.err(
                &at,
                format!(
                    "{}: the matrix has a zero scale, so it has no rotation: expected an invertible transform",
                    label()
                ),
            ));
        }
        let (s, r, t) = mat.to_scale_rotation_translation();
        let r = r.normalize();
        if !(s.is_finite() && r.is_finite() && t.is_finite()) {
            return Err(ctx.err(
                &at,
                format!(
                    "{}: the matrix is not a rotation, scale and translation",
                    label()
                ),
            ));
        }
        return Ok(Local { mat, t, r, s });
    }
    let t = Vec3::from(node.translation.unwrap_or([0.0; 3]));
    let q = Quat::from_array(node.rotation.map_or([0.0, 0.0, 0.0, 1.0], |u| u.0));
    let s = Vec3::from(node.scale.unwrap_or([1.0; 3]));
    let (field, bad) = if !t.is_finite() {
        ("translation", "the translation is not finite")
    } else if !(q.is_finite() && q.length() > 1e-6) {
        (
            "rotation",
            "the rotation is not a finite, non-zero quaternion",
        )
    } else if !s.is_finite() {
        ("scale", "the scale is not finite")
    } else {
        ("", "")
    };
    if !field.is_empty() {
        return Err(ctx.err(&[K("nodes"), I(i), K(field)], format!("{}: {bad}", label())));
    }
    let r = q.normalize();
    Ok(Local {
        mat: Mat4::from_scale_rotation_translation(s, r, t),
        t,
        r,
        s,
    })
}

/// The uniform factor of a scale, or `None` when it is not uniform and positive.
fn uniform(s: Vec3) -> Option<f32> {
    let tol = 1e-4 * s.x.abs().max(1e-30);
    ((s.x - s.y).abs() <= tol && (s.x - s.z).abs() <= tol && s.x > 0.0).then_some(s.x)
}

/// The joints chosen from the nodes, parents first, and what is folded into them.
struct Skeleton {
    /// Node index of each joint.
    nodes: Vec<usize>,
    /// Joint index of each node (`None` for nodes that are not joints).
    joint_of: Vec<Option<usize>>,
    /// Nodes above the topmost joints (not joints, not animated).
    above: Vec<bool>,
    names: Vec<String>,
    parents: Vec<u32>,
    rest: Vec<Local>,
    /// Per top joint, the transform of the nodes above it (identity for others).
    fold: Vec<Option<(Mat4, Quat)>>,
    /// Per joint, the factor on its translations: the uniform scales of every node above
    /// it (the folded ones included). Top joints take theirs from `fold`.
    scale: Vec<f32>,
    /// Joints whose rest scale (or, for a top joint, the scale above it) is not uniform:
    /// ignored, or for the scale above, replaced by its mean.
    odd_scales: Vec<usize>,
}

impl Skeleton {
    fn select(
        ctx: &Ctx,
        root: &Root,
        parents: &[Option<usize>],
        warnings: &mut Vec<LoadError>,
    ) -> Result<Self, LoadError> {
        let n = root.nodes.len();
        let mut seeds = Vec::new();
        if let Some(skin) = root.skins.first() {
            if root.skins.len() > 1 {
                warnings.push(LoadError::file(
                    ctx.path,
                    format!(
                        "the file has {} skins: the skeleton is the first's",
                        root.skins.len()
                    ),
                ));
            }
            for (k, j) in skin.joints.iter().enumerate() {
                let j = j.value();
                if j >= n {
                    return Err(ctx.err(
                        &[K("skins"), I(0), K("joints"), I(k)],
                        format!("skin 0 names joint node {j}, but the file has {n} nodes"),
                    ));
                }
                seeds.push(j);
            }
            if seeds.is_empty() {
                return Err(ctx.err(
                    &[K("skins"), I(0)],
                    "skin 0 has no joints: expected the skeleton's nodes",
                ));
            }
        } else {
            for a in &root.animations {
                for c in &a.channels {
                    let node = c.target.node.value();
                    let moves = matches!(
                        c.target.path,
                        Checked::Valid(
                            Property::Translation | Property::Rotation | Property::Scale
                        )
                    );
                    if moves && node < n {
                        seeds.push(node);
                    }
                }
            }
            if seeds.is_empty() {
                return Err(ctx.err(
                    &[K("animations")],
                    "the file has no skin and no animation moves a node (translation, rotation or scale): nothing to play",
                ));
            }
        }
        // 0 unknown, 1 joint, 2 above every joint.
        let mut state = vec![0u8; n];
        for &s in &seeds {
            if let Some(x) = state.get_mut(s) {
                *x = 1;
            }
        }
        let mut path = Vec::new();
        for &s in &seeds {
            path.clear();
            let mut p = parents.get(s).copied().flatten();
            let mark = loop {
                match p {
                    None => break 2,
                    Some(q) => match state.get(q).copied() {
                        Some(0) => {
                            path.push(q);
                            p = parents.get(q).copied().flatten();
                        }
                        Some(m) => break m,
                        None => break 2,
                    },
                }
            };
            for &q in &path {
                if let Some(x) = state.get_mut(q) {
                    *x = mark;
                }
            }
        }
        let count = state.iter().filter(|&&s| s == 1).count();
        if count > MAX_JOINTS {
            let at: &[Seg] = if root.skins.is_empty() {
                &[K("nodes")]
            } else {
                &[K("skins"), I(0), K("joints")]
            };
            return Err(ctx.err(
                at,
                format!("the skeleton has {count} joints: expected at most {MAX_JOINTS}"),
            ));
        }
        let is_joint = |i: usize| state.get(i) == Some(&1);
        // Parents first: depth-first from the top joints, children in file order.
        let mut order = Vec::with_capacity(count);
        let mut stack: Vec<usize> = (0..n)
            .rev()
            .filter(|&i| is_joint(i) && !parents.get(i).copied().flatten().is_some_and(is_joint))
            .collect();
        while let Some(j) = stack.pop() {
            order.push(j);
            if let Some(node) = root.nodes.get(j) {
                let kids = node.children.iter().flatten().map(|c| c.value());
                let before = stack.len();
                stack.extend(kids.filter(|&c| is_joint(c)));
                if let Some(s) = stack.get_mut(before..) {
                    s.reverse();
                }
            }
        }
        let mut joint_of = vec![None; n];
        for (k, &j) in order.iter().enumerate() {
            if let Some(x) = joint_of.get_mut(j) {
                *x = Some(k);
            }
        }
        let mut names = Vec::with_capacity(count);
        let mut used = HashSet::new();
        let mut jparents = Vec::with_capacity(count);
        let mut rest = Vec::with_capacity(count);
        let mut fold = Vec::with_capacity(count);
        let mut scale: Vec<f32> = Vec::with_capacity(count);
        // Per joint, the factor its children's translations take.
        let mut inherit: Vec<f32> = Vec::with_capacity(count);
        let mut odd_scales = Vec::new();
        let mut above_world: HashMap<usize, (Mat4, Quat)> = HashMap::new();
        for (k, &j) in order.iter().enumerate() {
            let base = match root.nodes.get(j).and_then(|n| n.name.as_deref()) {
                Some(s) if !s.is_empty() => s.to_string(),
                _ => format!("node{j}"),
            };
            let mut name = base.clone();
            let mut suffix = 2;
            while used.contains(&name) {
                name = format!("{base}_{suffix}");
                suffix += 1;
            }
            used.insert(name.clone());
            names.push(name);
            let local = node_local(ctx, root, j)?;
            let own = uniform(local.s);
            let p = parents.get(j).copied().flatten();
            let factor = match p.and_then(|p| joint_of.get(p).copied().flatten()) {
                Some(pj) => {
                    jparents.push(pj as u32);
                    fold.push(None);
                    inherit.get(pj).copied().unwrap_or(1.0)
                }
                None => {
                    jparents.push(NO_PARENT);
                    match p {
                        Some(p) => {
                            let (m, r) = world_of(ctx, root, parents, p, &mut above_world)?;
                            fold.push(Some((m, r)));
                            let m3 = glam::Mat3::from_mat4(m);
                            let cols = Vec3::new(
                                m3.x_axis.length(),
                                m3.y_axis.length(),
                                m3.z_axis.length(),
                            );
                            uniform(cols).unwrap_or_else(|| {
                                odd_scales.push(k);
                                m3.determinant().abs().cbrt()
                            })
                        }
                        None => {
                            fold.push(None);
                            1.0
                        }
                    }
                }
            };
            if own.is_none() {
                odd_scales.push(k);
            }
            odd_scales.dedup();
            scale.push(factor);
            inherit.push(factor * own.unwrap_or(1.0));
            rest.push(local);
        }
        Ok(Self {
            nodes: order,
            joint_of,
            above: state.iter().map(|&s| s == 2).collect(),
            names,
            parents: jparents,
            rest,
            fold,
            scale,
            odd_scales,
        })
    }

    fn joints(&self) -> usize {
        self.nodes.len()
    }

    /// The one warning about ignored scale, if any is ignored.
    fn scale_warning(&self, anim: &Anim) -> Option<String> {
        if anim.scale_channels == 0 && self.odd_scales.is_empty() {
            return None;
        }
        let mut parts = Vec::new();
        if anim.scale_channels > 0 {
            parts.push(format!(
                "{} channel{} of animation `{}`",
                anim.scale_channels,
                if anim.scale_channels == 1 { "" } else { "s" },
                anim.name
            ));
        }
        if !self.odd_scales.is_empty() {
            let names: Vec<String> = self
                .odd_scales
                .iter()
                .filter_map(|&k| self.names.get(k).cloned())
                .collect();
            parts.push(format!(
                "the non-uniform scale of or above {}",
                name_list(&names)
            ));
        }
        Some(format!(
            "scale channels are ignored ({}): the motion keeps rotations and translations",
            parts.join("; ")
        ))
    }
}

/// The world transform of node `i` (above the skeleton), and the product of the rotations
/// on the way, memoised.
fn world_of(
    ctx: &Ctx,
    root: &Root,
    parents: &[Option<usize>],
    i: usize,
    memo: &mut HashMap<usize, (Mat4, Quat)>,
) -> Result<(Mat4, Quat), LoadError> {
    let mut chain = Vec::new();
    let mut p = Some(i);
    let mut base = (Mat4::IDENTITY, Quat::IDENTITY);
    while let Some(q) = p {
        if let Some(&w) = memo.get(&q) {
            base = w;
            break;
        }
        chain.push(q);
        p = parents.get(q).copied().flatten();
    }
    for &q in chain.iter().rev() {
        let l = node_local(ctx, root, q)?;
        base = (base.0 * l.mat, (base.1 * l.r).normalize());
        memo.insert(q, base);
    }
    Ok(base)
}

// ---------------------------------------------------------------------------------------
// Buffers and accessors

/// Decodes accessors, loading buffers when first needed.
struct Reader<'a> {
    ctx: &'a Ctx<'a>,
    root: &'a Root,
    src: &'a dyn AssetSource,
    bin: Option<&'a [u8]>,
    buffers: HashMap<usize, Vec<u8>>,
    /// Decoded input (time) accessors, shared by the channels that use them, with the
    /// result of checking their order.
    inputs: HashMap<usize, Rc<[f32]>>,
    /// Values that may still be decoded.
    budget: usize,
}

/// What an accessor holds.
#[derive(Clone, Copy, Debug)]
struct Layout {
    comps: usize,
    ty: Type,
    ct: ComponentType,
    normalized: bool,
    count: usize,
}

fn type_name(t: Type) -> &'static str {
    match t {
        Type::Scalar => "SCALAR",
        Type::Vec2 => "VEC2",
        Type::Vec3 => "VEC3",
        Type::Vec4 => "VEC4",
        Type::Mat2 => "MAT2",
        Type::Mat3 => "MAT3",
        Type::Mat4 => "MAT4",
    }
}

fn component_name(c: ComponentType) -> &'static str {
    match c {
        ComponentType::I8 => "BYTE",
        ComponentType::U8 => "UNSIGNED_BYTE",
        ComponentType::I16 => "SHORT",
        ComponentType::U16 => "UNSIGNED_SHORT",
        ComponentType::U32 => "UNSIGNED_INT",
        ComponentType::F32 => "FLOAT",
    }
}

/// One component (`b` is its bytes), as the glTF specification decodes normalized integers.
fn component(b: &[u8], ct: ComponentType, normalized: bool) -> f32 {
    match ct {
        ComponentType::F32 => f32::from_le_bytes(arr(b)),
        ComponentType::I8 => {
            let v = f32::from(i8::from_le_bytes(arr(b)));
            if normalized {
                (v / 127.0).max(-1.0)
            } else {
                v
            }
        }
        ComponentType::U8 => {
            let v = f32::from(u8::from_le_bytes(arr(b)));
            if normalized {
                v / 255.0
            } else {
                v
            }
        }
        ComponentType::I16 => {
            let v = f32::from(i16::from_le_bytes(arr(b)));
            if normalized {
                (v / 32767.0).max(-1.0)
            } else {
                v
            }
        }
        ComponentType::U16 => {
            let v = f32::from(u16::from_le_bytes(arr(b)));
            if normalized {
                v / 65535.0
            } else {
                v
            }
        }
        ComponentType::U32 => {
            let v = f64::from(u32::from_le_bytes(arr(b)));
            if normalized {
                (v / 4_294_967_295.0) as f32
            } else {
                v as f32
            }
        }
    }
}

/// Decodes base64 (standard or URL-safe alphabet, padding optional); the error is the
/// offset of the first bad character.
fn decode_base64(s: &[u8]) -> Result<Vec<u8>, usize> {
    let mut out = Vec::with_capacity(s.len() / 4 * 3 + 3);
    let mut acc = 0u32;
    let mut bits = 0u32;
    let mut end = s.len();
    while end > 0 && s.get(end - 1) == Some(&b'=') && s.len() - end < 2 {
        end -= 1;
    }
    for (i, &c) in s.iter().enumerate().take(end) {
        let v = match c {
            b'A'..=b'Z' => c - b'A',
            b'a'..=b'z' => c - b'a' + 26,
            b'0'..=b'9' => c - b'0' + 52,
            b'+' | b'-' => 62,
            b'/' | b'_' => 63,
            _ => return Err(i),
        };
        acc = (acc << 6) | u32::from(v);
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    if end % 4 == 1 {
        return Err(end.saturating_sub(1));
    }
    Ok(out)
}

/// `%XX` escapes of a URI decoded; `None` when the result is not UTF-8.
fn percent_decode(s: &str) -> Option<String> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while let Some(&c) = b.get(i) {
        let hex = |k: usize| b.get(k).and_then(|&h| (h as char).to_digit(16));
        match (c, hex(i + 1), hex(i + 2)) {
            (b'%', Some(h), Some(l)) => {
                out.push((h * 16 + l) as u8);
                i += 3;
            }
            _ => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8(out).ok()
}

/// The file a relative buffer URI names, or why it names none Drape reads.
fn buffer_file(gltf: &Path, uri: &str) -> Result<PathBuf, String> {
    let decoded = percent_decode(uri)
        .ok_or_else(|| format!("uri `{uri}` does not decode to UTF-8 text"))?
        .replace('\\', "/");
    if decoded.is_empty() {
        return Err("the uri is empty: expected a file name or a data: URI".to_string());
    }
    let colon = decoded.find(':');
    let slash = decoded.find('/');
    if colon.is_some_and(|c| slash.is_none_or(|s| c < s)) {
        return Err(format!(
            "uri `{uri}` is not a relative file path: Drape reads base64 data: URIs and files beside the glTF file"
        ));
    }
    if decoded.starts_with('/') || Path::new(&decoded).is_absolute() {
        return Err(format!(
            "uri `{uri}` is an absolute path: expected a path relative to the glTF file"
        ));
    }
    let norm = source::normalize(Path::new(&decoded));
    match norm.components().next() {
        Some(Component::Normal(_)) => Ok(source::resolve(gltf, &decoded)),
        Some(Component::ParentDir) => Err(format!(
            "uri `{uri}` leaves the glTF file's folder: expected a file beside it or below it"
        )),
        _ => Err(format!("uri `{uri}` names no file")),
    }
}

impl Reader<'_> {
    /// Loads buffer `b` if it is not loaded yet. `at` is where the file refers to it.
    fn load_buffer(&mut self, b: usize, at: &[Seg]) -> Result<(), LoadError> {
        if self.buffers.contains_key(&b) {
            return Ok(());
        }
        let ctx = self.ctx;
        let Some(buffer) = self.root.buffers.get(b) else {
            return Err(ctx.err(
                at,
                format!(
                    "buffer {b} does not exist: the file has {} buffers",
                    self.root.buffers.len()
                ),
            ));
        };
        let here = [K("buffers"), I(b), K("uri")];
        let want = usize::try_from(buffer.byte_length.0).unwrap_or(usize::MAX);
        let (mut data, what) = match buffer.uri.as_deref() {
            None => match (b, self.bin) {
                (0, Some(bin)) => (bin.to_vec(), "the .glb's BIN chunk".to_string()),
                (0, None) if ctx.text.is_none() => {
                    return Err(ctx.err(
                        &[K("buffers"), I(b)],
                        "buffer 0 has no uri and the .glb has no BIN chunk: expected binary data",
                    ))
                }
                _ => {
                    return Err(ctx.err(
                        &[K("buffers"), I(b)],
                        format!(
                            "buffer {b} has no uri: expected a file name or a data: URI (only the first buffer of a .glb may omit it)"
                        ),
                    ))
                }
            },
            Some(uri) if uri.starts_with("data:") => {
                let comma = uri.find(',').unwrap_or(uri.len());
                let header = uri.get(5..comma).unwrap_or("");
                if !header.ends_with(";base64") {
                    return Err(ctx.err(
                        &here,
                        format!(
                            "buffer {b}: the data: URI is not base64 (`data:{header},…`): expected `data:application/octet-stream;base64,…`"
                        ),
                    ));
                }
                let payload = uri.get(comma + 1..).unwrap_or("").as_bytes();
                let data = decode_base64(payload).map_err(|k| {
                    ctx.err(
                        &here,
                        format!(
                            "buffer {b}: the data: URI has a bad base64 character at offset {k} of its data"
                        ),
                    )
                })?;
                (data, format!("buffer {b}'s data: URI"))
            }
            Some(uri) => {
                let file = buffer_file(ctx.path, uri)
                    .map_err(|m| ctx.err(&here, format!("buffer {b}: {m}")))?;
                let data = self.src.read_bytes(&file).map_err(|e| {
                    ctx.err(
                        &here,
                        format!("buffer {b} `{}`: {}", e.path.display(), e.message),
                    )
                })?;
                (data, format!("`{}`", file.display()))
            }
        };
        if data.len() < want {
            return Err(ctx.err(
                &[K("buffers"), I(b), K("byteLength")],
                format!(
                    "buffer {b}: byteLength is {want} but {what} holds {} bytes: the data is truncated",
                    data.len()
                ),
            ));
        }
        data.truncate(want);
        self.buffers.insert(b, data);
        Ok(())
    }

    /// The bytes of buffer view `v` and its stride for elements of `elem` bytes (tightly
    /// packed when `packed`, as sparse data is).
    fn view(
        &mut self,
        v: usize,
        elem: usize,
        packed: bool,
        at: &[Seg],
    ) -> Result<(&[u8], usize), LoadError> {
        let ctx = self.ctx;
        let Some(view) = self.root.buffer_views.get(v) else {
            return Err(ctx.err(
                at,
                format!(
                    "buffer view {v} does not exist: the file has {} buffer views",
                    self.root.buffer_views.len()
                ),
            ));
        };
        let b = view.buffer.value();
        self.load_buffer(b, &[K("bufferViews"), I(v), K("buffer")])?;
        let data = self.buffers.get(&b).map_or(&[][..], Vec::as_slice);
        let off = view.byte_offset.map_or(0, |o| o.0);
        let len = view.byte_length.0;
        let end = off.checked_add(len);
        let range = end
            .filter(|&e| e <= data.len() as u64)
            .and_then(|e| data.get(off as usize..e as usize));
        let Some(bytes) = range else {
            return Err(ctx.err(
                &[K("bufferViews"), I(v)],
                format!(
                    "buffer view {v} covers bytes {off}..{} of buffer {b}, which holds {} bytes",
                    off as u128 + len as u128,
                    data.len()
                ),
            ));
        };
        let stride = match view.byte_stride {
            Some(s) if !packed => s.0,
            _ => elem,
        };
        if stride < elem {
            return Err(ctx.err(
                &[K("bufferViews"), I(v), K("byteStride")],
                format!(
                    "buffer view {v}: byteStride {stride} is less than the {elem}-byte elements read through it"
                ),
            ));
        }
        Ok((bytes, stride))
    }

    /// Decodes accessor `a` into `count * comps` values. `at` is where the file refers to it.
    fn read(&mut self, a: usize, at: &[Seg]) -> Result<(Vec<f32>, Layout), LoadError> {
        let ctx = self.ctx;
        let root = self.root;
        let Some(acc) = root.accessors.get(a) else {
            return Err(ctx.err(
                at,
                format!(
                    "accessor {a} does not exist: the file has {} accessors",
                    root.accessors.len()
                ),
            ));
        };
        let here = |f: &'static str| [K("accessors"), I(a), K(f)];
        let Checked::Valid(ty) = acc.type_ else {
            return Err(ctx.err(&here("type"), format!("accessor {a} has an unknown type")));
        };
        let Checked::Valid(gct) = acc.component_type else {
            return Err(ctx.err(
                &here("componentType"),
                format!("accessor {a} has an unknown componentType"),
            ));
        };
        let ct = gct.0;
        let comps = ty.multiplicity();
        let size = ct.size();
        let elem = comps * size;
        let count = usize::try_from(acc.count.0).unwrap_or(usize::MAX);
        let values = count.saturating_mul(comps);
        if count == 0 {
            return Err(ctx.err(
                &here("count"),
                format!("accessor {a} has count 0: expected at least 1"),
            ));
        }
        if values > self.budget {
            return Err(ctx.err(
                &here("count"),
                format!(
                    "accessor {a} holds {count} elements: more than the {MAX_KEY_VALUES} keyframe values Drape reads from one file"
                ),
            ));
        }
        let layout = Layout {
            comps,
            ty,
            ct,
            normalized: acc.normalized,
            count,
        };
        let mut out = match acc.buffer_view {
            Some(v) => {
                let v = v.value();
                let (bytes, stride) = self.view(v, elem, false, &here("bufferView"))?;
                let off = acc.byte_offset.map_or(0, |o| o.0);
                let need = (stride as u128) * (count as u128 - 1) + elem as u128 + off as u128;
                if need > bytes.len() as u128 {
                    return Err(ctx.err(
                        &[K("accessors"), I(a)],
                        format!(
                            "accessor {a} ({count} × {} {}, byteOffset {off}, stride {stride}) needs {need} bytes of buffer view {v}, which holds {}",
                            type_name(ty),
                            component_name(ct),
                            bytes.len()
                        ),
                    ));
                }
                decode(bytes, off as usize, stride, count, &layout)
            }
            None => {
                if values > MAX_ZERO_VALUES {
                    return Err(ctx.err(
                        &here("count"),
                        format!(
                            "accessor {a} has no buffer view and {count} elements: expected at most {MAX_ZERO_VALUES} values in an accessor without data"
                        ),
                    ));
                }
                vec![0.0; values]
            }
        };
        if let Some(sp) = &acc.sparse {
            self.sparse(a, sp, &layout, &mut out)?;
        }
        self.budget -= values;
        Ok((out, layout))
    }

    fn sparse(
        &mut self,
        a: usize,
        sp: &gltf::json::accessor::sparse::Sparse,
        layout: &Layout,
        out: &mut [f32],
    ) -> Result<(), LoadError> {
        let ctx = self.ctx;
        let at = |f: &'static str| [K("accessors"), I(a), K("sparse"), K(f)];
        let n = usize::try_from(sp.count.0).unwrap_or(usize::MAX);
        if n == 0 || n > layout.count {
            return Err(ctx.err(
                &at("count"),
                format!(
                    "accessor {a}: sparse count {n}: expected between 1 and the accessor's count {}",
                    layout.count
                ),
            ));
        }
        let Checked::Valid(ict) = sp.indices.component_type else {
            return Err(ctx.err(
                &at("indices"),
                format!("accessor {a}: sparse indices have an unknown componentType"),
            ));
        };
        let ict = ict.0;
        if !matches!(
            ict,
            ComponentType::U8 | ComponentType::U16 | ComponentType::U32
        ) {
            return Err(ctx.err(
                &at("indices"),
                format!(
                    "accessor {a}: sparse indices are {}: expected an unsigned integer type",
                    component_name(ict)
                ),
            ));
        }
        let isize_ = ict.size();
        let index_layout = Layout {
            comps: 1,
            ty: Type::Scalar,
            ct: ict,
            normalized: false,
            count: n,
        };
        let indices = {
            let (bytes, _) =
                self.view(sp.indices.buffer_view.value(), isize_, true, &at("indices"))?;
            let off = sp.indices.byte_offset.0;
            let need = n as u128 * isize_ as u128 + off as u128;
            if need > bytes.len() as u128 {
                return Err(ctx.err(
                    &at("indices"),
                    format!(
                        "accessor {a}: {n} sparse indices at byteOffset {off} need {need} bytes of a buffer view that holds {}",
                        bytes.len()
                    ),
                ));
            }
            decode(bytes, off as usize, isize_, n, &index_layout)
        };
        let elem = layout.comps * layout.ct.size();
        let values = {
            let (bytes, _) = self.view(sp.values.buffer_view.value(), elem, true, &at("values"))?;
            let off = sp.values.byte_offset.0;
            let need = n as u128 * elem as u128 + off as u128;
            if need > bytes.len() as u128 {
                return Err(ctx.err(
                    &at("values"),
                    format!(
                        "accessor {a}: {n} sparse values at byteOffset {off} need {need} bytes of a buffer view that holds {}",
                        bytes.len()
                    ),
                ));
            }
            decode(
                bytes,
                off as usize,
                elem,
                n,
                &Layout {
                    count: n,
                    ..*layout
                },
            )
        };
        let c = layout.comps;
        for (k, &index) in indices.iter().enumerate() {
            let i = index as usize;
            let dst = out.get_mut(i * c..i * c + c);
            let src = values.get(k * c..k * c + c);
            match (dst, src) {
                (Some(d), Some(s)) => d.copy_from_slice(s),
                _ => {
                    return Err(ctx.err(
                        &at("indices"),
                        format!(
                            "accessor {a}: sparse index {i} is out of range: the accessor has {} elements",
                            layout.count
                        ),
                    ))
                }
            }
        }
        Ok(())
    }

    /// The times of sampler input accessor `a`: scalar floats, finite and non-decreasing.
    fn input(
        &mut self,
        a: usize,
        at: &[Seg],
        what: &dyn Fn() -> String,
    ) -> Result<Rc<[f32]>, LoadError> {
        if let Some(t) = self.inputs.get(&a) {
            return Ok(Rc::clone(t));
        }
        let (times, l) = self.read(a, at)?;
        if l.comps != 1 || l.ct != ComponentType::F32 {
            return Err(self.ctx.err(
                at,
                format!(
                    "{}: the input (accessor {a}) is {} {}: expected SCALAR FLOAT times in seconds",
                    what(),
                    type_name(l.ty),
                    component_name(l.ct)
                ),
            ));
        }
        if let Some(k) = times.iter().position(|t| !t.is_finite()) {
            return Err(self.ctx.err(
                at,
                format!(
                    "{}: input time {k} (accessor {a}) is {}: expected finite times",
                    what(),
                    times.get(k).copied().unwrap_or(f32::NAN)
                ),
            ));
        }
        if let Some(k) = times.windows(2).position(|w| w.get(1) < w.first()) {
            return Err(self.ctx.err(
                at,
                format!(
                    "{}: input times (accessor {a}) go backwards at key {}: {} after {}: expected non-decreasing times",
                    what(),
                    k + 1,
                    times.get(k + 1).copied().unwrap_or(0.0),
                    times.get(k).copied().unwrap_or(0.0)
                ),
            ));
        }
        let times: Rc<[f32]> = times.into();
        self.inputs.insert(a, Rc::clone(&times));
        Ok(times)
    }
}

/// Decodes `count` elements of `layout` from `bytes` starting at `off`, `stride` apart (the
/// caller checked the bounds; a short read yields zeros rather than a panic).
fn decode(bytes: &[u8], off: usize, stride: usize, count: usize, layout: &Layout) -> Vec<f32> {
    let size = layout.ct.size();
    let mut out = Vec::with_capacity(count * layout.comps);
    for i in 0..count {
        let base = off + i * stride;
        for c in 0..layout.comps {
            let p = base + c * size;
            let v = bytes
                .get(p..p + size)
                .map_or(0.0, |b| component(b, layout.ct, layout.normalized));
            out.push(v);
        }
    }
    out
}

// ---------------------------------------------------------------------------------------
// The chosen animation

/// How far ahead of a frame's time a key still counts as reached, in seconds: well under
/// a frame at [`MAX_FPS`], above `f32` rounding of times up to an hour.
const KEY_SLACK: f64 = 1e-5;

/// One sampled channel: a joint's rotation (4 values a key) or translation (3).
struct Track {
    joint: usize,
    rotation: bool,
    interp: Interpolation,
    times: Rc<[f32]>,
    values: Vec<f32>,
}

fn vec4(s: &[f32]) -> Vec4 {
    let mut a = [0.0f32; 4];
    for (d, v) in a.iter_mut().zip(s) {
        *d = *v;
    }
    Vec4::from_array(a)
}

impl Track {
    fn comps(&self) -> usize {
        if self.rotation {
            4
        } else {
            3
        }
    }

    /// Element `i` of the output.
    fn elem(&self, i: usize) -> Vec4 {
        let c = self.comps();
        self.values.get(i * c..i * c + c).map_or(Vec4::ZERO, vec4)
    }

    /// The value of key `k` (the middle of its triple for CUBICSPLINE).
    fn value(&self, k: usize) -> Vec4 {
        match self.interp {
            Interpolation::CubicSpline => self.elem(3 * k + 1),
            _ => self.elem(k),
        }
    }

    /// The value at time `t`, `k` the key at or before it (advanced as `t` grows). A key
    /// within [`KEY_SLACK`] after `t` counts as reached, so keys written in `f32` at the
    /// sampling rate's frame times (0.1 s is a little more than 0.1 in `f32`) are hit.
    fn at(&self, t: f64, k: &mut usize) -> Vec4 {
        let times = &self.times;
        let (Some(&first), Some(&last)) = (times.first(), times.last()) else {
            return Vec4::ZERO;
        };
        let reached = t + KEY_SLACK;
        if reached <= f64::from(first) {
            return self.value(0);
        }
        if reached >= f64::from(last) {
            return self.value(times.len() - 1);
        }
        while times.get(*k + 1).is_some_and(|&x| f64::from(x) <= reached) {
            *k += 1;
        }
        let (Some(&a), Some(&b)) = (times.get(*k), times.get(*k + 1)) else {
            return self.value(times.len() - 1);
        };
        let dt = f64::from(b) - f64::from(a);
        let u = ((t - f64::from(a)) / dt).clamp(0.0, 1.0) as f32;
        let v = match self.interp {
            Interpolation::Step => self.value(*k),
            Interpolation::Linear => {
                let (p, q) = (self.value(*k), self.value(*k + 1));
                if self.rotation {
                    Vec4::from(Quat::from_vec4(p).slerp(Quat::from_vec4(q), u))
                } else {
                    p.lerp(q, u)
                }
            }
            Interpolation::CubicSpline => {
                let i = 3 * *k;
                hermite(
                    self.elem(i + 1),
                    self.elem(i + 2),
                    self.elem(i + 4),
                    self.elem(i + 3),
                    u,
                    dt as f32,
                )
            }
        };
        if self.rotation {
            let l = v.length();
            if l.is_finite() && l > 1e-12 {
                v / l
            } else {
                self.value(*k)
            }
        } else {
            v
        }
    }
}

/// The cubic Hermite spline of glTF's CUBICSPLINE: from value `v0` with out-tangent `b0` to
/// `v1` with in-tangent `a1`, at `u` in [0, 1] of a key interval `dt` seconds long.
fn hermite(v0: Vec4, b0: Vec4, v1: Vec4, a1: Vec4, u: f32, dt: f32) -> Vec4 {
    let u2 = u * u;
    let u3 = u2 * u;
    v0 * (2.0 * u3 - 3.0 * u2 + 1.0)
        + b0 * (dt * (u3 - 2.0 * u2 + u))
        + v1 * (-2.0 * u3 + 3.0 * u2)
        + a1 * (dt * (u3 - u2))
}

/// The chosen animation's tracks and time range.
struct Anim {
    index: usize,
    name: String,
    tracks: Vec<Track>,
    start: f64,
    end: f64,
    scale_channels: usize,
}

impl Anim {
    fn read(
        r: &mut Reader,
        skel: &Skeleton,
        index: usize,
        names: &[String],
        warnings: &mut Vec<LoadError>,
    ) -> Result<Self, LoadError> {
        let ctx = r.ctx;
        let root = r.root;
        let name = names.get(index).cloned().unwrap_or_default();
        let Some(anim) = root.animations.get(index) else {
            return Err(LoadError::file(
                ctx.path,
                format!("animation {index} does not exist"),
            ));
        };
        if anim.channels.is_empty() {
            return Err(ctx.err(
                &[K("animations"), I(index)],
                format!("animation `{name}` has no channels: expected at least one"),
            ));
        }
        let mut tracks: Vec<Track> = Vec::new();
        let mut seen: HashSet<(usize, bool)> = HashSet::new();
        let mut start = f64::INFINITY;
        let mut end = f64::NEG_INFINITY;
        let mut scale_channels = 0usize;
        let mut weights = 0usize;
        let mut outside: Vec<usize> = Vec::new();
        let mut above: Vec<usize> = Vec::new();
        // Channel indices with an unknown path, and ones that repeat an earlier target.
        let mut unknown: Vec<usize> = Vec::new();
        let mut repeated: Vec<usize> = Vec::new();
        let n = root.nodes.len();
        for (ci, ch) in anim.channels.iter().enumerate() {
            let at_ch = [K("animations"), I(index), K("channels"), I(ci)];
            let node = ch.target.node.value();
            if node >= n {
                return Err(ctx.err(
                    &[K("animations"), I(index), K("channels"), I(ci), K("target"), K("node")],
                    format!(
                        "animation `{name}`, channel {ci}: target node {node} does not exist: the file has {n} nodes"
                    ),
                ));
            }
            let si = ch.sampler.value();
            let Some(sampler) = anim.samplers.get(si) else {
                return Err(ctx.err(
                    &[K("animations"), I(index), K("channels"), I(ci), K("sampler")],
                    format!(
                        "animation `{name}`, channel {ci}: sampler {si} does not exist: the animation has {} samplers",
                        anim.samplers.len()
                    ),
                ));
            };
            let at_s = [K("animations"), I(index), K("samplers"), I(si)];
            let prop = match ch.target.path {
                Checked::Valid(p) => p,
                Checked::Invalid => {
                    unknown.push(ci);
                    continue;
                }
            };
            let prop_name = match prop {
                Property::Translation => "translation",
                Property::Rotation => "rotation",
                Property::Scale => "scale",
                Property::MorphTargetWeights => "weights",
            };
            let what = || {
                format!(
                    "animation `{name}`, channel {ci} ({} {prop_name})",
                    node_label(root, node)
                )
            };
            let Checked::Valid(interp) = sampler.interpolation else {
                return Err(ctx.err(
                    &at_s,
                    format!(
                        "{}: sampler {si} has an unknown interpolation: expected LINEAR, STEP or CUBICSPLINE",
                        what()
                    ),
                ));
            };
            let times = r.input(sampler.input.value(), &at_ch, &what)?;
            if let (Some(&a), Some(&b)) = (times.first(), times.last()) {
                start = start.min(f64::from(a));
                end = end.max(f64::from(b));
            }
            match prop {
                Property::MorphTargetWeights => {
                    weights += 1;
                    continue;
                }
                Property::Scale => {
                    if skel.joint_of.get(node).copied().flatten().is_some() {
                        scale_channels += 1;
                    } else {
                        outside.push(node);
                    }
                    continue;
                }
                _ => {}
            }
            let Some(joint) = skel.joint_of.get(node).copied().flatten() else {
                if skel.above.get(node) == Some(&true) {
                    above.push(node);
                } else {
                    outside.push(node);
                }
                continue;
            };
            let rotation = prop == Property::Rotation;
            if !seen.insert((joint, rotation)) {
                repeated.push(ci);
                continue;
            }
            let oa = sampler.output.value();
            let (mut values, l) = r.read(oa, &at_s)?;
            let per_key = if interp == Interpolation::CubicSpline {
                3
            } else {
                1
            };
            let want = times.len() * per_key;
            let comps = if rotation { 4 } else { 3 };
            if l.comps != comps {
                return Err(ctx.err(
                    &at_s,
                    format!(
                        "{}: the output (accessor {oa}) is {}: expected {}",
                        what(),
                        type_name(l.ty),
                        if rotation { "VEC4 quaternions" } else { "VEC3" }
                    ),
                ));
            }
            if rotation
                && l.ct != ComponentType::F32
                && !(l.normalized && l.ct != ComponentType::U32)
            {
                return Err(ctx.err(
                    &at_s,
                    format!(
                        "{}: the output (accessor {oa}) is {}{}: expected FLOAT or a normalized BYTE, UNSIGNED_BYTE, SHORT or UNSIGNED_SHORT",
                        what(),
                        component_name(l.ct),
                        if l.normalized { " (normalized)" } else { "" }
                    ),
                ));
            }
            if l.count != want {
                return Err(ctx.err(
                    &at_s,
                    format!(
                        "{}: the output (accessor {oa}) has {} elements for {} keys: expected {want}{}",
                        what(),
                        l.count,
                        times.len(),
                        if per_key == 3 { " (in-tangent, value, out-tangent per key)" } else { "" }
                    ),
                ));
            }
            if let Some(k) = values.iter().position(|v| !v.is_finite()) {
                return Err(ctx.err(
                    &at_s,
                    format!(
                        "{}: output element {} (accessor {oa}) is not finite",
                        what(),
                        k / comps
                    ),
                ));
            }
            if rotation {
                for (e, q) in values.chunks_exact_mut(4).enumerate() {
                    let is_value = per_key == 1 || e % 3 == 1;
                    if !is_value {
                        continue;
                    }
                    let len = q.iter().map(|v| v * v).sum::<f32>().sqrt();
                    if len.is_nan() || len <= 1e-6 {
                        return Err(ctx.err(
                            &at_s,
                            format!(
                                "{}: rotation key {} (accessor {oa}) is a zero quaternion: expected unit quaternions",
                                what(),
                                e / per_key
                            ),
                        ));
                    }
                    if per_key == 1 {
                        q.iter_mut().for_each(|v| *v /= len);
                    }
                }
            }
            tracks.push(Track {
                joint,
                rotation,
                interp,
                times,
                values,
            });
        }
        // One warning per kind, at the first channel of the kind: locating a line costs a
        // pass over the text.
        for (list, what) in [
            (&unknown, "an unknown target path"),
            (
                &repeated,
                "the target of an earlier channel (the earlier one is used)",
            ),
        ] {
            if let Some(&first) = list.first() {
                let ids: Vec<String> = list.iter().take(20).map(usize::to_string).collect();
                warnings.push(ctx.err(
                    &[K("animations"), I(index), K("channels"), I(first)],
                    format!(
                        "animation `{name}`: {} channel{} with {what} ignored: {}{}",
                        list.len(),
                        if list.len() == 1 { "" } else { "s" },
                        ids.join(", "),
                        if list.len() > 20 { ", …" } else { "" }
                    ),
                ));
            }
        }
        if weights > 0 {
            warnings.push(LoadError::file(
                ctx.path,
                format!(
                    "morph target weights are ignored ({weights} channel{} of animation `{name}`)",
                    if weights == 1 { "" } else { "s" }
                ),
            ));
        }
        for (list, what) in [
            (
                &mut above,
                "nodes above the skeleton (their rest transform is used)",
            ),
            (&mut outside, "nodes outside the skeleton"),
        ] {
            list.sort_unstable();
            list.dedup();
            if !list.is_empty() {
                let labels: Vec<String> = list.iter().map(|&i| node_label(root, i)).collect();
                warnings.push(LoadError::file(
                    ctx.path,
                    format!(
                        "animation `{name}`: channels on {what} are ignored: {}",
                        labels
                            .iter()
                            .take(20)
                            .cloned()
                            .collect::<Vec<_>>()
                            .join(", ")
                            + if labels.len() > 20 { ", …" } else { "" }
                    ),
                ));
            }
        }
        if !start.is_finite() {
            start = 0.0;
            end = 0.0;
        }
        Ok(Self {
            index,
            name,
            tracks,
            start,
            end,
            scale_channels,
        })
    }
}

// ---------------------------------------------------------------------------------------
// Sampling

fn sample(ctx: &Ctx, skel: &Skeleton, anim: &Anim, fps: f64) -> Result<SourceMotion, LoadError> {
    let n = skel.joints();
    let duration = anim.end - anim.start;
    if duration > MAX_SECONDS {
        return Err(ctx.err(
            &[K("animations"), I(anim.index)],
            format!(
                "animation `{}` runs from {} s to {} s ({duration:.0} s): expected at most {MAX_SECONDS} s",
                anim.name, anim.start, anim.end
            ),
        ));
    }
    let frames = (duration * fps + 1e-6).floor() as usize + 1;
    if frames.saturating_mul(n) > MAX_CLIP_ROTATIONS {
        return Err(ctx.err(
            &[K("animations"), I(anim.index)],
            format!(
                "animation `{}` is {frames} frames at {fps} fps of {n} joints: expected at most {MAX_CLIP_ROTATIONS} joint rotations in all",
                anim.name
            ),
        ));
    }
    let mut rotations: Vec<Quat> = Vec::with_capacity(frames * n);
    let mut translations: Vec<Vec3> = Vec::with_capacity(frames * n);
    for _ in 0..frames {
        rotations.extend(skel.rest.iter().map(|l| l.r));
        translations.extend(skel.rest.iter().map(|l| l.t));
    }
    for track in &anim.tracks {
        let mut k = 0usize;
        for f in 0..frames {
            let t = anim.start + f as f64 / fps;
            let v = track.at(t, &mut k);
            let i = f * n + track.joint;
            if track.rotation {
                if let Some(q) = rotations.get_mut(i) {
                    *q = unit_quat(v);
                }
            } else if let Some(p) = translations.get_mut(i) {
                *p = v.truncate();
            }
        }
    }
    // Fold what is above the top joints into them, and joint scales into their children.
    let place = |j: usize, q: Quat, t: Vec3| -> (Quat, Vec3) {
        match skel.fold.get(j).copied().flatten() {
            Some((m, r)) => ((r * q).normalize(), m.transform_point3(t)),
            None => (q, t * skel.scale.get(j).copied().unwrap_or(1.0)),
        }
    };
    for (qs, ts) in rotations
        .chunks_exact_mut(n.max(1))
        .zip(translations.chunks_exact_mut(n.max(1)))
    {
        for (j, (q, t)) in qs.iter_mut().zip(ts.iter_mut()).enumerate() {
            (*q, *t) = place(j, *q, *t);
        }
    }
    let (rest_rotations, offsets): (Vec<Quat>, Vec<Vec3>) = skel
        .rest
        .iter()
        .enumerate()
        .map(|(j, l)| place(j, l.r, l.t))
        .unzip();
    let motion = SourceMotion {
        names: skel.names.clone(),
        parents: skel.parents.clone(),
        offsets,
        rest_rotations,
        end_sites: vec![None; n],
        fps,
        rotations,
        translations,
        metres_per_unit: Some(1.0),
        up: Some(UpAxis::Y),
    };
    if !motion.structure_is_consistent() {
        return Err(LoadError::file(
            ctx.path,
            "the skeleton read is not consistent (a bug in the glTF importer)",
        ));
    }
    if !motion.values_are_sound() {
        return Err(ctx.err(
            &[K("animations")],
            "a rotation, translation or node transform is too large or degenerate to represent (a value overflows, or a rotation has no length): expected finite values and non-zero rotations",
        ));
    }
    Ok(motion)
}

/// A rotation key as a unit quaternion, scaled before it is normalised so that keys written
/// at any magnitude (or overflowing when squared) keep their direction; identity for a key
/// with no length.
fn unit_quat(v: Vec4) -> Quat {
    let m = v.abs().max_element();
    if !(m.is_finite() && m > 0.0) {
        return Quat::IDENTITY;
    }
    let u = (v / m).normalize();
    if u.is_finite() {
        Quat::from_vec4(u)
    } else {
        Quat::IDENTITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_keys_of_any_magnitude_keep_their_direction() {
        let q = unit_quat(Vec4::new(0.0, 3e37, 0.0, 3e37));
        let want = Quat::from_rotation_y(std::f32::consts::FRAC_PI_2);
        assert!(q.dot(want) > 1.0 - 1e-6, "{q:?}");
        assert_eq!(unit_quat(Vec4::ZERO), Quat::IDENTITY);
        assert_eq!(
            unit_quat(Vec4::new(f32::NAN, 0.0, 0.0, 1.0)),
            Quat::IDENTITY
        );
        let small = unit_quat(Vec4::new(1e-30, 0.0, 0.0, 1e-30));
        assert!((small.length() - 1.0).abs() < 1e-6);
    }

    #[test]
    fn base64_round_trips_and_names_a_bad_character() {
        assert_eq!(decode_base64(b"aGVsbG8=").ok(), Some(b"hello".to_vec()));
        assert_eq!(decode_base64(b"aGVsbG8").ok(), Some(b"hello".to_vec()));
        assert_eq!(decode_base64(b"AAEC").ok(), Some(vec![0, 1, 2]));
        assert_eq!(decode_base64(b"").ok(), Some(vec![]));
        assert_eq!(decode_base64(b"aGV*bG8="), Err(3));
        assert_eq!(decode_base64(b"aGVsb"), Err(4));
    }

    #[test]
    fn locate_finds_nested_members_and_elements() {
        let text = br#"{ "a": 1, "list": [ {"x": "}"}, {"y": [1, 2], "z": true} ] }"#;
        let at = locate(text, &[K("list"), I(1), K("z")]);
        assert_eq!(&text[at..at + 4], b"true");
        let at = locate(text, &[K("list"), I(1), K("y"), I(1)]);
        assert_eq!(text[at], b'2');
        // A missing step stops at the deepest part found.
        let at = locate(text, &[K("list"), I(7)]);
        assert_eq!(text[at], b'[');
    }

    #[test]
    fn normalized_integers_decode_as_the_specification_says() {
        let i16n = |v: i16| component(&v.to_le_bytes(), ComponentType::I16, true);
        assert_eq!(i16n(32767), 1.0);
        assert_eq!(i16n(-32768), -1.0);
        assert!((i16n(16384) - 16384.0 / 32767.0).abs() < 1e-7);
        assert_eq!(component(&[255], ComponentType::U8, true), 1.0);
        assert_eq!(component(&[0x81], ComponentType::I8, true), -1.0);
        assert_eq!(component(&[200], ComponentType::U8, false), 200.0);
    }

    #[test]
    fn hermite_meets_its_end_points_and_tangents() {
        let v0 = Vec4::new(1.0, 2.0, 3.0, 4.0);
        let v1 = Vec4::new(-1.0, 0.0, 5.0, 1.0);
        let b0 = Vec4::splat(0.5);
        let a1 = Vec4::splat(-2.0);
        assert!(hermite(v0, b0, v1, a1, 0.0, 0.25).abs_diff_eq(v0, 1e-6));
        assert!(hermite(v0, b0, v1, a1, 1.0, 0.25).abs_diff_eq(v1, 1e-6));
        // Zero tangents: smoothstep between the values.
        let mid = hermite(v0, Vec4::ZERO, v1, Vec4::ZERO, 0.5, 1.0);
        assert!(mid.abs_diff_eq((v0 + v1) * 0.5, 1e-6));
    }

    #[test]
    fn buffer_uris_stay_beside_the_file() {
        let g = Path::new("motions/walk.gltf");
        assert_eq!(
            buffer_file(g, "walk%20data.bin").ok(),
            Some(PathBuf::from("motions/walk data.bin"))
        );
        assert_eq!(
            buffer_file(g, "bin/./walk.bin").ok(),
            Some(PathBuf::from("motions/bin/walk.bin"))
        );
        assert!(buffer_file(g, "../secret.bin").is_err());
        assert!(buffer_file(g, "a/../../secret.bin").is_err());
        assert!(buffer_file(g, "/etc/passwd").is_err());
        assert!(buffer_file(g, "http://example.com/x.bin").is_err());
        assert!(buffer_file(g, "C:/x.bin").is_err());
        assert!(buffer_file(g, "").is_err());
    }

    #[test]
    fn glb_lengths_are_checked() {
        let p = Path::new("x.glb");
        assert!(split_glb(p, b"glTF").is_err());
        let mut b = b"glTF".to_vec();
        b.extend(2u32.to_le_bytes());
        b.extend(100u32.to_le_bytes());
        assert!(split_glb(p, &b).is_err());
        let json = br#"{"asset":{"version":"2.0"}}"#;
        let mut ok = b"glTF".to_vec();
        ok.extend(2u32.to_le_bytes());
        ok.extend(((12 + 8 + json.len()) as u32).to_le_bytes());
        ok.extend((json.len() as u32).to_le_bytes());
        ok.extend(CHUNK_JSON.to_le_bytes());
        ok.extend(json);
        let (j, bin) = split_glb(p, &ok).expect("valid glb");
        assert_eq!(j, json);
        assert!(bin.is_none());
        // A chunk that claims more than the file holds.
        let mut bad = ok.clone();
        bad[12] = 0xff;
        assert!(split_glb(p, &bad).is_err());
    }
}
