//! `drape export`: the simulated meshes out to other tools, frame by frame. PC2 point caches
//! (with each mesh's OBJ, for Blender's Mesh Cache modifier or 3ds Max's Point Cache), a
//! numbered OBJ sequence, or one glTF 2.0 file whose meshes carry a morph target per frame
//! and an animation that steps through them.
//!
//! Coordinates are the scene's: metres, Y up, the character facing +Z (Blender's importers
//! turn Y-up files to Z-up; the Mesh Cache modifier takes the axes as options). A crowd is
//! every member's meshes at its place, `MESH_MEMBER`.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::geometry::{compute_normals, TriMesh};
use crate::scene::LoadedScene;
use crate::sim::World;

/// What `drape export` writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ExportFormat {
    /// `MESH.pc2` point caches and the `MESH.obj` they belong to.
    Pc2,
    /// `MESH/frame_0001.obj`… per mesh.
    Obj,
    /// `animation.gltf` and `animation.bin`: morph targets, one per frame.
    Gltf,
}

/// The most frames a glTF export may hold: each frame is a morph target of every mesh, and
/// each frame's weights name every target, so the file grows with the square of the count.
pub const MAX_GLTF_FRAMES: u32 = 1000;

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// A file could not be written.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// More frames than the format holds.
    #[error("{frames} frames: a glTF export holds at most {MAX_GLTF_FRAMES} (one morph target per frame); use --format pc2 for longer runs")]
    TooManyFrames {
        /// Frames asked for.
        frames: u32,
    },
    /// Nothing to export.
    #[error("the scene has no meshes to export")]
    Empty,
}

/// One exported mesh: its name, topology and where its vertices are this frame.
struct Track {
    name: String,
    mesh: TriMesh,
    /// pc2: the open cache file.
    pc2: Option<(PathBuf, std::io::BufWriter<std::fs::File>)>,
    /// glTF: every frame's positions, frame-major.
    frames: Vec<Vec3>,
}

/// Records frames of a world as they are simulated and writes them in one format.
pub struct Exporter {
    format: ExportFormat,
    dir: PathBuf,
    tracks: Vec<Track>,
    frames: u32,
    written: u32,
    fps: f32,
    files: Vec<PathBuf>,
}

fn write_err(path: &Path) -> impl FnOnce(std::io::Error) -> ExportError + '_ {
    move |source| ExportError::Write {
        path: path.to_path_buf(),
        source,
    }
}

/// A file-system-safe version of a mesh name.
fn file_name(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.is_empty() {
        "mesh".into()
    } else {
        s
    }
}

/// The world's meshes (skin, garments, the face's mask) in world space this frame; for a
/// crowd, every member's, named `MESH_MEMBER` (the member's place in the scene's list,
/// from 000), in the scene's order of members.
fn current(scene: &LoadedScene, world: &World) -> Vec<(String, TriMesh)> {
    if world.placements.is_empty() {
        return character(scene, world);
    }
    let sims: Vec<(&World, Vec<(String, TriMesh)>)> = std::iter::once(world)
        .chain(&world.crowd)
        .map(|w| (w, character(scene, w)))
        .collect();
    // (place in the scene's list, where it stands, its simulation's meshes)
    type Member<'a> = (u32, &'a glam::Affine3A, &'a [(String, TriMesh)]);
    let mut members: Vec<Member<'_>> = sims
        .iter()
        .flat_map(|(w, meshes)| {
            w.members
                .iter()
                .zip(&w.placements)
                .map(move |(&i, p)| (i, p, meshes.as_slice()))
        })
        .collect();
    members.sort_by_key(|m| m.0);
    let digits = members.len().to_string().len().max(3);
    let mut out = Vec::with_capacity(members.len() * sims[0].1.len());
    for (i, place, meshes) in members {
        for (name, mesh) in meshes {
            let mut t = mesh.clone();
            for p in &mut t.positions {
                *p = place.transform_point3(*p);
            }
            out.push((format!("{name}_{i:0digits$}"), t));
        }
    }
    out
}

