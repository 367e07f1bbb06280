//! `drape fit`'s files: a body mesh and an optional joint file in; the fitted skeleton and
//! ellipsoids, a skin behaviour map and a scene that plays them out.

use std::path::{Path, PathBuf};

use glam::{Quat, Vec3};

use super::format::{
    BehaviourMapFile, EllipsoidDesc, JointDesc, MeshKind, MeshTransform, MotionDesc, SceneFile,
    SkeletonFile,
};
use super::{AssetSource, LoadError};
use crate::rig::fit::{self, BodyFit, Joints, JOINTS};
use crate::rig::retarget::{humanoid_role_of_name, humanoid_roles};
use crate::rig::NO_PARENT;
use crate::sim::Behaviour;

/// The most entries a joint-centre file may hold.
pub const MAX_JOINT_ENTRIES: usize = 1024;

/// The fewest humanoid joints a glTF skeleton must give.
const MIN_GLTF_JOINTS: usize = 3;

/// Joints given by a file: (index into [`JOINTS`], position in metres).
pub type GivenJoints = Vec<(usize, Vec3)>;

/// What `drape fit` was given.
#[derive(Clone, Debug)]
pub struct FitRequest<'a> {
    /// The body mesh (OBJ).
    pub body: &'a Path,
    /// Joint positions: a joint-centre JSON file or a BVH whose rest pose is the body's.
    pub skeleton: Option<&'a Path>,
    /// How the body file's coordinates become metres, Y up (its translation is replaced:
    /// the fit stands the body on the floor at the origin).
    pub transform: MeshTransform,
}

/// A fitted body and how it was placed.
#[derive(Clone, Debug)]
pub struct FitOutcome {
    /// The fit, in scene space.
    pub fit: BodyFit,
    /// The transform that brings the body file into scene space: the request's, with the
    /// translation that stands it on the floor, centred on the origin.
    pub transform: MeshTransform,
    /// Where the joints came from, when a file gave them.
    pub skeleton_note: Option<String>,
    /// Things the user should know (ignored joint names).
    pub warnings: Vec<LoadError>,
    /// For a glTF body: its mesh as a scene reads it (split vertices welded), in the
    /// file's coordinates.
    pub converted: Option<crate::geometry::TriMesh>,
    /// For a glTF body: how many animations the file has (a scene can play them).
    pub animations: usize,
}

/// Reads the body (and the joint file) and fits the skeleton and its ellipsoids.
pub fn fit_body_file(src: &dyn AssetSource, req: &FitRequest) -> Result<FitOutcome, LoadError> {
    fit_with(src, req, None)
}

/// Fits again with every joint where the user put it (scene space, [`JOINTS`] order), as
/// the viewer's joint editor does: the body is read and placed as `req` says (its skeleton
/// file is not read), and the ellipsoids and the skin's map are fitted anew.
pub fn refit_body_file(
    src: &dyn AssetSource,
    req: &FitRequest,
    joints: &[Vec3; JOINTS.len()],
) -> Result<FitOutcome, LoadError> {
    fit_with(src, req, Some(joints))
}

