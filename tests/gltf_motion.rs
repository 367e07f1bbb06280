//! glTF animation import: files assembled here as Blender exports them (an `Armature` node
//! rotated -90° about X and scaled 0.01 above a three-joint chain), read as `.gltf` with a
//! `.bin`, as `.glb` and with an embedded base64 buffer; sampled values checked against
//! slerp and Hermite computed by hand.

#![allow(clippy::unwrap_used)]

use std::path::Path;

use drape::rig::{UpAxis, NO_PARENT};
use drape::scene::gltf_motion::{load_gltf_motion, AnimationChoice, GltfMotion};
use drape::scene::{LoadError, MemorySource};
use glam::{Quat, Vec3, Vec4};
use serde_json::{json, Value};

const FPS: f64 = 60.0;
const TOL: f32 = 1e-4;

const FLOAT: u32 = 5126;
const SHORT: u32 = 5122;
const UNSIGNED_SHORT: u32 = 5123;

// ---------------------------------------------------------------------------------------
// Assembling files

/// Builds a glTF file's accessors over one binary buffer.
#[derive(Default)]
struct Gltf {
    bin: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Gltf {
    /// Appends `bytes` as a buffer view (4-byte aligned), with `stride` if given.
    fn view(&mut self, bytes: &[u8], stride: Option<usize>) -> usize {
        while !self.bin.len().is_multiple_of(4) {
            self.bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": self.bin.len(), "byteLength": bytes.len()});
        if let Some(s) = stride {
            v["byteStride"] = json!(s);
        }
        self.bin.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    fn accessor(&mut self, a: Value) -> usize {
        self.accessors.push(a);
        self.accessors.len() - 1
    }

    /// A FLOAT accessor of `ty` (`SCALAR`, `VEC3`, `VEC4`) over its own view.
    fn floats(&mut self, data: &[f32], ty: &str) -> usize {
        let comps = match ty {
            "SCALAR" => 1,
            "VEC3" => 3,
            _ => 4,
        };
        let bytes: Vec<u8> = data.iter().flat_map(|v| v.to_le_bytes()).collect();
        let view = self.view(&bytes, None);
        let mut a = json!({"bufferView": view, "componentType": FLOAT, "count": data.len() / comps, "type": ty});
        if ty == "SCALAR" {
            let min = data.iter().copied().fold(f32::INFINITY, f32::min);
            let max = data.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            a["min"] = json!([min]);
            a["max"] = json!([max]);
        }
        self.accessor(a)
    }

    fn times(&mut self, t: &[f32]) -> usize {
        self.floats(t, "SCALAR")
    }

    fn quats(&mut self, q: &[Quat]) -> usize {
        let flat: Vec<f32> = q.iter().flat_map(|q| q.to_array()).collect();
        self.floats(&flat, "VEC4")
    }

    fn vec3s(&mut self, v: &[Vec3]) -> usize {
        let flat: Vec<f32> = v.iter().flat_map(|v| v.to_array()).collect();
        self.floats(&flat, "VEC3")
    }

    /// The whole file's JSON, with `buffer` as the one buffer's description.
    fn json(&self, nodes: Value, skins: Value, animations: Value, uri: Option<String>) -> Value {
        let mut buffer = json!({"byteLength": self.bin.len()});
        if let Some(u) = uri {
            buffer["uri"] = json!(u);
        }
        let mut root = json!({
            "asset": {"version": "2.0", "generator": "drape test"},
            "scene": 0,
            "scenes": [{"nodes": [1, 3]}],
            "nodes": nodes,
            "buffers": [buffer],
            "bufferViews": self.views,
            "accessors": self.accessors,
            "animations": animations,
        });
        if !skins.is_null() {
            root["skins"] = skins;
        }
        root
    }

    /// A `.glb` of `json` with this buffer as its BIN chunk.
    fn glb(&self, json: &Value) -> Vec<u8> {
        let mut j = serde_json::to_vec(json).unwrap();
        while !j.len().is_multiple_of(4) {
            j.push(b' ');
        }
        let mut b = self.bin.clone();
        while !b.len().is_multiple_of(4) {
            b.push(0);
        }
        let total = 12 + 8 + j.len() + 8 + b.len();
        let mut out = Vec::with_capacity(total);
        out.extend_from_slice(b"glTF");
        out.extend_from_slice(&2u32.to_le_bytes());
        out.extend_from_slice(&(total as u32).to_le_bytes());
        out.extend_from_slice(&(j.len() as u32).to_le_bytes());
        out.extend_from_slice(b"JSON");
        out.extend_from_slice(&j);
        out.extend_from_slice(&(b.len() as u32).to_le_bytes());
        out.extend_from_slice(b"BIN\0");
        out.extend_from_slice(&b);
        out
    }
}

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::new();
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

// ---------------------------------------------------------------------------------------
// The test character and its animations

fn rot_y(deg: f32) -> Quat {
    Quat::from_rotation_y(deg.to_radians())
}

/// The Armature node's transform, as Blender writes it for a Z-up rig.
fn armature_rotation() -> Quat {
    Quat::from_rotation_x(-90f32.to_radians())
}
const ARMATURE_SCALE: f32 = 0.01;

const HIPS_REST: Vec3 = Vec3::new(0.0, 0.0, 100.0);
const SPINE_REST: Vec3 = Vec3::new(0.0, 20.0, 0.0);
const HEAD_REST: Vec3 = Vec3::new(0.0, 30.0, 0.0);
fn spine_rest_rotation() -> Quat {
    Quat::from_rotation_z(0.1)
}
fn head_rest_rotation() -> Quat {
    Quat::from_rotation_x(-0.2)
}

/// Walk: Hips rotation LINEAR at 30 fps, Hips translation STEP at 10 fps, Spine rotation
/// CUBICSPLINE at 0 and 0.5 s (12/24).
fn walk_hips_keys() -> (Vec<f32>, Vec<Quat>) {
    // Key 2 is written with the opposite sign: slerp must still take the short way.
    (
        vec![0.0, 1.0 / 30.0, 2.0 / 30.0, 3.0 / 30.0],
        vec![rot_y(0.0), rot_y(20.0), -rot_y(50.0), rot_y(90.0)],
    )
}
fn walk_step_keys() -> (Vec<f32>, Vec<Vec3>) {
    (
        vec![0.0, 0.1, 0.2],
        vec![
            Vec3::new(0.0, 0.0, 100.0),
            Vec3::new(5.0, 0.0, 102.0),
            Vec3::new(10.0, 0.0, 98.0),
        ],
    )
}
/// (in-tangent, value, out-tangent) per key.
fn walk_spine_cubic() -> (Vec<f32>, Vec<[f32; 4]>) {
    let v0 = Quat::from_rotation_z(0.1).to_array();
    let v1 = Quat::from_rotation_x(0.6).to_array();
    (
        vec![0.0, 0.5],
        vec![
            [0.0, 0.0, 0.0, 0.0],
            v0,
            [0.3, 0.0, 0.1, -0.05],
            [-0.2, 0.1, 0.0, 0.0],
            v1,
            [0.0, 0.0, 0.0, 0.0],
        ],
    )
}

/// Jump starts at 1 s: Head rotation LINEAR from 1.0 to 1.5 s, Hips translation LINEAR
/// from 1.0 to 2.0 s, and a Spine scale channel (ignored with a warning).
fn jump_head_keys() -> (Vec<f32>, Vec<Quat>) {
    (vec![1.0, 1.5], vec![rot_y(10.0), rot_y(-30.0)])
}
fn jump_hips_keys() -> (Vec<f32>, Vec<Vec3>) {
    (
        vec![1.0, 1.25, 2.0],
        vec![
            Vec3::new(0.0, 0.0, 100.0),
            Vec3::new(0.0, 0.0, 140.0),
            Vec3::new(0.0, 10.0, 100.0),
        ],
    )
}

/// Node indices (deliberately not parents-first): Head, Armature (1), Spine, Body (3), Hips.
const HEAD: usize = 0;
const SPINE: usize = 2;
const HIPS: usize = 4;

fn character(g: &mut Gltf, with_animations: bool) -> (Value, Value, Value) {
    let nodes = json!([
        {"name": "Head", "translation": HEAD_REST.to_array(), "rotation": head_rest_rotation().to_array()},
        {"name": "Armature", "rotation": armature_rotation().to_array(),
         "scale": [ARMATURE_SCALE, ARMATURE_SCALE, ARMATURE_SCALE], "children": [HIPS]},
        {"name": "Spine", "translation": SPINE_REST.to_array(), "rotation": spine_rest_rotation().to_array(), "children": [HEAD]},
        {"name": "Body"},
        {"name": "Hips", "translation": HIPS_REST.to_array(), "children": [SPINE]},
    ]);
    // Joints listed children first, as some exporters do.
    let skins = json!([{"name": "Armature", "joints": [HEAD, HIPS, SPINE], "skeleton": HIPS}]);
    if !with_animations {
        return (nodes, skins, json!([]));
    }
    let (t, q) = walk_hips_keys();
    let (wt, wq) = (g.times(&t), g.quats(&q));
    let (t, v) = walk_step_keys();
    let (st, sv) = (g.times(&t), g.vec3s(&v));
    let (t, c) = walk_spine_cubic();
    let ct = g.times(&t);
    let flat: Vec<f32> = c.iter().flatten().copied().collect();
    let cv = g.floats(&flat, "VEC4");
    let (t, q) = jump_head_keys();
    let (ht, hq) = (g.times(&t), g.quats(&q));
    let (t, v) = jump_hips_keys();
    let (jt, jv) = (g.times(&t), g.vec3s(&v));
    let scale_v = g.vec3s(&[Vec3::ONE, Vec3::new(1.0, 1.2, 1.0)]);
    let animations = json!([
        {
            "name": "Walk",
            "channels": [
                {"sampler": 0, "target": {"node": HIPS, "path": "rotation"}},
                {"sampler": 1, "target": {"node": HIPS, "path": "translation"}},
                {"sampler": 2, "target": {"node": SPINE, "path": "rotation"}},
            ],
            "samplers": [
                {"input": wt, "output": wq, "interpolation": "LINEAR"},
                {"input": st, "output": sv, "interpolation": "STEP"},
                {"input": ct, "output": cv, "interpolation": "CUBICSPLINE"},
            ],
        },
        {
            "name": "Jump",
            "channels": [
                {"sampler": 0, "target": {"node": HEAD, "path": "rotation"}},
                {"sampler": 1, "target": {"node": HIPS, "path": "translation"}},
                {"sampler": 2, "target": {"node": SPINE, "path": "scale"}},
            ],
            "samplers": [
                {"input": ht, "output": hq},
                {"input": jt, "output": jv, "interpolation": "LINEAR"},
                {"input": ht, "output": scale_v, "interpolation": "LINEAR"},
            ],
        },
    ]);
    (nodes, skins, animations)
}

/// The test file as `.gltf` + `.bin` under `motions/`, its JSON, and the builder.
fn walk_files() -> (MemorySource, Value, Gltf) {
    let mut g = Gltf::default();
    let (nodes, skins, anims) = character(&mut g, true);
    let json = g.json(nodes, skins, anims, Some("walk.bin".to_string()));
    let mut src = MemorySource::new();
    src.insert(
        "motions/walk.gltf",
        serde_json::to_vec_pretty(&json).unwrap(),
    );
    src.insert("motions/walk.bin", g.bin.clone());
    (src, json, g)
}

fn load(src: &MemorySource, path: &str, choice: AnimationChoice) -> Result<GltfMotion, LoadError> {
    let bytes = drape::scene::AssetSource::read_bytes(src, Path::new(path)).unwrap();
    load_gltf_motion(src, Path::new(path), &bytes, choice, FPS)
}

fn load_bytes(bytes: &[u8], path: &str) -> Result<GltfMotion, LoadError> {
    load_gltf_motion(
        &MemorySource::new(),
        Path::new(path),
        bytes,
        AnimationChoice::First,
        FPS,
    )
}

fn load_json(json: &Value) -> Result<GltfMotion, LoadError> {
    load_bytes(
        &serde_json::to_vec_pretty(json).unwrap(),
        "motions/walk.gltf",
    )
}

// ---------------------------------------------------------------------------------------
// Expected values, by hand

fn slerp(a: Quat, b: Quat, u: f32) -> Quat {
    let (a, mut b) = (Vec4::from(a), Vec4::from(b));
    let mut d = a.dot(b);
    if d < 0.0 {
        b = -b;
        d = -d;
    }
    let th = d.min(1.0).acos();
    let v = if th < 1e-6 {
        a.lerp(b, u)
    } else {
        (a * ((1.0 - u) * th).sin() + b * (u * th).sin()) / th.sin()
    };
    Quat::from_vec4(v.normalize())
}

fn hermite(v0: Vec4, b0: Vec4, v1: Vec4, a1: Vec4, u: f32, dt: f32) -> Vec4 {
    let (u2, u3) = (u * u, u * u * u);
    (2.0 * u3 - 3.0 * u2 + 1.0) * v0
        + (u3 - 2.0 * u2 + u) * dt * b0
        + (-2.0 * u3 + 3.0 * u2) * v1
        + (u3 - u2) * dt * a1
}

/// The Armature's transform applied to a root translation.
fn fold_point(t: Vec3) -> Vec3 {
    armature_rotation() * (t * ARMATURE_SCALE)
}

#[track_caller]
fn assert_quat(got: Quat, want: Quat, what: &str) {
    let w = if got.dot(want) < 0.0 { -want } else { want };
    let d = (Vec4::from(got) - Vec4::from(w)).abs().max_element();
    assert!(
        d < TOL,
        "{what}: got {got:?}, expected {want:?} (off by {d})"
    );
}

#[track_caller]
fn assert_vec(got: Vec3, want: Vec3, what: &str) {
    let d = (got - want).abs().max_element();
    assert!(
        d < TOL,
        "{what}: got {got:?}, expected {want:?} (off by {d})"
    );
}

fn rot(m: &GltfMotion, frame: usize, joint: usize) -> Quat {
    m.motion.rotations[frame * m.motion.joints() + joint]
}

fn pos(m: &GltfMotion, frame: usize, joint: usize) -> Vec3 {
    m.motion.translations[frame * m.motion.joints() + joint]
}

/// Everything the Walk animation must hold, whatever container it came in.
fn check_walk(m: &GltfMotion) {
    let mo = &m.motion;
    assert!(mo.is_consistent());
    assert_eq!(m.animation, "Walk");
    assert_eq!(m.animations, ["Walk", "Jump"]);
    assert_eq!(mo.names, ["Hips", "Spine", "Head"]);
    assert_eq!(mo.parents, [NO_PARENT, 0, 1]);
    assert_eq!(mo.fps, FPS);
    assert_eq!(mo.metres_per_unit, Some(1.0));
    assert_eq!(mo.up, Some(UpAxis::Y));
    assert!(mo.end_sites.iter().all(Option::is_none));
    // 0 to 0.5 s at 60 fps.
    assert_eq!(mo.frames(), 31);

    // The Armature folded into the root: -90° about X turns Z-up into Y-up, 0.01 makes
    // centimetres metres; the children's offsets are scaled too.
    assert_vec(mo.offsets[0], Vec3::new(0.0, 1.0, 0.0), "Hips offset");
    assert_vec(mo.offsets[0], fold_point(HIPS_REST), "Hips offset");
    assert_quat(
        mo.rest_rotations[0],
        armature_rotation(),
        "Hips rest rotation",
    );
    assert_vec(mo.offsets[1], SPINE_REST * ARMATURE_SCALE, "Spine offset");
    assert_vec(mo.offsets[2], HEAD_REST * ARMATURE_SCALE, "Head offset");
    assert_quat(
        mo.rest_rotations[1],
        spine_rest_rotation(),
        "Spine rest rotation",
    );
    assert_quat(
        mo.rest_rotations[2],
        head_rest_rotation(),
        "Head rest rotation",
    );

    // LINEAR rotation: frame 3 is t = 0.05 s, halfway between keys 1 and 2 (1/30, 2/30).
    let (_, q) = walk_hips_keys();
    assert_quat(
        rot(m, 3, 0),
        armature_rotation() * slerp(q[1], q[2], 0.5),
        "Hips rotation at 0.05 s",
    );
    // Frame 1 (1/60 s): halfway between keys 0 and 1.
    assert_quat(
        rot(m, 1, 0),
        armature_rotation() * slerp(q[0], q[1], 0.5),
        "Hips rotation at 1/60 s",
    );
    // On a key, and past the last key (0.1 s) the last key holds.
    assert_quat(rot(m, 0, 0), armature_rotation() * q[0], "Hips at 0 s");
    assert_quat(rot(m, 4, 0), armature_rotation() * q[2], "Hips at 2/30 s");
    for f in [6, 20, 30] {
        assert_quat(
            rot(m, f, 0),
            armature_rotation() * q[3],
            "Hips after its last key",
        );
    }

    // STEP translation: keys at 0, 0.1, 0.2 s.
    let (_, v) = walk_step_keys();
    assert_vec(
        pos(m, 5, 0),
        fold_point(v[0]),
        "Hips at 5/60 s (step holds key 0)",
    );
    assert_vec(pos(m, 6, 0), fold_point(v[1]), "Hips at 0.1 s");
    assert_vec(
        pos(m, 9, 0),
        fold_point(v[1]),
        "Hips at 0.15 s (step holds key 1)",
    );
    assert_vec(pos(m, 11, 0), fold_point(v[1]), "Hips at 11/60 s");
    assert_vec(pos(m, 12, 0), fold_point(v[2]), "Hips at 0.2 s");
    assert_vec(
        pos(m, 30, 0),
        fold_point(v[2]),
        "Hips at 0.5 s (after its range)",
    );

    // CUBICSPLINE rotation: keys at 0 and 0.5 s; frame 15 is u = 0.5, frame 6 is u = 0.2.
    let (_, c) = walk_spine_cubic();
    let k = |i: usize| Vec4::from_array(c[i]);
    for (f, u) in [(15usize, 0.5f32), (6, 0.2), (27, 0.9)] {
        let h = hermite(k(1), k(2), k(4), k(3), u, 0.5).normalize();
        assert_quat(
            rot(m, f, 1),
            Quat::from_vec4(h),
            &format!("Spine at u = {u}"),
        );
    }
    assert_quat(
        rot(m, 0, 1),
        Quat::from_array(c[1]).normalize(),
        "Spine at 0 s",
    );
    assert_quat(
        rot(m, 30, 1),
        Quat::from_array(c[4]).normalize(),
        "Spine at 0.5 s",
    );

    // Joints and channels without keys keep their rest pose.
    for f in [0, 13, 30] {
        assert_quat(
            rot(m, f, 2),
            head_rest_rotation(),
            "Head rotation (no channel)",
        );
        assert_vec(pos(m, f, 2), HEAD_REST * ARMATURE_SCALE, "Head translation");
        assert_vec(
            pos(m, f, 1),
            SPINE_REST * ARMATURE_SCALE,
            "Spine translation",
        );
    }
}

// ---------------------------------------------------------------------------------------
// The three containers

#[test]
fn gltf_with_a_separate_bin_samples_walk() {
    let (src, _, _) = walk_files();
    let m = load(&src, "motions/walk.gltf", AnimationChoice::First).unwrap();
    check_walk(&m);
    assert!(m.warnings.is_empty(), "{:?}", m.warnings);
}

#[test]
fn glb_gives_the_same_motion() {
    let (_, mut json, g) = walk_files();
    json["buffers"][0].as_object_mut().unwrap().remove("uri");
    let bytes = g.glb(&json);
    // The container is found by its magic, whatever the file is called.
    for name in ["walk.glb", "walk.gltf"] {
        let m = load_bytes(&bytes, name).unwrap();
        check_walk(&m);
    }
}

#[test]
fn embedded_base64_buffer_gives_the_same_motion() {
    let (_, mut json, g) = walk_files();
    json["buffers"][0]["uri"] = json!(format!(
        "data:application/octet-stream;base64,{}",
        base64(&g.bin)
    ));
    let m = load_json(&json).unwrap();
    check_walk(&m);
}

#[test]
fn jump_by_name_or_index_starts_at_its_first_key() {
    let (src, _, _) = walk_files();
    let by_name = load(&src, "motions/walk.gltf", AnimationChoice::Name("Jump")).unwrap();
    let by_index = load(&src, "motions/walk.gltf", AnimationChoice::Index(1)).unwrap();
    let by_hash = load(&src, "motions/walk.gltf", AnimationChoice::Name("#1")).unwrap();
    for m in [&by_name, &by_index, &by_hash] {
        assert_eq!(m.animation, "Jump");
        assert!(m.motion.is_consistent());
        // From 1 s (the earliest key) to 2 s.
        assert_eq!(m.motion.frames(), 61);
        assert_eq!(m.motion.rotations, by_name.motion.rotations);
        assert_eq!(m.motion.translations, by_name.motion.translations);
    }
    let m = by_name;
    let (_, q) = jump_head_keys();
    // Head LINEAR 1.0 → 1.5 s with the default interpolation; frame 12 is 1.2 s.
    assert_quat(rot(&m, 0, 2), q[0], "Head at 1 s");
    assert_quat(rot(&m, 12, 2), slerp(q[0], q[1], 0.4), "Head at 1.2 s");
    assert_quat(rot(&m, 45, 2), q[1], "Head at 1.75 s (after its range)");
    let (_, v) = jump_hips_keys();
    // Hips LINEAR: frame 6 (1.1 s) is u = 0.4 towards key 1 (1.25 s); frame 45 (1.75 s) is
    // u = 2/3 between 1.25 and 2.0 s.
    assert_vec(
        pos(&m, 6, 0),
        fold_point(v[0].lerp(v[1], 0.4)),
        "Hips at 1.1 s",
    );
    assert_vec(
        pos(&m, 45, 0),
        fold_point(v[1].lerp(v[2], 2.0 / 3.0)),
        "Hips at 1.75 s",
    );
    assert_vec(pos(&m, 60, 0), fold_point(v[2]), "Hips at 2 s");
    // Hips has no rotation channel in Jump: the folded rest rotation.
    assert_quat(rot(&m, 30, 0), armature_rotation(), "Hips rotation");
    // The scale channel is ignored, once, with a warning.
    let scale: Vec<&LoadError> = m
        .warnings
        .iter()
        .filter(|w| w.message.contains("scale channels are ignored"))
        .collect();
    assert_eq!(scale.len(), 1, "{:?}", m.warnings);
    assert_quat(rot(&m, 30, 1), spine_rest_rotation(), "Spine rotation");
}

// ---------------------------------------------------------------------------------------
// Other encodings

#[test]
fn normalized_i16_rotations_in_an_interleaved_view_decode() {
    let mut g = Gltf::default();
    let (nodes, skins, _) = character(&mut g, false);
    let times = [0.0f32, 1.0 / 24.0, 2.0 / 24.0];
    let keys = [rot_y(0.0), Quat::from_rotation_x(0.7), rot_y(-40.0)];
    let t = g.times(&times);
    // Each key as four normalized SHORTs, then 4 bytes of something else: stride 12.
    let mut bytes = Vec::new();
    for q in &keys {
        for c in q.to_array() {
            bytes.extend(((c * 32767.0).round() as i16).to_le_bytes());
        }
        bytes.extend([0xAB; 4]);
    }
    let view = g.view(&bytes, Some(12));
    let out = g.accessor(
        json!({"bufferView": view, "componentType": SHORT, "normalized": true,
        "count": 3, "type": "VEC4"}),
    );
    // A translation channel in UNSIGNED_SHORT through a sparse accessor: zeros, keys 1 and
    // 2 replaced.
    let idx: Vec<u8> = [1u16, 2].iter().flat_map(|i| i.to_le_bytes()).collect();
    let iv = g.view(&idx, None);
    let vals: Vec<u8> = [Vec3::new(1.0, 2.0, 3.0), Vec3::new(4.0, 5.0, 6.0)]
        .iter()
        .flat_map(|v| v.to_array())
        .flat_map(f32::to_le_bytes)
        .collect();
    let vv = g.view(&vals, None);
    let sparse = g.accessor(json!({"componentType": FLOAT, "count": 3, "type": "VEC3",
        "sparse": {"count": 2,
            "indices": {"bufferView": iv, "componentType": UNSIGNED_SHORT},
            "values": {"bufferView": vv}}}));
    let anims = json!([{"name": "Turn",
        "channels": [{"sampler": 0, "target": {"node": SPINE, "path": "rotation"}},
                     {"sampler": 1, "target": {"node": HEAD, "path": "translation"}}],
        "samplers": [{"input": t, "output": out}, {"input": t, "output": sparse, "interpolation": "STEP"}]}]);
    let mut json = g.json(nodes, skins, anims, None);
    json["buffers"][0]["uri"] = json!(format!(
        "data:application/octet-stream;base64,{}",
        base64(&g.bin)
    ));
    let m = load_json(&json).unwrap();
    assert_eq!(m.motion.frames(), 6, "0 to 1/12 s at 60 fps");
    // Frame 1 (1/60 s) is u = 0.4 between keys 0 and 1; frame 3 is u = 0.2 between 1 and 2.
    assert_quat(
        rot(&m, 1, 1),
        slerp(keys[0], keys[1], 0.4),
        "Spine at 1/60 s",
    );
    assert_quat(
        rot(&m, 3, 1),
        slerp(keys[1], keys[2], 0.2),
        "Spine at 3/60 s",
    );
    assert_quat(rot(&m, 5, 1), keys[2], "Spine at the last key");
    assert_vec(
        pos(&m, 0, 2),
        Vec3::ZERO * ARMATURE_SCALE,
        "Head at 0 s (sparse zero)",
    );
    assert_vec(
        pos(&m, 3, 2),
        Vec3::new(1.0, 2.0, 3.0) * ARMATURE_SCALE,
        "Head at 3/60 s",
    );
    assert_vec(
        pos(&m, 5, 2),
        Vec3::new(4.0, 5.0, 6.0) * ARMATURE_SCALE,
        "Head at 5/60 s",
    );
}

#[test]
fn a_file_without_a_skin_animates_its_nodes_and_a_matrix_is_decomposed() {
    let mut g = Gltf::default();
    let t = g.times(&[0.0, 1.0]);
    let q = g.quats(&[rot_y(0.0), rot_y(90.0)]);
    let m = glam::Mat4::from_rotation_translation(rot_y(30.0), Vec3::new(1.0, 2.0, 3.0));
    let nodes = json!([
        {"name": "Root", "matrix": m.to_cols_array(), "children": [1, 2]},
        {"name": "Cube", "translation": [0.0, 1.0, 0.0]},
        {"name": "Cube"},
        {},
    ]);
    let anims = json!([{"channels": [
            {"sampler": 0, "target": {"node": 1, "path": "rotation"}},
            {"sampler": 0, "target": {"node": 2, "path": "rotation"}},
            {"sampler": 0, "target": {"node": 3, "path": "rotation"}}],
        "samplers": [{"input": t, "output": q}]}]);
    let mut json = g.json(nodes, Value::Null, anims, None);
    json["scenes"] = json!([{"nodes": [0, 3]}]);
    json["buffers"][0]["uri"] = json!(format!(
        "data:application/octet-stream;base64,{}",
        base64(&g.bin)
    ));
    let m = load_json(&json).unwrap();
    assert_eq!(m.animation, "#0");
    // Root is above the animated nodes: folded into both; duplicate names made unique.
    assert_eq!(m.motion.names, ["Cube", "Cube_2", "node3"]);
    assert_eq!(m.motion.parents, [NO_PARENT, NO_PARENT, NO_PARENT]);
    assert_vec(
        m.motion.offsets[0],
        Vec3::new(1.0, 2.0, 3.0) + rot_y(30.0) * Vec3::Y,
        "Cube",
    );
    assert_quat(
        rot(&m, 30, 0),
        rot_y(30.0) * slerp(rot_y(0.0), rot_y(90.0), 0.5),
        "Cube at 0.5 s",
    );
    assert_quat(
        rot(&m, 30, 2),
        slerp(rot_y(0.0), rot_y(90.0), 0.5),
        "node3 at 0.5 s",
    );
}

// ---------------------------------------------------------------------------------------
// Errors

#[track_caller]
fn expect_err(r: Result<GltfMotion, LoadError>, parts: &[&str]) -> LoadError {
    let e = match r {
        Ok(_) => panic!("loaded, expected an error containing {parts:?}"),
        Err(e) => e,
    };
    let text = e.to_string();
    for p in parts {
        assert!(text.contains(p), "`{text}` does not contain `{p}`");
    }
    e
}

#[test]
fn an_unknown_name_lists_the_animations_and_a_bad_index_counts_them() {
    let (src, _, _) = walk_files();
    let e = expect_err(
        load(&src, "motions/walk.gltf", AnimationChoice::Name("Run")),
        &["walk.gltf", "`Run`", "`Walk`, `Jump`"],
    );
    assert_eq!(e.path, Path::new("motions/walk.gltf"));
    expect_err(
        load(&src, "motions/walk.gltf", AnimationChoice::Index(5)),
        &["#5", "2 animations", "`Walk`, `Jump`"],
    );
}

#[test]
fn a_file_without_animations_says_so() {
    let mut g = Gltf::default();
    let (nodes, skins, anims) = character(&mut g, false);
    let mut json = g.json(nodes, skins, anims, None);
    json.as_object_mut().unwrap().remove("buffers");
    expect_err(load_json(&json), &["no animations"]);
}

#[test]
fn a_truncated_glb_is_refused() {
    let (_, mut json, g) = walk_files();
    json["buffers"][0].as_object_mut().unwrap().remove("uri");
    let bytes = g.glb(&json);
    for cut in [4, 11, 30, bytes.len() / 2, bytes.len() - 1] {
        expect_err(
            load_bytes(&bytes[..cut], "walk.glb"),
            &["walk.glb", "truncated"],
        );
    }
    // A chunk longer than the file says it is.
    let mut bad = bytes.clone();
    bad[12..16].copy_from_slice(&(bytes.len() as u32).to_le_bytes());
    expect_err(
        load_bytes(&bad, "walk.glb"),
        &["chunk 0 (JSON)", "truncated"],
    );
    // Buffer 0 wants more than the BIN chunk holds.
    let mut j = json.clone();
    j["buffers"][0]["byteLength"] = json!(g.bin.len() + 1000);
    expect_err(
        load_bytes(&g.glb(&j), "walk.glb"),
        &["byteLength", "BIN chunk"],
    );
}

#[test]
fn a_missing_bin_is_named_at_the_uri_line() {
    let (_, json, _) = walk_files();
    let text = serde_json::to_string_pretty(&json).unwrap();
    let mut src = MemorySource::new();
    src.insert("motions/walk.gltf", text.clone());
    let e = expect_err(
        load(&src, "motions/walk.gltf", AnimationChoice::First),
        &["motions/walk.bin", "no such file"],
    );
    assert_eq!(e.path, Path::new("motions/walk.gltf"));
    let uri_line = text.lines().position(|l| l.contains("\"uri\"")).unwrap() + 1;
    assert_eq!(e.line, Some(uri_line), "{e}");
}

#[test]
fn buffer_uris_that_leave_the_folder_or_bad_base64_are_refused() {
    let (_, mut json, _) = walk_files();
    for (uri, want) in [
        ("../walk.bin", "leaves the glTF file's folder"),
        ("/etc/walk.bin", "absolute"),
        ("https://example.com/walk.bin", "not a relative file path"),
        (
            "data:application/octet-stream;base64,AAAA*AAA",
            "bad base64",
        ),
        ("data:text/plain,hello", "not base64"),
    ] {
        json["buffers"][0]["uri"] = json!(uri);
        expect_err(load_json(&json), &["walk.gltf", want]);
    }
}

#[test]
fn accessor_bounds_are_checked_against_the_buffer() {
    let (_, json, g) = walk_files();
    let embed = |mut j: Value| {
        j["buffers"][0]["uri"] = json!(format!(
            "data:application/octet-stream;base64,{}",
            base64(&g.bin)
        ));
        j
    };
    // Walk's Hips rotation output is accessor 1: claim more keys than its view holds.
    let mut j = embed(json.clone());
    j["accessors"][1]["count"] = json!(400);
    let e = expect_err(
        load_json(&j),
        &["accessor 1", "needs", "bytes of buffer view 1"],
    );
    assert!(e.line.is_some(), "a .gltf error has a line: {e}");
    // A view past the end of its buffer.
    let mut j = embed(json.clone());
    j["bufferViews"][0]["byteOffset"] = json!(1u64 << 40);
    expect_err(load_json(&j), &["buffer view 0 covers bytes"]);
    // A count that would overflow an allocation, without a buffer view.
    let mut j = embed(json.clone());
    j["accessors"][1]
        .as_object_mut()
        .unwrap()
        .remove("bufferView");
    j["accessors"][1]["count"] = json!(1u64 << 60);
    expect_err(load_json(&j), &["accessor 1"]);
    // A stride shorter than an element.
    let mut j = embed(json.clone());
    j["bufferViews"][1]["byteStride"] = json!(8);
    expect_err(load_json(&j), &["byteStride 8"]);
    // A sampler whose output count does not match its input.
    let mut j = embed(json.clone());
    j["animations"][0]["samplers"][0]["output"] = json!(3);
    expect_err(load_json(&j), &["Walk", "channel 0", "VEC3"]);
    let mut j = embed(json);
    j["animations"][0]["samplers"][2]["interpolation"] = json!("LINEAR");
    expect_err(
        load_json(&j),
        &["Walk", "channel 2", "6 elements for 2 keys"],
    );
}

#[test]
fn input_times_must_be_finite_and_non_decreasing() {
    let mut g = Gltf::default();
    let (nodes, skins, _) = character(&mut g, false);
    let t = g.times(&[0.0, 0.5, 0.25]);
    let q = g.quats(&[rot_y(0.0), rot_y(1.0), rot_y(2.0)]);
    let nan = g.times(&[0.0, f32::NAN, 1.0]);
    let anims = json!([
        {"name": "Back", "channels": [{"sampler": 0, "target": {"node": SPINE, "path": "rotation"}}],
         "samplers": [{"input": t, "output": q}]},
        {"name": "NaN", "channels": [{"sampler": 0, "target": {"node": SPINE, "path": "rotation"}}],
         "samplers": [{"input": nan, "output": q}]},
    ]);
    let mut json = g.json(nodes, skins, anims, None);
    json["buffers"][0]["uri"] = json!(format!(
        "data:application/octet-stream;base64,{}",
        base64(&g.bin)
    ));
    let bytes = serde_json::to_vec_pretty(&json).unwrap();
    let p = Path::new("motions/walk.gltf");
    let src = MemorySource::new();
    let e = load_gltf_motion(&src, p, &bytes, AnimationChoice::Name("Back"), FPS);
    expect_err(
        e,
        &[
            "animation `Back`",
            "channel 0",
            "`Spine` rotation",
            "backwards at key 2",
        ],
    );
    let e = load_gltf_motion(&src, p, &bytes, AnimationChoice::Name("NaN"), FPS);
    expect_err(e, &["animation `NaN`", "channel 0", "finite"]);
}

#[test]
fn json_errors_have_a_line_and_column() {
    let text = "{\n  \"asset\": {\"version\": \"2.0\"},\n  \"nodes\": [ {\"name\": \"a\"} }\n}\n";
    let e = expect_err(load_bytes(text.as_bytes(), "walk.gltf"), &["walk.gltf:3:"]);
    assert_eq!(e.line, Some(3));
    let old = r#"{"asset": {"version": "1.0"}, "animations": []}"#;
    let e = expect_err(
        load_bytes(old.as_bytes(), "old.gltf"),
        &["version `1.0`", "2.x"],
    );
    let col = old.find("\"1.0\"").unwrap() + 1;
    assert_eq!((e.line, e.col), (Some(1), Some(col)), "{e}");
    expect_err(load_bytes(b"", "empty.gltf"), &["empty.gltf:1:"]);
}

#[test]
fn long_or_huge_animations_are_refused() {
    let mut g = Gltf::default();
    let (nodes, skins, _) = character(&mut g, false);
    let t = g.times(&[0.0, 7200.0]);
    let q = g.quats(&[rot_y(0.0), rot_y(1.0)]);
    let anims = json!([{"name": "Long", "channels": [{"sampler": 0, "target": {"node": SPINE, "path": "rotation"}}],
         "samplers": [{"input": t, "output": q}]}]);
    let mut json = g.json(nodes, skins, anims, None);
    json["buffers"][0]["uri"] = json!(format!(
        "data:application/octet-stream;base64,{}",
        base64(&g.bin)
    ));
    expect_err(
        load_json(&json),
        &["animation `Long`", "7200 s", "at most 3600 s"],
    );
}

#[test]
fn many_repeated_channels_give_one_warning_quickly() {
    // Found by the fuzzer: each repeated channel used to locate its own line, a pass over
    // the whole text each, so 20 000 repeats took seconds.
    let (_, mut json, g) = walk_files();
    json["buffers"][0]["uri"] = json!(format!(
        "data:application/octet-stream;base64,{}",
        base64(&g.bin)
    ));
    let first = json["animations"][0]["channels"][0].clone();
    let channels = json["animations"][0]["channels"].as_array_mut().unwrap();
    channels.extend(std::iter::repeat_n(first, 20_000));
    let t0 = std::time::Instant::now();
    let m = load_json(&json).unwrap();
    let took = t0.elapsed();
    check_walk(&m);
    assert_eq!(m.warnings.len(), 1, "{:?}", m.warnings);
    assert!(
        m.warnings[0].message.contains("20000 channels"),
        "{}",
        m.warnings[0]
    );
    assert!(m.warnings[0].line.is_some());
    assert!(took.as_secs_f64() < 1.0, "took {took:?}");
}
