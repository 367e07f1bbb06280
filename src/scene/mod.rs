//! Scenes on disk: RON descriptions, OBJ meshes and motion clips, checked and assembled into
//! a [`World`]. This is the only place the simulation meets files.

pub mod bvh;
pub mod error;
pub mod face;
pub mod face_fit;
pub mod fit;
pub mod format;
pub mod gltf_motion;
pub mod landmarks;
pub mod motion;
pub mod obj;
pub mod source;
pub mod wav;

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3, Vec3A};
use serde::de::DeserializeOwned;

pub use error::LoadError;
pub use format::*;
pub use source::{builtin, AssetSource, FsSource, MemorySource, BUILTIN_SCENE};

use crate::geometry::{Ellipsoid, TriMesh};
use crate::rig::{Body, BoneEllipsoid, Clip, Skeleton, NO_PARENT};
use crate::sim::{Behaviour, BindOptions, ParticleMesh, World};

/// A loaded scene: the description as read, and the world built from it.
#[derive(Clone, Debug)]
pub struct LoadedScene {
    /// Where it came from.
    pub path: PathBuf,
    /// The description as read (saved back by the viewer).
    pub file: SceneFile,
    /// The simulation.
    pub world: World,
    /// Per mesh, the triangle mesh as loaded (for groups and UVs).
    pub trimeshes: Vec<TriMesh>,
    /// Every file the scene read, for reload-on-change.
    pub files: Vec<PathBuf>,
    /// The face's look (parts, texture), when the scene has a face.
    pub face: Option<face::LoadedFace>,
    /// What importing the motion did, when it came from a BVH or glTF file.
    pub motion: Option<motion::MotionReport>,
    /// Problems that did not stop the load, each naming its file (and line, where one
    /// exists).
    pub warnings: Vec<LoadError>,
}

/// Parses RON text into `T`, with file/line/column errors.
pub fn parse_ron<T: DeserializeOwned>(path: &Path, text: &str) -> Result<T, LoadError> {
    ron::Options::default()
        .from_str(text)
        .map_err(|e| LoadError::ron_in(path, text, &e))
}

/// Loads the built-in default scene.
pub fn load_builtin() -> Result<LoadedScene, LoadError> {
    load_scene(&builtin(), Path::new(BUILTIN_SCENE))
}

/// Each mesh's layer: as the scene gives it, else skins in layer 0 and garments in the
/// order they are listed from layer 1.
pub fn layers(meshes: &[MeshDesc]) -> Vec<u32> {
    let mut next = 0u32;
    meshes
        .iter()
        .map(|m| {
            m.layer.unwrap_or_else(|| match m.kind {
                MeshKind::Skin => 0,
                MeshKind::Garment => {
                    next += 1;
                    next
                }
            })
        })
        .collect()
}

/// Loads a scene and everything it names.
pub fn load_scene(src: &dyn AssetSource, path: &Path) -> Result<LoadedScene, LoadError> {
    load_scene_with(src, path, None)
}