fn fit_with(
    src: &dyn AssetSource,
    req: &FitRequest,
    by_hand: Option<&[Vec3; JOINTS.len()]>,
) -> Result<FitOutcome, LoadError> {
    let ext = extension(req.body);
    let mut warnings = Vec::new();
    let mut from_file: GivenJoints = Vec::new();
    let mut converted = None;
    let mut animations = 0;
    let mut note = None;
    let mut tri = match ext.as_str() {
        "obj" => super::obj::parse_obj(req.body, &src.read(req.body)?)?,
        "gltf" | "glb" => {
            let bytes = src.read_bytes(req.body)?;
            let g = super::gltf_motion::load_gltf_body(src, req.body, &bytes)?;
            warnings.extend(g.warnings);
            // The skin's joints by role, as motion import finds them.
            let roles = humanoid_roles(&g.joint_names, &g.joint_parents);
            for (r, p) in roles.iter().zip(&g.joint_positions) {
                if let Some(j) = r.and_then(fit::joint_index) {
                    from_file.push((j, *p));
                }
            }
            if !from_file.is_empty() {
                note = Some(format!(
                    "{} of {} joints from the skin of {}",
                    from_file.len(),
                    JOINTS.len(),
                    req.body.display()
                ));
            }
            animations = g.animations;
            converted = Some(g.mesh.clone());
            g.mesh
        }
        _ => {
            return Err(LoadError::file(
                req.body,
                format!("`.{ext}` bodies are not read: expected an OBJ (.obj) or glTF (.gltf, .glb) body mesh"),
            ))
        }
    };
    let mut transform = MeshTransform {
        translation: Vec3::ZERO,
        ..req.transform.clone()
    };
    super::place_mesh(&mut tri, &transform).map_err(|m| LoadError::file(req.body, m))?;
    // Stand it on the floor, centred on the origin, where the camera and the ground are.
    let (lo, hi) = tri.positions.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let shift = if tri.positions.is_empty() {
        Vec3::ZERO
    } else {
        Vec3::new(-0.5 * (lo.x + hi.x), -lo.y, -0.5 * (lo.z + hi.z))
    };
    for p in &mut tri.positions {
        *p += shift;
    }
    transform.translation = shift;

    let m = transform.matrix();
    let mut given: GivenJoints = from_file
        .iter()
        .map(|&(j, p)| (j, m.transform_point3(p)))
        .collect();
    let skeleton = match by_hand {
        Some(joints) => {
            given = joints.iter().copied().enumerate().collect();
            note = Some(format!("{0} of {0} joints placed by hand", JOINTS.len()));
            None
        }
        None => req.skeleton,
    };
    if let Some(path) = skeleton {
        let ext = extension(path);
        if ext == "gltf" || ext == "glb" {
            let bytes = src.read_bytes(path)?;
            let sk = super::gltf_motion::load_gltf_skeleton(path, &bytes)?;
            let roles = humanoid_roles(&sk.names, &sk.parents);
            let m = transform.matrix();
            given = roles
                .iter()
                .zip(&sk.positions)
                .filter_map(|(r, p)| Some((r.and_then(fit::joint_index)?, m.transform_point3(*p))))
                .collect();
            // A lone root is always taken for the hips: a skeleton must name a few more.
            if given.len() < MIN_GLTF_JOINTS {
                return Err(LoadError::file(
                    path,
                    format!(
                        "{} of its {} joints are named as humanoid joints: expected a humanoid skeleton with at least {MIN_GLTF_JOINTS} (Hips, Spine, Head, LeftArm, LeftUpLeg and the like)",
                        given.len(),
                        sk.names.len()
                    ),
                ));
            }
            note = Some(format!(
                "{} of {} joints from {}",
                given.len(),
                JOINTS.len(),
                path.display()
            ));
        }
    }
    if let Some(path) = skeleton.filter(|p| !matches!(extension(p).as_str(), "gltf" | "glb")) {
        let text = src.read(path)?;
        match extension(path).as_str() {
            "json" => {
                let (joints, w) = parse_joint_centres(path, &text)?;
                warnings.extend(w);
                let m = transform.matrix();
                given = joints
                    .iter()
                    .map(|&(j, p)| (j, m.transform_point3(p)))
                    .collect();
                note = Some(format!(
                    "{} of {} joints from {}",
                    given.len(),
                    JOINTS.len(),
                    path.display()
                ));
            }
            "bvh" => {
                let (g, n) = bvh_rest_joints(path, &text, &tri.positions, &tri.triangles)?;
                given = g;
                note = Some(n);
            }
            other => {
                return Err(LoadError::file(
                    path,
                    format!("`.{other}` skeletons are not read: expected a joint-centre file (.json), a BVH (.bvh) or a glTF skeleton (.gltf, .glb)"),
                ))
            }
        }
    }
    let fit = fit::fit_body(&tri.positions, &tri.triangles, &given).map_err(|e| {
        let at = match e {
            fit::FitError::Coincident { .. } => skeleton.unwrap_or(req.body),
            _ => req.body,
        };
        LoadError::file(at, e.to_string())
    })?;
    if let Some(w) = facing_warning(&tri.positions, &fit) {
        warnings.push(LoadError::file(req.body, w));
    }
    Ok(FitOutcome {
        fit,
        transform,
        skeleton_note: note,
        warnings,
        converted,
        animations,
    })
}