/// One simulation's character (skin, garments, the face's mask) in world space this frame.
fn character(scene: &LoadedScene, world: &World) -> Vec<(String, TriMesh)> {
    let shift = world.origin.as_vec3();
    let mut out = Vec::new();
    for (k, (m, tri)) in world.meshes.iter().zip(&scene.trimeshes).enumerate() {
        let mut t = tri.clone();
        // As drawn: the skin pressed under the garments (see `sim::press`).
        t.positions = world
            .shown(k)
            .iter()
            .map(|p| Vec3::from(*p) + shift)
            .collect();
        out.push((m.name.clone(), t));
    }
    if let Some(f) = &world.face {
        let to_world = f.to_world(&world.skinning);
        out.push((
            "face".into(),
            TriMesh {
                positions: f
                    .sim
                    .pos
                    .iter()
                    .map(|p| Vec3::from(to_world.transform_point3a(*p)) + shift)
                    .collect(),
                uvs: Vec::new(),
                corner_uvs: Vec::new(),
                triangles: f.sim.triangles.clone(),
                groups: Vec::new(),
            },
        ));
    }
    out
}

fn normals(m: &TriMesh) -> Vec<Vec3> {
    let pos: Vec<glam::Vec3A> = m.positions.iter().map(|p| (*p).into()).collect();
    let mut n = vec![glam::Vec3A::Y; pos.len()];
    compute_normals(&pos, &m.triangles, &mut n);
    n.into_iter().map(Vec3::from).collect()
}

impl Exporter {
    /// Starts an export of `frames` frames of `scene` into `dir` (created), beginning at
    /// scene frame `first` (1-based), at the scene's frame rate.
    pub fn new(
        scene: &LoadedScene,
        dir: &Path,
        format: ExportFormat,
        frames: u32,
        first: u64,
    ) -> Result<Self, ExportError> {
        if format == ExportFormat::Gltf && frames > MAX_GLTF_FRAMES {
            return Err(ExportError::TooManyFrames { frames });
        }
        std::fs::create_dir_all(dir).map_err(write_err(dir))?;
        let fps = 1.0 / scene.world.solver.frame_dt.max(1e-6);
        let mut tracks = Vec::new();
        for (name, mesh) in current(scene, &scene.world) {
            let base = file_name(&name);
            let pc2 = match format {
                ExportFormat::Pc2 => {
                    let path = dir.join(format!("{base}.pc2"));
                    let file = std::fs::File::create(&path).map_err(write_err(&path))?;
                    let mut w = std::io::BufWriter::new(file);
                    // POINTCACHE2 header: magic, version 1, points, start frame, sample
                    // rate (frames between samples), samples; then x, y, z per point.
                    let mut head = Vec::with_capacity(32);
                    head.extend_from_slice(b"POINTCACHE2\0");
                    head.extend_from_slice(&1i32.to_le_bytes());
                    head.extend_from_slice(&(mesh.positions.len() as i32).to_le_bytes());
                    head.extend_from_slice(&(first as f32).to_le_bytes());
                    head.extend_from_slice(&1.0f32.to_le_bytes());
                    head.extend_from_slice(&(frames as i32).to_le_bytes());
                    w.write_all(&head).map_err(write_err(&path))?;
                    Some((path, w))
                }
                _ => None,
            };
            if format == ExportFormat::Obj {
                let sub = dir.join(&base);
                std::fs::create_dir_all(&sub).map_err(write_err(&sub))?;
            }
            tracks.push(Track {
                name,
                mesh,
                pc2,
                frames: Vec::new(),
            });
        }
        if tracks.is_empty() {
            return Err(ExportError::Empty);
        }
        Ok(Self {
            format,
            dir: dir.to_path_buf(),
            tracks,
            frames,
            written: 0,
            fps,
            files: Vec::new(),
        })
    }