/// Loads a scene, playing the motion file `motion` (a path on the file system, as given on
/// the command line) instead of the scene's own, with the import options at their defaults
/// and the scene's playback speed.
pub fn load_scene_with(
    src: &dyn AssetSource,
    path: &Path,
    motion: Option<&Path>,
) -> Result<LoadedScene, LoadError> {
    let path = source::normalize(path);
    let text = src.read(&path)?;
    let mut file: SceneFile = parse_ron(&path, &text)?;
    let overlay;
    let src = match motion {
        Some(m) => {
            let m = source::normalize(m);
            let speed = file.motion.speed;
            file.motion = MotionDesc::new(m.to_string_lossy());
            file.motion.speed = speed;
            overlay = motion::WithMotion {
                base: src,
                motion: m,
            };
            &overlay as &dyn AssetSource
        }
        None => src,
    };
    let mut files = vec![path.clone()];
    // A member that names the scene's own motion plays it as the rest do, in their simulations.
    let scene_motion = file.motion.clone();
    for m in &mut file.crowd {
        if m.motion.as_ref() == Some(&scene_motion) {
            m.motion = None;
        }
    }
    check_scene_values(&path, &text, &file)?;

    let skel_path = source::resolve(&path, &file.character.skeleton);
    let skel_text = read_ref(src, &path, &text, &file.character.skeleton, &skel_path)?;
    let body = build_body(&skel_path, &skel_text)?;
    files.push(skel_path);

    let clip_path = source::resolve(&path, &file.motion.clip);
    let loaded_motion = motion::load_motion(src, (&path, &text), &file.motion, &clip_path, &body)?;
    for w in &loaded_motion.warnings {
        log::warn!("{w}");
    }
    let motion::LoadedMotion {
        clip,
        report: motion_report,
        warnings: mut load_warnings,
    } = loaded_motion;
    files.push(clip_path);
    // Each motion of a crowd's members once, checked with the scene's.
    let mut member_motions: Vec<(MotionDesc, crate::rig::Clip)> = Vec::new();
    for m in &file.crowd {
        let Some(desc) = &m.motion else { continue };
        if member_motions.iter().any(|(d, _)| d == desc) {
            continue;
        }
        let clip_path = source::resolve(&path, &desc.clip);
        let loaded = motion::load_motion(src, (&path, &text), desc, &clip_path, &body)?;
        for w in &loaded.warnings {
            log::warn!("{w}");
        }
        load_warnings.extend(loaded.warnings);
        files.push(clip_path);
        member_motions.push((desc.clone(), loaded.clip));
    }

    let mut meshes = Vec::new();
    let mut trimeshes = Vec::new();
    for (k, m) in file.character.meshes.iter().enumerate() {
        if file.character.meshes[..k].iter().any(|o| o.name == m.name) {
            return Err(LoadError::near(
                &path,
                &text,
                &format!("\"{}\"", m.name),
                format!(
                    "mesh name `{}` is used twice: expected unique names",
                    m.name
                ),
            ));
        }
        let obj_path = source::resolve(&path, &m.obj);
        let ext = obj_path
            .extension()
            .map(|e| e.to_string_lossy().to_lowercase())
            .unwrap_or_default();
        let mut file_weights = Vec::new();
        let mut tri = if ext == "gltf" || ext == "glb" {
            // A glTF file's meshes, posed by its skin at rest; its weights carried onto the
            // scene's skeleton.
            let bytes = src
                .read_bytes(&obj_path)
                .map_err(|e| refer(&path, &text, &m.obj, e))?;
            let g = gltf_motion::load_gltf_body(src, &obj_path, &bytes)?;
            load_warnings.extend(g.warnings);
            if m.weights == SkinWeights::File && !g.weights.is_empty() {
                let (w, matched) = crate::rig::retarget::carry_skin_weights(
                    &g.joint_names,
                    &g.joint_parents,
                    &g.weights,
                    &body.skeleton,
                );
                // A rig that shares no joint with the skeleton says nothing about it.
                if matched >= MIN_MATCHED_JOINTS {
                    file_weights = w;
                } else {
                    load_warnings.push(LoadError::near(
                        &path,
                        &text,
                        &format!("\"{}\"", m.name),
                        format!(
                            "mesh `{}`: {matched} of the {} joints of {}'s skin match the skeleton's by name or role: expected at least {MIN_MATCHED_JOINTS}; Drape's own weights are used (set `weights: Derived` to say so)",
                            m.name,
                            g.joint_names.len(),
                            obj_path.display()
                        ),
                    ));
                }
            }
            g.mesh
        } else {
            let obj_text = read_ref(src, &path, &text, &m.obj, &obj_path)?;
            obj::parse_obj(&obj_path, &obj_text)?
        };
        if let Some(t) = &m.transform {
            place_mesh(&mut tri, t).map_err(|msg| {
                LoadError::near(
                    &path,
                    &text,
                    &format!("\"{}\"", m.name),
                    format!("mesh `{}`: {msg}", m.name),
                )
            })?;
        }
        if let Some(msg) = placement_warning(&tri, &body, m.kind == MeshKind::Skin) {
            load_warnings.push(LoadError::near(
                &path,
                &text,
                &format!("\"{}\"", m.name),
                format!("mesh `{}` {msg}", m.name),
            ));
        }
        files.push(obj_path);
        let behaviour = mesh_behaviour(src, &path, &text, m, &tri, &body, &mut files)?;
        let mut joints = Vec::new();
        for j in &m.bind_joints {
            match body.skeleton.find(j) {
                Some(i) => joints.push(i),
                None => {
                    return Err(LoadError::near(
                        &path,
                        &text,
                        &format!("\"{j}\""),
                        format!("mesh `{}` binds to unknown joint `{j}`", m.name),
                    ))
                }
            }
        }
        meshes.push(ParticleMesh::build(
            &m.name,
            &tri,
            behaviour,
            m.params.clone(),
            &body,
            &BindOptions {
                joints,
                skin: m.kind == MeshKind::Skin,
                weights: file_weights,
            },
        ));
        trimeshes.push(tri);
    }
    // Sticky garment particles lying on the skin move as the skin beneath them does.
    if let Some(skin) = file
        .character
        .meshes
        .iter()
        .position(|m| m.kind == MeshKind::Skin)
    {
        let beneath = meshes[skin].clone();
        for (mesh, desc) in meshes.iter_mut().zip(&file.character.meshes) {
            if desc.kind == MeshKind::Garment {
                mesh.inherit_binding(&beneath, &body);
            }
        }
    }
    let face_joint = match &file.face {
        Some(d) => Some(body.skeleton.find(&d.joint).ok_or_else(|| {
            LoadError::near(
                &path,
                &text,
                &format!("\"{}\"", d.joint),
                format!("the face rides on unknown joint `{}`", d.joint),
            )
        })?),
        None => None,
    };
    if let Some(d) = &file.face {
        for (mesh, group) in &d.replaces {
            let tri = file
                .character
                .meshes
                .iter()
                .position(|m| m.name == *mesh)
                .and_then(|k| trimeshes.get(k));
            let Some(tri) = tri else {
                return Err(LoadError::near(
                    &path,
                    &text,
                    &format!("(\"{mesh}\""),
                    format!("the face replaces a group of mesh `{mesh}`, but the scene has no such mesh"),
                ));
            };
            if tri.group_vertices(group).is_none() {
                let known: Vec<&str> = tri.groups.iter().map(|(n, _)| n.as_str()).collect();
                return Err(LoadError::near(
                    &path,
                    &text,
                    &format!("\"{group}\")"),
                    format!("the face replaces group `{group}` of mesh `{mesh}`: expected one of {known:?}"),
                ));
            }
        }
    }
    // Every file is read and checked before the world settles, the costly part of loading,
    // so a bad track or face file is reported at once.
    let mut loaded_face = None;
    let mut attached = None;
    if let (Some(d), Some(joint)) = (&file.face, face_joint) {
        let (lf, track) = load_face_and_track(src, &path, &text, d, &mut files)?;
        let sim = crate::face::FaceSim::new(&lf.model, lf.params.clone(), track);
        attached = Some(crate::sim::AttachedFace {
            sim,
            joint,
            offset: d.offset,
            ms: 0.0,
        });
        loaded_face = Some(lf);
    }
    let mut world = World::layered(
        body,
        clip,
        meshes,
        file.forces.clone(),
        file.solver.clone(),
        &layers(&file.character.meshes),
        attached,
    );
    world.clip_speed = file.motion.speed;
    // Every core: the results are the same to the bit on any number of threads.
    world.workers = crate::sim::Workers::new(0);
    if !file.crowd.is_empty() {
        build_crowd(&mut world, &file.crowd, &member_motions);
    }
    log::info!(
        "loaded {}: {} meshes, {} particles, {} files{}",
        path.display(),
        world.meshes.len(),
        world.meshes.iter().map(|m| m.len()).sum::<usize>(),
        files.len(),
        if world.face.is_some() { ", a face" } else { "" }
    );
    Ok(LoadedScene {
        path,
        file,
        world,
        trimeshes,
        files,
        motion: motion_report,
        warnings: load_warnings,
        face: loaded_face,
    })
}