/// A warning when the feet point towards -Z: the body faces away from the character's
/// forward, so its left and right would be swapped and every clip would walk backwards.
fn facing_warning(positions: &[Vec3], fit: &fit::BodyFit) -> Option<String> {
    let mut ahead = 0.0f32;
    let mut behind = 0.0f32;
    for side in ["foot_l", "foot_r"] {
        let j = fit::joint_index(side)?;
        let ankle = fit.joints.positions[j];
        for (p, &b) in positions.iter().zip(&fit.segment) {
            if b as usize == j {
                ahead = ahead.max(p.z - ankle.z);
                behind = behind.max(ankle.z - p.z);
            }
        }
    }
    (behind > 1.5 * ahead && behind > 0.05).then(|| {
        format!(
            "the feet reach {behind:.2} m towards -Z and {ahead:.2} m towards +Z: the body seems to face -Z; Drape's characters face +Z (turn it with --yaw 180)"
        )
    })
}

fn extension(p: &Path) -> String {
    p.extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default()
}

/// Reads a joint-centre file: a JSON object of joint name → `[x, y, z]` in the body file's
/// coordinates (or such an object under `"joints"`). Names are the character's (`thigh_l`)
/// or any a rig uses for the same joint (`LeftUpLeg`, `l_knee`, `Hips`); others are ignored
/// with a warning.
pub fn parse_joint_centres(
    path: &Path,
    text: &str,
) -> Result<(GivenJoints, Vec<LoadError>), LoadError> {
    const EXPECTED: &str = "expected a JSON object of joint name → [x, y, z]";
    let value: serde_json::Value =
        serde_json::from_str(text).map_err(|e| json_error(path, &e, EXPECTED))?;
    let map = match &value {
        serde_json::Value::Object(m) => match m.get("joints") {
            Some(serde_json::Value::Object(inner)) => inner,
            _ => m,
        },
        _ => return Err(LoadError::at(path, 1, Some(1), EXPECTED)),
    };
    if map.len() > MAX_JOINT_ENTRIES {
        return Err(LoadError::file(
            path,
            format!("{} joints: expected at most {MAX_JOINT_ENTRIES}", map.len()),
        ));
    }
    let key_at = |name: &str, message: String| -> LoadError {
        let quoted = serde_json::to_string(name).unwrap_or_default();
        LoadError::near(path, text, &quoted, message)
    };
    let mut out: Vec<(usize, Vec3)> = Vec::new();
    let mut names: Vec<(usize, &str)> = Vec::new();
    let mut warnings = Vec::new();
    for (name, v) in map {
        let coords: Option<Vec<f64>> = v
            .as_array()
            .filter(|a| a.len() == 3)
            .and_then(|a| a.iter().map(serde_json::Value::as_f64).collect());
        let bound = crate::range::POSITION.max;
        let p = match coords {
            Some(c) if c.iter().all(|x| x.is_finite() && x.abs() <= bound) => {
                Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32)
            }
            _ => {
                return Err(key_at(
                    name,
                    format!("joint `{name}`: expected [x, y, z], three numbers within ±{bound}"),
                ))
            }
        };
        let role = fit::joint_index(name)
            .or_else(|| humanoid_role_of_name(name).and_then(fit::joint_index));
        let Some(j) = role else {
            warnings.push(key_at(
                name,
                format!(
                    "joint `{name}` is none of the character's joints ({}): ignored",
                    JOINTS.map(|j| j.0).join(", ")
                ),
            ));
            continue;
        };
        if let Some((_, other)) = names.iter().find(|(k, _)| *k == j) {
            return Err(key_at(
                name,
                format!(
                    "`{other}` and `{name}` both stand for the character's `{}`: expected one position per joint",
                    JOINTS[j].0
                ),
            ));
        }
        names.push((j, name));
        out.push((j, p));
    }
    if out.is_empty() {
        return Err(LoadError::near(
            path,
            text,
            "{",
            format!(
                "no joint the character has: expected some of {}",
                JOINTS.map(|j| j.0).join(", ")
            ),
        ));
    }
    Ok((out, warnings))
}