    /// Records the world's current frame.
    pub fn record(&mut self, scene: &LoadedScene, world: &World) -> Result<(), ExportError> {
        if self.written >= self.frames {
            return Ok(());
        }
        self.written += 1;
        let now = current(scene, world);
        let first = self.written == 1;
        for (t, (_, m)) in self.tracks.iter_mut().zip(now) {
            if first {
                t.mesh.positions.clone_from(&m.positions);
            }
            match self.format {
                ExportFormat::Pc2 => {
                    if let Some((path, w)) = &mut t.pc2 {
                        let mut buf = Vec::with_capacity(m.positions.len() * 12);
                        for p in &m.positions {
                            for c in p.to_array() {
                                buf.extend_from_slice(&c.to_le_bytes());
                            }
                        }
                        w.write_all(&buf).map_err(write_err(path))?;
                    }
                }
                ExportFormat::Obj => {
                    let path = self
                        .dir
                        .join(file_name(&t.name))
                        .join(format!("frame_{:04}.obj", self.written));
                    let header = format!("{} frame {} (Drape, metres, Y up)", t.name, self.written);
                    let text = crate::scene::obj::write_obj(&m, &normals(&m), &header);
                    std::fs::write(&path, text).map_err(write_err(&path))?;
                }
                ExportFormat::Gltf => t.frames.extend_from_slice(&m.positions),
            }
        }
        Ok(())
    }

    /// Writes what remains (the meshes of a point cache, the glTF file) and returns every
    /// file written.
    pub fn finish(mut self) -> Result<Vec<PathBuf>, ExportError> {
        match self.format {
            ExportFormat::Pc2 => {
                for t in &mut self.tracks {
                    if let Some((path, mut w)) = t.pc2.take() {
                        w.flush().map_err(write_err(&path))?;
                        self.files.push(path);
                    }
                    let path = self.dir.join(format!("{}.obj", file_name(&t.name)));
                    let header = format!(
                        "{}: the mesh of {}.pc2 (its vertex order), at the first exported frame (Drape, metres, Y up)",
                        t.name,
                        file_name(&t.name)
                    );
                    let text = crate::scene::obj::write_obj(&t.mesh, &normals(&t.mesh), &header);
                    std::fs::write(&path, text).map_err(write_err(&path))?;
                    self.files.push(path);
                }
            }
            ExportFormat::Obj => {
                for t in &self.tracks {
                    for k in 1..=self.written {
                        self.files.push(
                            self.dir
                                .join(file_name(&t.name))
                                .join(format!("frame_{k:04}.obj")),
                        );
                    }
                }
            }
            ExportFormat::Gltf => {
                let (json, bin) = gltf(&self.tracks, self.written as usize, self.fps);
                let bin_path = self.dir.join("animation.bin");
                std::fs::write(&bin_path, &bin).map_err(write_err(&bin_path))?;
                let path = self.dir.join("animation.gltf");
                std::fs::write(&path, json).map_err(write_err(&path))?;
                self.files.push(path);
                self.files.push(bin_path);
            }
        }
        Ok(self.files)
    }
}