/// The most members a crowd may have.
pub const MAX_CROWD: usize = 10_000;
/// The most simulations a crowd may have (different `time_offset`s and motions): each holds a copy of
/// the character's meshes, a few megabytes.
pub const MAX_CROWD_SIMULATIONS: usize = 256;

/// Makes `world` a crowd of `members`: members with the same motion that start at the same
/// clip time share one simulation (the first of them `world` itself, the others in
/// `world.crowd`), each simulation with the placements of its members. `motions` holds
/// every member's own motion (see [`format::CrowdMember::motion`]), loaded.
fn build_crowd(
    world: &mut World,
    members: &[format::CrowdMember],
    motions: &[(MotionDesc, crate::rig::Clip)],
) {
    // A simulation: the member's motion (`None`: the scene's) and start.
    type Start = (Option<usize>, u32);
    let mut starts: Vec<Start> = Vec::new();
    let mut placements: Vec<Vec<glam::Affine3A>> = Vec::new();
    let mut who: Vec<Vec<u32>> = Vec::new();
    for (i, m) in members.iter().enumerate() {
        let motion = m
            .motion
            .as_ref()
            .and_then(|d| motions.iter().position(|(o, _)| o == d));
        let key = (motion, m.time_offset.to_bits());
        let k = match starts.iter().position(|s| *s == key) {
            Some(k) => k,
            None => {
                starts.push(key);
                placements.push(Vec::new());
                who.push(Vec::new());
                starts.len() - 1
            }
        };
        who[k].push(i as u32);
        placements[k].push(glam::Affine3A::from_rotation_translation(
            Quat::from_rotation_y(m.heading.to_radians()),
            m.position,
        ));
    }
    let mut template = world.clone();
    template.workers = crate::sim::Workers::serial();
    let start = |w: &mut World, (motion, offset): Start| {
        w.clip_offset = f64::from(f32::from_bits(offset));
        if let Some((desc, clip)) = motion.and_then(|k| motions.get(k)) {
            w.clip = clip.clone();
            w.clip_speed = desc.speed;
        }
    };
    let mut crowd: Vec<World> = starts
        .iter()
        .zip(placements.iter_mut().zip(&mut who))
        .skip(1)
        .map(|(&s, (p, i))| {
            let mut w = template.clone();
            start(&mut w, s);
            w.placements = std::mem::take(p);
            w.members = std::mem::take(i);
            w
        })
        .collect();
    // Each settles in its own first pose, side by side.
    let workers = world.workers.clone();
    workers.install(|| workers.each(&mut crowd, World::reset));
    world.placements = std::mem::take(&mut placements[0]);
    world.members = std::mem::take(&mut who[0]);
    if starts[0] != (None, 0.0f32.to_bits()) {
        start(world, starts[0]);
        world.reset();
    }
    world.crowd = crowd;
}