/// The character's joints in a BVH's rest pose, scaled and moved onto the body: onto the
/// joints found on the mesh when it is in a T- or A-pose (the similarity that fits them
/// best), else by the body's height with the feet on the floor.
fn bvh_rest_joints(
    path: &Path,
    text: &str,
    positions: &[Vec3],
    triangles: &[[u32; 3]],
) -> Result<(Vec<(usize, Vec3)>, String), LoadError> {
    let (m, _) = super::bvh::parse_bvh(path, text)?;
    let n = m.joints();
    let mut world = vec![Vec3::ZERO; n];
    let mut rot = vec![Quat::IDENTITY; n];
    for j in 0..n {
        let (pp, pr) = match m.parents[j] {
            NO_PARENT => (Vec3::ZERO, Quat::IDENTITY),
            p => (world[p as usize], rot[p as usize]),
        };
        world[j] = pp + pr * m.offsets[j];
        rot[j] = pr * m.rest_rotations[j];
    }
    let roles = humanoid_roles(&m.names, &m.parents);
    let mut src: Vec<(usize, Vec3)> = roles
        .iter()
        .zip(&world)
        .filter_map(|(r, p)| Some((fit::joint_index((*r)?)?, *p)))
        .collect();
    let find = |src: &[(usize, Vec3)], j: usize| src.iter().find(|s| s.0 == j).map(|s| s.1);
    let (Some(pelvis), Some(head)) = (find(&src, 0), find(&src, 4)) else {
        return Err(LoadError::file(
            path,
            "found no hips and head among its joints: expected a humanoid skeleton",
        ));
    };
    let d = head - pelvis;
    if d.z.abs() > d.y.abs() {
        let up = if d.z > 0.0 { 1.0 } else { -1.0 };
        for s in &mut src {
            s.1 = Vec3::new(s.1.x, s.1.z * up, -s.1.y * up);
        }
    }
    let (floor, h) = positions
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        });
    let h = h - floor;
    let placed = fit::place_joints(positions, triangles);
    let (scale, shift, how) = match &placed {
        Ok(Joints { positions: a, .. }) => {
            let k = src.len() as f32;
            let bm = src.iter().map(|s| s.1).sum::<Vec3>() / k;
            let am = src.iter().map(|s| a[s.0]).sum::<Vec3>() / k;
            let (mut num, mut den) = (0.0f32, 0.0f32);
            for s in &src {
                num += (s.1 - bm).dot(a[s.0] - am);
                den += (s.1 - bm).length_squared();
            }
            let scale = if den > 0.0 { num / den } else { 0.0 };
            (
                scale,
                am - bm * scale,
                "scaled and moved onto the joints found on the mesh",
            )
        }
        Err(_) => {
            let feet = src
                .iter()
                .filter(|s| matches!(JOINTS[s.0].0, "foot_l" | "foot_r"))
                .map(|s| s.1.y)
                .fold(f32::INFINITY, f32::min);
            let head = find(&src, 4).unwrap_or(head);
            let span = head.y - feet;
            let scale = if span.is_finite() && span > 0.0 {
                0.845 * h / span
            } else {
                0.0
            };
            let p = find(&src, 0).unwrap_or(pelvis) * scale;
            (
                scale,
                Vec3::new(-p.x, floor + 0.045 * h - feet * scale, -p.z),
                "scaled to the body's height, feet on the floor (the mesh is not in a T- or A-pose, so no joints were found on it to align to)",
            )
        }
    };
    if !(scale.is_finite() && scale > 0.0) {
        return Err(LoadError::file(
            path,
            "its rest pose cannot be fitted to the body (its joints coincide or face away): expected the body's own skeleton in the body's pose",
        ));
    }
    let given: Vec<(usize, Vec3)> = src.iter().map(|s| (s.0, s.1 * scale + shift)).collect();
    let note = format!(
        "{} of {} joints from the rest pose of {}, {how} (× {scale:.4})",
        given.len(),
        JOINTS.len(),
        path.display()
    );
    Ok((given, note))
}