/// The glTF document and its buffer: per mesh, the first frame as the base positions, one
/// morph target per later frame (its offsets from the first), and a `weights` animation
/// that is 1 on frame k's target at frame k's time, linearly between.
fn gltf(tracks: &[Track], frames: usize, fps: f32) -> (String, Vec<u8>) {
    use serde_json::{json, Value};
    let mut bin: Vec<u8> = Vec::new();
    let mut views: Vec<Value> = Vec::new();
    let mut accessors: Vec<Value> = Vec::new();
    let mut view = |bin: &mut Vec<u8>, bytes: &[u8], target: Option<u32>| -> usize {
        while !bin.len().is_multiple_of(4) {
            bin.push(0);
        }
        let mut v = json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()});
        if let Some(t) = target {
            v["target"] = json!(t);
        }
        bin.extend_from_slice(bytes);
        views.push(v);
        views.len() - 1
    };
    let f32s = |v: &[f32]| -> Vec<u8> { v.iter().flat_map(|x| x.to_le_bytes()).collect() };
    let vec3_accessor = |accessors: &mut Vec<Value>, view: usize, pts: &[Vec3]| -> usize {
        let (lo, hi) = pts.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), p| (lo.min(*p), hi.max(*p)),
        );
        let (lo, hi) = if pts.is_empty() {
            (Vec3::ZERO, Vec3::ZERO)
        } else {
            (lo, hi)
        };
        accessors.push(json!({
            "bufferView": view, "componentType": 5126, "count": pts.len(), "type": "VEC3",
            "min": [lo.x, lo.y, lo.z], "max": [hi.x, hi.y, hi.z],
        }));
        accessors.len() - 1
    };
    let times: Vec<f32> = (0..frames).map(|k| k as f32 / fps).collect();
    let tv = view(&mut bin, &f32s(&times), None);
    accessors.push(json!({
        "bufferView": tv, "componentType": 5126, "count": frames, "type": "SCALAR",
        "min": [0.0], "max": [times.last().copied().unwrap_or(0.0)],
    }));
    let time_accessor = accessors.len() - 1;
    let targets = frames.saturating_sub(1);
    let mut meshes = Vec::new();
    let mut nodes = Vec::new();
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    for (i, t) in tracks.iter().enumerate() {
        let n = t.mesh.positions.len();
        let frame = |k: usize| &t.frames[k * n..(k + 1) * n];
        let base: &[Vec3] = if frames > 0 {
            frame(0)
        } else {
            &t.mesh.positions
        };
        let bytes: Vec<u8> = base.iter().flat_map(|p| f32s(&p.to_array())).collect();
        let pv = view(&mut bin, &bytes, Some(34962));
        let position = vec3_accessor(&mut accessors, pv, base);
        let idx: Vec<u8> = t
            .mesh
            .triangles
            .iter()
            .flat_map(|tri| tri.iter().flat_map(|v| v.to_le_bytes()))
            .collect();
        let iv = view(&mut bin, &idx, Some(34963));
        accessors.push(json!({
            "bufferView": iv, "componentType": 5125, "count": t.mesh.triangles.len() * 3,
            "type": "SCALAR",
        }));
        let indices = accessors.len() - 1;
        let mut morphs = Vec::new();
        for k in 1..frames {
            let d: Vec<Vec3> = frame(k).iter().zip(base).map(|(p, b)| *p - *b).collect();
            let bytes: Vec<u8> = d.iter().flat_map(|p| f32s(&p.to_array())).collect();
            let v = view(&mut bin, &bytes, Some(34962));
            morphs.push(json!({"POSITION": vec3_accessor(&mut accessors, v, &d)}));
        }
        let mut primitive = json!({"attributes": {"POSITION": position}, "indices": indices});
        if !morphs.is_empty() {
            primitive["targets"] = json!(morphs);
        }
        let mut mesh = json!({"name": t.name, "primitives": [primitive]});
        if targets > 0 {
            mesh["weights"] = json!(vec![0.0f32; targets]);
            let mut w = vec![0.0f32; frames * targets];
            for k in 1..frames {
                w[k * targets + (k - 1)] = 1.0;
            }
            let wv = view(&mut bin, &f32s(&w), None);
            accessors.push(json!({
                "bufferView": wv, "componentType": 5126, "count": frames * targets,
                "type": "SCALAR",
            }));
            samplers.push(json!({
                "input": time_accessor, "output": accessors.len() - 1, "interpolation": "LINEAR",
            }));
            channels.push(json!({
                "sampler": samplers.len() - 1, "target": {"node": i, "path": "weights"},
            }));
        }
        meshes.push(mesh);
        nodes.push(json!({"name": t.name, "mesh": i}));
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let mut doc = json!({
        "asset": {"version": "2.0", "generator": "Drape"},
        "scene": 0,
        "scenes": [{"nodes": (0..tracks.len()).collect::<Vec<_>>()}],
        "nodes": nodes,
        "meshes": meshes,
        "buffers": [{"uri": "animation.bin", "byteLength": bin.len()}],
        "bufferViews": views,
        "accessors": accessors,
    });
    if !channels.is_empty() {
        doc["animations"] = json!([{"name": "Drape", "samplers": samplers, "channels": channels}]);
    }
    (serde_json::to_string(&doc).unwrap_or_default(), bin)
}