/// The face a scene names and the track that drives it (from a track file, a FAP file or a
/// sentence; neutral when none is given).
fn load_face_and_track(
    src: &dyn AssetSource,
    scene_path: &Path,
    scene_text: &str,
    d: &FaceDesc,
    files: &mut Vec<PathBuf>,
) -> Result<(face::LoadedFace, crate::face::Track), LoadError> {
    let fps = 60.0;
    let given = [d.track.is_some(), d.fap.is_some(), d.speech.is_some()]
        .iter()
        .filter(|b| **b)
        .count();
    if given > 1 {
        let (line, col) = error::field_of(scene_text, "face").unwrap_or((1, 1));
        return Err(LoadError::at(
            scene_path,
            line,
            Some(col),
            "the face names more than one of `track`, `fap` and `speech`: expected at most one",
        ));
    }
    if d.track_fps.is_some() && d.track.is_none() {
        let (line, col) = error::field_of(scene_text, "track_fps").unwrap_or((1, 1));
        return Err(LoadError::at(
            scene_path,
            line,
            Some(col),
            "`track_fps` without a `track`: expected it beside a track folder of .pts frames",
        ));
    }
    let face_path = source::resolve(scene_path, &d.file);
    let photo = d.photo.as_ref().map(|p| source::resolve(scene_path, p));
    let mut lf = face::load_face_with(src, &face_path, photo.as_deref()).map_err(|e| {
        // The face file or the photo could not be read at all: point at the scene's line.
        let named = if e.path == face_path {
            Some(d.file.as_str())
        } else if Some(&e.path) == photo.as_ref() {
            d.photo.as_deref()
        } else {
            None
        };
        match named {
            Some(w)
                if e.message.starts_with("cannot read file") || e.message.starts_with("is ") =>
            {
                refer(scene_path, scene_text, w, e)
            }
            _ => e,
        }
    })?;
    files.extend(lf.files.iter().cloned());
    if let Some(sc) = &d.scan {
        // The speaker's own head: the face fitted to the scan, keeping its shape.
        let obj = source::resolve(scene_path, &sc.obj);
        let landmarks = source::resolve(scene_path, &sc.landmarks);
        let fit =
            face_fit::fit_scan(src, &lf.model, &lf.params, &obj, &landmarks).map_err(|e| {
                let named = if e.path == obj {
                    &sc.obj
                } else {
                    &sc.landmarks
                };
                if e.message.starts_with("cannot read file") {
                    refer(scene_path, scene_text, named, e)
                } else {
                    e
                }
            })?;
        lf.model.positions = fit.positions;
        lf.model.skull = fit.skull;
        lf.model.jaw = fit.jaw;
        lf.model.jaw_pivot = fit.jaw_pivot;
        lf.fitted = true;
        files.push(obj);
        files.push(landmarks);
    }
    let model = &lf.model;
    let neutral = model.neutral();
    let track = if let Some(t) = &d.track {
        let p = source::resolve(scene_path, t);
        let (track, _, warnings, read) =
            landmarks::load_track_from(src, &p, &neutral, fps, d.track_fps).map_err(|e| {
                if e.path == p && e.line.is_none() {
                    refer(scene_path, scene_text, t, e)
                } else {
                    e
                }
            })?;
        for w in warnings {
            log::warn!("{w}");
        }
        files.extend(read);
        track
    } else if let Some(f) = &d.fap {
        let p = source::resolve(scene_path, f);
        let text = read_ref(src, scene_path, scene_text, f, &p)?;
        let fap = face::parse_fap(&p, &text)?;
        files.push(p);
        // The pupils too, for the eyeball FAPs.
        face::fap_to_track(&fap, &model.neutral_with_pupils(), &model.fapu(), fps)
    } else if let Some(sentence) = &d.speech {
        crate::face::speech::speech_track(sentence, &neutral, model.jaw_pivot, model.jaw_axis, fps)
    } else {
        crate::face::Track {
            head: Vec::new(),
            fps,
            points: neutral.iter().map(|(id, _)| *id).collect(),
            frames: vec![neutral.iter().map(|(_, p)| *p).collect()],
        }
    };
    if let Some(a) = &d.audio {
        let p = source::resolve(scene_path, a);
        let bytes = src
            .read_bytes(&p)
            .map_err(|e| refer(scene_path, scene_text, a, e))?;
        let audio = wav::parse_wav(&p, &bytes)?;
        let (sound, face) = (audio.duration(), track.len() as f64 / f64::from(fps));
        if (sound - face).abs() > 0.5 {
            log::warn!(
                "{}: the sound lasts {sound:.2} s and the face's track {face:.2} s: the shorter ends early",
                p.display()
            );
        }
        lf.audio = Some(std::sync::Arc::new(audio));
        files.push(p);
    }
    // A speaker's own head keeps its shape: the track gives only its motion.
    let track = if lf.fitted {
        crate::face::landmarks::retarget(&track, &model.neutral_with_pupils())
    } else {
        track
    };
    Ok((lf, track))
}