/// The fitted skeleton and ellipsoids as a skeleton file.
pub fn skeleton_file(fit: &BodyFit) -> SkeletonFile {
    let p = &fit.joints.positions;
    SkeletonFile {
        joints: JOINTS
            .iter()
            .enumerate()
            .map(|(j, (name, parent))| {
                let parent_pos = parent
                    .and_then(fit::joint_index)
                    .map_or(Vec3::ZERO, |k| p[k]);
                JointDesc {
                    name: (*name).to_string(),
                    parent: parent.map(str::to_string),
                    offset: round(p[j] - parent_pos),
                }
            })
            .collect(),
        ellipsoids: fit
            .ellipsoids
            .iter()
            .map(|e| EllipsoidDesc {
                name: e.name.clone(),
                joint: JOINTS[e.joint].0.to_string(),
                center: round(e.ellipsoid.center.into()),
                rotation: e.ellipsoid.rotation.normalize(),
                radii: round(e.ellipsoid.radii.into()),
            })
            .collect(),
    }
}

/// Millimetre-and-a-bit precision keeps the written files readable.
fn round(v: Vec3) -> Vec3 {
    (v * 1e5).round() / 1e5
}

/// The skin's behaviour map from the fit: hands and feet move only with the skeleton (as in
/// the paper), the rest is sticky.
pub fn skin_map(fit: &BodyFit) -> BehaviourMapFile {
    let geometric = ["hand_l", "hand_r", "foot_l", "foot_r"].map(fit::joint_index);
    let map: Vec<Behaviour> = fit
        .segment
        .iter()
        .map(|&b| {
            if geometric.contains(&Some(b as usize)) {
                Behaviour::Geometric
            } else {
                Behaviour::Sticky
            }
        })
        .collect();
    BehaviourMapFile::encode(&map)
}

/// A scene that plays the fitted body as the character's skin, with `clip` (the built-in
/// walk, or the body file's own animations): the built-in default scene with its skin
/// replaced and its garments left out.
pub fn fitted_scene(
    body_ref: &str,
    transform: &MeshTransform,
    name: &str,
    clip: &str,
) -> Result<SceneFile, LoadError> {
    let src = super::builtin();
    let path = Path::new(super::BUILTIN_SCENE);
    let mut scene: SceneFile = super::parse_ron(path, &src.read(path)?)?;
    scene.name = format!("Fitted body: {name}");
    scene.character.skeleton = "skeleton.ron".into();
    scene.character.meshes.retain(|m| m.kind == MeshKind::Skin);
    for m in &mut scene.character.meshes {
        m.obj = body_ref.to_string();
        m.groups.clear();
        m.behaviour_map = Some("skin.map.ron".into());
        m.transform = Some(transform.clone());
        m.params.cloth = Some(SKIN_TISSUE);
    }
    scene.face = None;
    scene.motion = MotionDesc::new(clip);
    Ok(scene)
}

/// The skin of a fitted body, given per area so that a body of any resolution moves alike:
/// the values the shipped mannequin's per-particle skin works out to (its 1,927 particles of
/// 0.05 kg over 0.00093 m² each, springs of 10 N/m at a mean strip-to-length² of 0.33 damped
/// by 0.25 N·s/m, a quarter of critical, a distance force of 30 N/m), so a fitted body behaves
/// as Drape's own.
pub const SKIN_TISSUE: crate::sim::params::ClothMaterial = crate::sim::params::ClothMaterial {
    density: 53.5,
    stretch: 30.6,
    damping_ratio: 0.25,
    stretch_damping: 0.0,
    bend: 6.1,
    distance: 3.21e4,
    distance_damping: 642.0,
    attract: 0.0,
    hold: 0.0,
    wind_drag: 2.14,
};