/// Checks what the field-level limits (checked while parsing, see [`crate::range`]) cannot:
/// relations between fields.
fn check_scene_values(path: &Path, text: &str, file: &SceneFile) -> Result<(), LoadError> {
    let at_field = |block: &str, field: &str, msg: String| {
        let (line, col) = error::field_offset(text, block)
            .and_then(|b| Some(b + error::field_offset(&text[b..], field)?))
            .map_or((1, 1), |o| error::position(text, o));
        LoadError::at(path, line, Some(col), msg)
    };
    if let Err((field, msg)) = file.solver.validate() {
        return Err(at_field("solver", field, format!("`{field}`: {msg}")));
    }
    if !file.crowd.is_empty() {
        let (line, col) = error::field_of(text, "crowd").unwrap_or((1, 1));
        if file.crowd.len() > MAX_CROWD {
            return Err(LoadError::at(
                path,
                line,
                Some(col),
                format!(
                    "a crowd of {} members: expected at most {MAX_CROWD}",
                    file.crowd.len()
                ),
            ));
        }
        if file.face.is_some() {
            return Err(LoadError::at(
                path,
                line,
                Some(col),
                "a crowd with a `face`: a crowd's members have no faces, expected one or the other",
            ));
        }
        // Counted before any is made: each is a copy of the character's meshes.
        let mut starts: Vec<(Option<&MotionDesc>, u32)> = Vec::new();
        for m in &file.crowd {
            let key = (m.motion.as_ref(), m.time_offset.to_bits());
            if !starts.contains(&key) {
                starts.push(key);
            }
            if starts.len() > MAX_CROWD_SIMULATIONS {
                break;
            }
        }
        if starts.len() > MAX_CROWD_SIMULATIONS {
            return Err(LoadError::at(
                path,
                line,
                Some(col),
                format!(
                    "a crowd with more than {MAX_CROWD_SIMULATIONS} different starts (`time_offset` and `motion`): expected at most {MAX_CROWD_SIMULATIONS} (each is a simulation of its own; members that share one are drawn as copies of it)",
                ),
            ));
        }
    }
    if let Err((field, msg)) = file.forces.validate() {
        return Err(at_field("forces", field, format!("`{field}`: {msg}")));
    }
    // Field ranges were checked while parsing; this is a second line of defence for values
    // a future field might not check, reported after the mesh's own name.
    for m in &file.character.meshes {
        if let Err((field, msg)) = m.params.validate() {
            let quoted = format!("\"{}\"", m.name);
            let (line, col) = text
                .find(&quoted)
                .and_then(|b| Some(b + error::field_offset(&text[b..], field)?))
                .map_or((1, 1), |o| error::position(text, o));
            return Err(LoadError::at(
                path,
                line,
                Some(col),
                format!("mesh `{}`: `{field}`: {msg}", m.name),
            ));
        }
    }
    if file.camera.eye.distance(file.camera.target) < 1e-4 {
        return Err(at_field(
            "camera",
            "target",
            "the camera's eye and target are at the same place: expected a target away from the eye".into(),
        ));
    }
    Ok(())
}

/// Reads a file the scene names; a file that cannot be read at all (missing, a folder, too
/// large) is reported at the place in the scene that names it.
fn read_ref(
    src: &dyn AssetSource,
    scene_path: &Path,
    scene_text: &str,
    written: &str,
    resolved: &Path,
) -> Result<String, LoadError> {
    src.read(resolved)
        .map_err(|e| refer(scene_path, scene_text, written, e))
}

/// Re-points a file-level error about a named file at the scene line that names it.
pub(crate) fn refer(scene_path: &Path, scene_text: &str, written: &str, e: LoadError) -> LoadError {
    if e.line.is_some() {
        return e;
    }
    // RON writes the path escaped; a file may also hold it raw (a newline inside quotes).
    let escaped = ron::to_string(written).unwrap_or_default();
    let raw = format!("\"{written}\"");
    match error::line_of(scene_text, &escaped).or_else(|| error::line_of(scene_text, &raw)) {
        Some((line, col)) => LoadError::at(
            scene_path,
            line,
            Some(col),
            format!("`{}`: {}", e.path.display(), e.message),
        ),
        None => e,
    }
}

pub use crate::rig::clip::MAX_CLIP_ROTATIONS;
/// The most joints a skeleton may have.
pub const MAX_JOINTS: usize = 1024;
/// The fewest joints of a glTF mesh's skin that must match the skeleton's for its weights
/// to be used (a lone root always matches the pelvis).
const MIN_MATCHED_JOINTS: usize = 3;
/// The most ellipsoids a body may have.
pub const MAX_ELLIPSOIDS: usize = 1024;

/// Reads a behaviour map file for mesh `mesh` of `vertices` vertices.
pub fn load_behaviour_map(
    path: &Path,
    text: &str,
    mesh: &str,
    vertices: usize,
) -> Result<Vec<Behaviour>, LoadError> {
    let f: BehaviourMapFile = parse_ron(path, text)?;
    let at = |field: &str, msg: String| {
        let (line, col) = error::field_of(text, field).unwrap_or((1, 1));
        LoadError::at(path, line, Some(col), msg)
    };
    if f.vertices != vertices {
        return Err(at(
            "vertices",
            format!(
                "map covers {} vertices but mesh `{mesh}` has {vertices}: expected {vertices}",
                f.vertices
            ),
        ));
    }
    f.decode().map_err(|e| at("runs", e))
}

fn mesh_behaviour(
    src: &dyn AssetSource,
    scene_path: &Path,
    scene_text: &str,
    m: &MeshDesc,
    tri: &TriMesh,
    body: &Body,
    files: &mut Vec<PathBuf>,
) -> Result<Vec<Behaviour>, LoadError> {
    let mut map = match m.preset {
        Some(preset) if m.kind == MeshKind::Garment => {
            crate::sim::preset_behaviour(preset, &tri.positions, body)
        }
        Some(_) => {
            let quoted = format!("\"{}\"", m.name);
            let (line, col) = scene_text
                .find(&quoted)
                .and_then(|b| Some(b + error::field_offset(&scene_text[b..], "preset")?))
                .map_or((1, 1), |o| error::position(scene_text, o));
            return Err(LoadError::at(
                scene_path,
                line,
                Some(col),
                format!(
                    "mesh `{}` is a skin: a preset is for garments (Pants, Shirt, Skirt, Dress)",
                    m.name
                ),
            ));
        }
        None => vec![m.behaviour; tri.positions.len()],
    };
    for (group, b) in &m.groups {
        let Some(verts) = tri.group_vertices(group) else {
            let known: Vec<&str> = tri.groups.iter().map(|(n, _)| n.as_str()).collect();
            return Err(LoadError::near(
                scene_path,
                scene_text,
                &format!("\"{group}\""),
                format!(
                    "mesh `{}` has no group `{group}`: expected one of {known:?}",
                    m.name
                ),
            ));
        };
        for v in verts {
            map[v as usize] = *b;
        }
    }
    if let Some(map_file) = &m.behaviour_map {
        let p = source::resolve(scene_path, map_file);
        let text = read_ref(src, scene_path, scene_text, map_file, &p)?;
        map = load_behaviour_map(&p, &text, &m.name, tri.positions.len())?;
        files.push(p);
    }
    if let Some(painted) = &m.painted {
        let at_painted = |msg: String| {
            let quoted = format!("\"{}\"", m.name);
            let (line, col) = scene_text
                .find(&quoted)
                .and_then(|b| Some(b + error::field_offset(&scene_text[b..], "painted")?))
                .map_or((1, 1), |o| error::position(scene_text, o));
            LoadError::at(scene_path, line, Some(col), msg)
        };
        if painted.vertices != tri.positions.len() {
            return Err(at_painted(format!(
                "painted map of mesh `{}` covers {} vertices but the mesh has {}",
                m.name,
                painted.vertices,
                tri.positions.len()
            )));
        }
        map = painted
            .decode()
            .map_err(|e| at_painted(format!("painted map of mesh `{}`: {e}", m.name)))?;
    }
    Ok(map)
}

/// Builds the body from a skeleton file's text.
pub fn build_body(path: &Path, text: &str) -> Result<Body, LoadError> {
    let f: SkeletonFile = parse_ron(path, text)?;
    let count_at = |field: &str, msg: String| {
        let (line, col) = error::field_of(text, field).unwrap_or((1, 1));
        LoadError::at(path, line, Some(col), msg)
    };
    if f.joints.len() > MAX_JOINTS {
        return Err(count_at(
            "joints",
            format!("{} joints: expected at most {MAX_JOINTS}", f.joints.len()),
        ));
    }
    if f.ellipsoids.len() > MAX_ELLIPSOIDS {
        return Err(count_at(
            "ellipsoids",
            format!(
                "{} ellipsoids: expected at most {MAX_ELLIPSOIDS}",
                f.ellipsoids.len()
            ),
        ));
    }
    if f.joints.is_empty() {
        return Err(LoadError::file(
            path,
            "no joints: expected at least a root joint",
        ));
    }
    let mut names = Vec::new();
    let mut parents = Vec::new();
    let mut offsets = Vec::new();
    for j in &f.joints {
        let here = |msg: String| LoadError::near(path, text, &format!("\"{}\"", j.name), msg);
        if names.contains(&j.name) {
            return Err(here(format!("joint `{}` is defined twice", j.name)));
        }
        let parent = match &j.parent {
            None => {
                if !parents.is_empty() {
                    return Err(here(format!(
                        "joint `{}` has no parent but only the first joint may be the root",
                        j.name
                    )));
                }
                NO_PARENT
            }
            Some(p) => match names.iter().position(|n| n == p) {
                Some(i) => i as u32,
                None => {
                    return Err(here(format!(
                        "joint `{}` names parent `{p}`, which is not defined before it",
                        j.name
                    )))
                }
            },
        };
        if !j.offset.is_finite() {
            return Err(here(format!("joint `{}` has a non-finite offset", j.name)));
        }
        names.push(j.name.clone());
        parents.push(parent);
        offsets.push(j.offset);
    }
    let n = names.len();
    let skeleton = Skeleton::new(names, parents, offsets, vec![Quat::IDENTITY; n]);
    let mut ellipsoids = Vec::new();
    for e in &f.ellipsoids {
        let here = |msg: String| LoadError::near(path, text, &format!("\"{}\"", e.name), msg);
        if ellipsoids.iter().any(|o: &BoneEllipsoid| o.name == e.name) {
            return Err(here(format!("ellipsoid `{}` is defined twice", e.name)));
        }
        let Some(joint) = skeleton.find(&e.joint) else {
            return Err(here(format!(
                "ellipsoid `{}` is carried by unknown joint `{}`",
                e.name, e.joint
            )));
        };
        if !(e.radii.is_finite() && e.radii.min_element() > 0.0) {
            return Err(here(format!(
                "ellipsoid `{}` has radii {:?}: expected three positive lengths in metres",
                e.name,
                e.radii.to_array()
            )));
        }
        if !e.center.is_finite() || !e.rotation.is_finite() || e.rotation.length() < 1e-6 {
            return Err(here(format!(
                "ellipsoid `{}` needs a finite centre and a non-zero rotation quaternion",
                e.name
            )));
        }
        ellipsoids.push(BoneEllipsoid {
            name: e.name.clone(),
            joint,
            rest: Ellipsoid::new(e.center, e.rotation.normalize(), e.radii),
        });
    }
    if ellipsoids.is_empty() {
        return Err(LoadError::file(
            path,
            "no ellipsoids: expected the body's anatomy",
        ));
    }
    Ok(Body {
        skeleton,
        ellipsoids,
    })
}