/// Why the fitted files could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// The output folder already holds them.
    #[error("{0} already exist: expected an empty output folder (or --force to replace them)")]
    Exists(String),
    /// A file could not be written.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// The file or folder.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The built-in files the scene is made from did not load.
    #[error(transparent)]
    Builtin(#[from] LoadError),
    /// A file could not be serialised.
    #[error("cannot write RON: {0}")]
    Ron(String),
}

/// The files `drape fit` writes.
pub const FIT_FILES: [&str; 5] = [
    "skeleton.ron",
    "skin.map.ron",
    "joints.json",
    "walk.ron",
    "scene.ron",
];

/// The files a refit writes: what depends on the joints. The scene and the walk are the
/// user's to edit (garments added, another clip) and stay as they are.
pub const REFIT_FILES: [&str; 3] = ["skeleton.ron", "skin.map.ron", "joints.json"];

/// The fitted joints as a joint-centre file, in the body file's coordinates (what
/// `--skeleton` reads back to the same joints): `{"joints": {name: [x, y, z], …}}`.
pub fn joints_json(outcome: &FitOutcome) -> String {
    let to_file = outcome.transform.matrix().inverse();
    let rows: Vec<String> = JOINTS
        .iter()
        .zip(&outcome.fit.joints.positions)
        .map(|((name, _), p)| {
            let q = to_file.transform_point3(*p);
            format!("    \"{name}\": [{}, {}, {}]", q.x, q.y, q.z)
        })
        .collect();
    format!("{{\n  \"joints\": {{\n{}\n  }}\n}}\n", rows.join(",\n"))
}

/// Writes a refit into the folder of an earlier fit: [`REFIT_FILES`] only. Returns the files
/// written.
pub fn write_refit(dir: &Path, outcome: &FitOutcome) -> Result<Vec<PathBuf>, WriteError> {
    let ron = |r: Result<String, ron::Error>| r.map_err(|e| WriteError::Ron(e.to_string()));
    let texts = [
        ron(super::to_ron(&skeleton_file(&outcome.fit)))?,
        ron(super::to_ron(&skin_map(&outcome.fit)))?,
        joints_json(outcome),
    ];
    let mut written = Vec::new();
    for (name, text) in REFIT_FILES.iter().zip(&texts) {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(|source| WriteError::Write {
            path: path.clone(),
            source,
        })?;
        written.push(path);
    }
    Ok(written)
}

/// Writes a fit into `dir` (created): the skeleton, the skin's map, the joints, the walk and
/// the scene, whose skin is the body file itself (a glTF body brings its skin weights).
/// Files already there are an error unless `force`.
/// Returns the files written; the scene is `dir/scene.ron`.
pub fn write_fitted(
    dir: &Path,
    outcome: &FitOutcome,
    body: &Path,
    force: bool,
) -> Result<Vec<PathBuf>, WriteError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| WriteError::Write { path, source }
    };
    let names: Vec<&str> = FIT_FILES.to_vec();
    prepare_out(dir, &names, force)?;
    let stem = body
        .file_stem()
        .map_or_else(|| "body".into(), |s| s.to_string_lossy().into_owned());
    // Scenes name their meshes relative to themselves.
    let body_ref = relative_ref(dir, body);
    // A glTF body's own animations play on it; otherwise the built-in walk.
    let clip = if outcome.animations > 0 {
        relative_ref(dir, body)
    } else {
        "walk.ron".to_string()
    };
    let ron = |r: Result<String, ron::Error>| r.map_err(|e| WriteError::Ron(e.to_string()));
    let scene = fitted_scene(&body_ref, &outcome.transform, &stem, &clip)?;
    let texts = [
        ron(super::to_ron(&skeleton_file(&outcome.fit)))?,
        ron(super::to_ron(&skin_map(&outcome.fit)))?,
        joints_json(outcome),
        walk_clip()?,
        ron(super::to_ron(&scene))?,
    ];
    let mut written = Vec::new();
    for (name, text) in names.iter().zip(&texts) {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(io(&path))?;
        written.push(path);
    }
    Ok(written)
}