/// Builds a clip from a clip file's text, mapping its joints onto `skeleton`.
pub fn build_clip(path: &Path, text: &str, skeleton: &Skeleton) -> Result<Clip, LoadError> {
    let f: ClipFile = parse_ron(path, text)?;
    if !(f.fps.is_finite() && f.fps > 0.0) {
        return Err(LoadError::near(
            path,
            text,
            "fps",
            format!("fps is {}: expected a positive key rate", f.fps),
        ));
    }
    if f.root_translation.len() != f.rotations.len() || f.rotations.is_empty() {
        return Err(LoadError::near(
            path,
            text,
            "root_translation",
            format!(
                "{} root translations but {} rotation keys: expected the same non-zero number",
                f.root_translation.len(),
                f.rotations.len()
            ),
        ));
    }
    let mut map = Vec::with_capacity(f.joints.len());
    for name in &f.joints {
        match skeleton.find(name) {
            Some(j) => map.push(j as usize),
            None => {
                return Err(LoadError::near(
                    path,
                    text,
                    &format!("\"{name}\""),
                    format!("clip animates joint `{name}`, which the skeleton does not have"),
                ))
            }
        }
    }
    let joints = skeleton.len();
    if joints.saturating_mul(f.rotations.len()) > MAX_CLIP_ROTATIONS {
        return Err(LoadError::near(
            path,
            text,
            "rotations",
            format!(
                "{} keys of a {joints}-joint skeleton: expected at most {MAX_CLIP_ROTATIONS} rotations in all",
                f.rotations.len()
            ),
        ));
    }
    let mut rotations = vec![Quat::IDENTITY; joints * f.rotations.len()];
    for (k, key) in f.rotations.iter().enumerate() {
        if key.len() != f.joints.len() {
            let (line, col) = error::field_offset(text, "rotations")
                .and_then(|r| error::nth_inner_list(text, r, k))
                .map_or((1, 1), |o| error::position(text, o));
            return Err(LoadError::at(
                path,
                line,
                Some(col),
                format!(
                    "key {} has {} rotations: expected one per joint ({})",
                    k + 1,
                    key.len(),
                    f.joints.len()
                ),
            ));
        }
        for (q, &j) in key.iter().zip(&map) {
            if !q.is_finite() || q.length() < 1e-6 {
                return Err(LoadError::file(
                    path,
                    format!(
                        "key {k}: rotation of `{}` is not a valid quaternion",
                        skeleton.names[j]
                    ),
                ));
            }
            rotations[k * joints + j] = q.normalize();
        }
    }
    if let Some(k) = f.root_translation.iter().position(|t| !t.is_finite()) {
        return Err(LoadError::file(
            path,
            format!("root translation of key {k} is not finite"),
        ));
    }
    Ok(Clip {
        fps: f.fps,
        looping: f.looping,
        joints,
        rotations,
        root_translation: f.root_translation.iter().map(|&t| Vec3A::from(t)).collect(),
    })
}

/// Writes RON text in the project's style.
pub fn to_ron<T: serde::Serialize>(value: &T) -> Result<String, ron::Error> {
    let cfg = ron::ser::PrettyConfig::new()
        .depth_limit(4)
        .struct_names(true);
    ron::ser::to_string_pretty(value, cfg)
}