/// Creates the output folder `dir`; unless `force`, refuses when any of `names` is
/// already there (the user's files are not overwritten without being asked).
pub fn prepare_out(dir: &Path, names: &[&str], force: bool) -> Result<(), WriteError> {
    std::fs::create_dir_all(dir).map_err(|source| WriteError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    if !force {
        let taken: Vec<String> = names
            .iter()
            .map(|n| dir.join(n))
            .filter(|p| p.exists())
            .map(|p| p.display().to_string())
            .collect();
        if !taken.is_empty() {
            return Err(WriteError::Exists(taken.join(", ")));
        }
    }
    Ok(())
}

/// A `serde_json` error at its line and column, with what was `expected`.
pub fn json_error(path: &Path, e: &serde_json::Error, expected: &str) -> LoadError {
    let msg = e.to_string();
    let msg = msg.rsplit_once(" at line ").map_or(msg.as_str(), |m| m.0);
    LoadError::at(
        path,
        e.line(),
        Some(e.column()),
        format!("{msg}: {expected}"),
    )
}

/// `to` as a path relative to the folder `from`, for a file that refers to another
/// (forward slashes on every platform); `to` itself when they share no root.
pub fn relative_ref(from: &Path, to: &Path) -> String {
    let canon = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let (from, to) = (canon(from), canon(to));
    let a: Vec<_> = from.components().collect();
    let b: Vec<_> = to.components().collect();
    let common = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if common == 0 {
        return to.display().to_string();
    }
    let mut rel = PathBuf::new();
    for _ in common..a.len() {
        rel.push("..");
    }
    for c in &b[common..] {
        rel.push(c);
    }
    rel.to_string_lossy().replace('\\', "/")
}

/// The built-in walk clip's text, for a fitted scene's folder.
pub fn walk_clip() -> Result<String, LoadError> {
    super::builtin().read(Path::new("assets/motions/walk.ron"))
}

/// The fit as JSON: joints (name → position, metres, scene space), ellipsoids and the report.
pub fn fit_json(o: &FitOutcome) -> serde_json::Value {
    let f = &o.fit;
    let joints: serde_json::Map<String, serde_json::Value> = JOINTS
        .iter()
        .enumerate()
        .map(|(j, (n, _))| {
            let p = f.joints.positions[j];
            ((*n).to_string(), serde_json::json!([p.x, p.y, p.z]))
        })
        .collect();
    let ellipsoids: Vec<serde_json::Value> = f
        .ellipsoids
        .iter()
        .map(|e| {
            let q = e.ellipsoid;
            serde_json::json!({
                "name": e.name,
                "joint": JOINTS[e.joint].0,
                "center": [q.center.x, q.center.y, q.center.z],
                "rotation": [q.rotation.x, q.rotation.y, q.rotation.z, q.rotation.w],
                "radii": [q.radii.x, q.radii.y, q.radii.z],
                "vertices": e.vertices,
                "mean_distance_m": e.mean_m,
                "max_distance_m": e.max_m,
            })
        })
        .collect();
    let placed: Vec<&str> = JOINTS
        .iter()
        .zip(f.placed)
        .filter(|(_, p)| *p)
        .map(|(j, _)| j.0)
        .collect();
    serde_json::json!({
        "joints": joints,
        "ellipsoids": ellipsoids,
        "placed_from_mesh": placed,
        "share_within_1cm": f.within_1cm,
        "vertices_inside": f.inside,
        "vertices": f.segment.len(),
        "translation": [o.transform.translation.x, o.transform.translation.y, o.transform.translation.z],
        "skeleton": o.skeleton_note,
        "warnings": o.warnings.iter().map(|w| w.to_string()).collect::<Vec<_>>(),
    })
}