/// Convenience: a vector as a RON-friendly tuple.
pub fn vec3_tuple(v: Vec3) -> (f32, f32, f32) {
    (v.x, v.y, v.z)
}

/// Moves a mesh's vertices by its scene transform; refuses one that carries a vertex out
/// of the world's range.
pub(crate) fn place_mesh(tri: &mut TriMesh, t: &format::MeshTransform) -> Result<(), String> {
    let a = t.matrix();
    for (k, p) in tri.positions.iter_mut().enumerate() {
        let q = a.transform_point3(*p);
        if !q.is_finite() || q.abs().max_element() > crate::range::OBJ_COORD.max as f32 {
            return Err(format!(
                "its transform puts vertex {} at ({:.1}, {:.1}, {:.1}): expected every vertex within {} m of the origin",
                k + 1,
                q.x,
                q.y,
                q.z,
                crate::range::OBJ_COORD.max
            ));
        }
        *p = q;
    }
    Ok(())
}

/// Half a mesh's vertices farther than this (metres) from every ellipsoid, and the mesh is
/// not where its skeleton is.
const AWAY_M: f32 = 0.1;

/// A skin whose bounds' centre is farther than this fraction of the skeleton's height from
/// the skeleton's, or whose height differs from it by more than this fraction, is not on it.
const SKIN_OFF: f32 = 0.1;

/// A warning for a mesh that does not lie on its skeleton's ellipsoids in the rest pose:
/// off to one side, in another unit or with another up axis. It says by how much and which
/// transform would bring it there. `None` when at least half its vertices lie within
/// [`AWAY_M`] of an ellipsoid and, for a skin, its bounds match the skeleton's (within
/// [`SKIN_OFF`]): a skin overlapping the legs' ellipsoids half a metre too low is still off.
fn placement_warning(tri: &TriMesh, body: &Body, skin: bool) -> Option<String> {
    if tri.positions.is_empty() || body.ellipsoids.is_empty() {
        return None;
    }
    let mut gaps: Vec<f32> = tri
        .positions
        .iter()
        .map(|&p| {
            body.ellipsoids
                .iter()
                .map(|e| e.rest.fast_distance(p.into()).max(0.0))
                .fold(f32::INFINITY, f32::min)
        })
        .collect();
    let half = gaps.len() / 2;
    let (_, &mut median, _) = gaps.select_nth_unstable_by(half, f32::total_cmp);
    let bounds = |boxes: &mut dyn Iterator<Item = (Vec3, Vec3)>| {
        boxes.fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), (a, b)| (lo.min(a), hi.max(b)),
        )
    };
    let (lo, hi) = bounds(&mut tri.positions.iter().map(|&p| (p, p)));
    let (blo, bhi) = bounds(&mut body.ellipsoids.iter().map(|e| {
        let c = Vec3::from(e.rest.center);
        let r = Vec3::splat(e.rest.radii.max_element());
        (c - r, c + r)
    }));
    let size = hi - lo;
    let body_size = bhi - blo;
    let height = body_size.max_element().max(1e-6);
    let shift = (blo + bhi) * 0.5 - (lo + hi) * 0.5;
    let skin_off = skin
        && (shift.length() > SKIN_OFF * height
            || (size.max_element() / height - 1.0).abs() > SKIN_OFF);
    if median <= AWAY_M && !skin_off {
        return None;
    }
    let mut hints = Vec::new();
    // Another unit shows as a size off by a unit's factor; another up axis as the mesh
    // tallest along Z where the skeleton is tallest along Y.
    let ratio = size.max_element() / height;
    for (name, factor) in [
        ("Centimetres", 100.0f32),
        ("Millimetres", 1000.0),
        ("Inches", 39.37),
        ("Feet", 3.281),
    ] {
        if (ratio / factor - 1.0).abs() < 0.25 {
            hints.push(format!(
                "it is about {factor} times the skeleton's size: `units: {name}`"
            ));
        }
    }
    if size.z > 1.5 * size.y && body_size.y > 1.5 * body_size.z {
        hints.push("it is tallest along Z, the skeleton along Y: `up: Z`".to_string());
    }
    if hints.is_empty() {
        hints.push(format!(
            "its bounds' centre is ({:.2}, {:.2}, {:.2}) m from the skeleton's: `translation: ({:.3}, {:.3}, {:.3})`",
            -shift.x, -shift.y, -shift.z, shift.x, shift.y, shift.z
        ));
    }
    let how = if median > AWAY_M {
        format!("half its vertices are more than {median:.2} m from every ellipsoid")
    } else {
        format!(
            "it is {:.2} m tall and its centre {:.2} m from the skeleton's, which is {height:.2} m tall",
            size.max_element(),
            shift.length()
        )
    };
    Some(format!(
        "lies away from its skeleton: {how} (expected the mesh on the skeleton, in its rest pose, in metres, Y up); {}; set them in the mesh's `transform`",
        hints.join("; ")
    ))
}
