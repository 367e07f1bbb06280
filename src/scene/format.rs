//! The RON file formats: scenes, skeletons with ellipsoids, motion clips and behaviour maps.

use glam::{Quat, Vec3};
use serde::{Deserialize, Serialize};

use crate::sim::{Behaviour, Forces, MeshParams, SolverParams};

/// A scene: the character, its motion, forces, solver, camera, lights and render settings.
/// Paths are relative to the scene file.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    /// Human-readable name.
    pub name: String,
    /// The character.
    pub character: CharacterDesc,
    /// The motion it plays.
    pub motion: MotionDesc,
    /// Gravity and wind.
    #[serde(default)]
    pub forces: Forces,
    /// Solver settings.
    #[serde(default)]
    pub solver: SolverParams,
    /// Camera.
    #[serde(default)]
    pub camera: CameraDesc,
    /// Directional lights (at most 4 are used).
    #[serde(default = "default_lights")]
    pub lights: Vec<LightDesc>,
    /// Render settings.
    #[serde(default)]
    pub render: RenderDesc,
    /// A talking face on the character's head.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub face: Option<FaceDesc>,
    /// A crowd: copies of the character, each with its own place, heading and start in the
    /// clip; empty for the one character at the origin. Members that start at the same
    /// clip time share one simulation and are drawn as instances of it.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub crowd: Vec<CrowdMember>,
}

/// One member of a crowd.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CrowdMember {
    /// Where it stands, metres (the character's origin is put here).
    #[serde(deserialize_with = "crate::range::de::position")]
    pub position: Vec3,
    /// Its heading: a turn about +y, degrees (0 faces as the character was made).
    #[serde(default, deserialize_with = "crate::range::de::angle")]
    pub heading: f32,
    /// Where in the clip it starts, clip seconds.
    #[serde(default, deserialize_with = "crate::range::de::clip_seconds")]
    pub time_offset: f32,
    /// Its own motion (a clip and how it is fitted, as the scene's `motion`); absent, the
    /// scene's. Members with the same motion and start share a simulation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motion: Option<MotionDesc>,
}

/// The face and what drives it. At most one of `track`, `fap` and `speech` is given; with
/// none the face holds its neutral expression.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaceDesc {
    /// Face description ([`crate::scene::face::FaceFile`]).
    pub file: String,
    /// Joint that carries the face.
    pub joint: String,
    /// Where the face's origin (the skull's centre) sits in the skeleton's rest pose, metres.
    #[serde(deserialize_with = "crate::range::de::position")]
    pub offset: Vec3,
    /// A face track: Drape's feature-point CSV, an OpenFace or MediaPipe CSV, an iBUG
    /// `.pts`, or a folder of `.pts` files, one a frame (see the README).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub track: Option<String>,
    /// Frames a second of a `track` folder of `.pts` frames (a file gives its own times).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::range::de::opt_key_rate"
    )]
    pub track_fps: Option<f32>,
    /// An MPEG-4 FAP file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fap: Option<String>,
    /// A sentence to speak (a generated track).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub speech: Option<String>,
    /// The speech's sound (WAV), its first sample at the track's first frame: played in
    /// step with the face by the viewer, written beside `drape render`'s frames.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub audio: Option<String>,
    /// A photograph of the speaker (PNG) to use as the face texture instead of the face's
    /// own, mapped by the mask's UVs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub photo: Option<String>,
    /// Whether it is drawn.
    #[serde(default = "yes")]
    pub visible: bool,
    /// (mesh, OBJ group) pairs the face covers and replaces: not drawn while the face is.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub replaces: Vec<(String, String)>,
    /// A speaker's head scan to fit the face to when the scene loads, as `drape fit-face`
    /// does (the face then keeps the speaker's shape and the track gives its motion).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scan: Option<ScanDesc>,
}

/// A head scan and its 68 landmarks (see `drape fit-face`), relative to the scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScanDesc {
    /// The scan (OBJ).
    pub obj: String,
    /// Its landmarks: iBUG `.pts` (3D), menpo `.ljson` or a JSON list of 68 `[x, y, z]`.
    pub landmarks: String,
}

/// Skeleton, ellipsoids, skin and garments.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CharacterDesc {
    /// Skeleton and ellipsoid file ([`SkeletonFile`]).
    pub skeleton: String,
    /// Skin and garments, innermost first.
    pub meshes: Vec<MeshDesc>,
}

/// What a mesh is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum MeshKind {
    /// The character's skin.
    Skin,
    /// A garment.
    Garment,
}

/// One skin or garment mesh.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshDesc {
    /// Name, unique in the scene.
    pub name: String,
    /// Skin or garment.
    pub kind: MeshKind,
    /// Mesh file in the skeleton's rest pose, metres: an OBJ, or a glTF file (`.gltf`,
    /// `.glb`) whose triangle meshes are read (a skinned one posed by its skin at rest).
    pub obj: String,
    /// Behaviour of every vertex not overridden below.
    pub behaviour: Behaviour,
    /// A garment's kind, whose starting behaviour map (from where each vertex sits on the
    /// body) replaces `behaviour`; groups, a map file and painting still override it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<crate::sim::GarmentPreset>,
    /// Behaviour per OBJ group (`g name`), overriding `behaviour`.
    #[serde(default)]
    pub groups: Vec<(String, Behaviour)>,
    /// Per-vertex behaviour map file ([`BehaviourMapFile`]), overriding both of the above.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub behaviour_map: Option<String>,
    /// A per-vertex map painted in the viewer and saved inside the scene, overriding all of
    /// the above.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub painted: Option<BehaviourMapFile>,
    /// Joints that may carry this mesh geometrically (empty: all).
    #[serde(default)]
    pub bind_joints: Vec<String>,
    /// Layer order, inside out: every mesh is kept outside the meshes of lower layers by
    /// its `layer_gap`. Without it, skins are layer 0 and garments follow in the order
    /// they are listed (1, 2, …).
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "crate::range::de::layer"
    )]
    pub layer: Option<u32>,
    /// Physical parameters.
    #[serde(default)]
    pub params: MeshParams,
    /// Look.
    #[serde(default)]
    pub material: MaterialDesc,
    /// Whether it is drawn.
    #[serde(default = "yes")]
    pub visible: bool,
    /// Where the file's coordinates sit relative to the skeleton, for a mesh not made in
    /// metres, Y up, in the skeleton's rest pose (none: as the file has them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transform: Option<MeshTransform>,
    /// Where the skinning weights come from (a skinned glTF file's own, by default).
    #[serde(default, skip_serializing_if = "SkinWeights::is_file")]
    pub weights: SkinWeights,
}

/// Where a mesh's skinning weights (which joints carry each vertex in the geometric move)
/// come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum SkinWeights {
    /// A skinned glTF mesh's own weights, its rig's joints matched to the skeleton's by
    /// name or by role (a joint with neither goes to the nearest one above it that has
    /// one); Drape's own for vertices the file does not weight and for OBJ meshes.
    #[default]
    File,
    /// Drape's own for every vertex: the nearest ellipsoids' bones, blended across joints
    /// and smoothed over the surface.
    Derived,
}

impl SkinWeights {
    fn is_file(&self) -> bool {
        *self == SkinWeights::File
    }
}

/// How a mesh file's coordinates become the scene's, applied to every vertex at load in
/// this order: unit, up axis, scale, rotation, translation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeshTransform {
    /// The file's length unit.
    pub units: Units,
    /// The file's up axis: a Z-up file (CAD, 3ds Max, Blender without axis conversion) is
    /// turned a quarter turn about X, so its +Z becomes +Y and its -Y (the front, in
    /// Blender) becomes +Z, the way Drape's characters face.
    pub up: crate::rig::UpAxis,
    /// Uniform scale, after the unit.
    #[serde(deserialize_with = "crate::range::de::mesh_scale")]
    pub scale: f32,
    /// Rotation in degrees about the X, then the Y, then the Z axis (of the scene), after
    /// the up axis.
    #[serde(deserialize_with = "crate::range::de::angles_deg")]
    pub rotation_deg: Vec3,
    /// Translation in metres, last.
    #[serde(deserialize_with = "crate::range::de::position")]
    pub translation: Vec3,
}

impl Default for MeshTransform {
    fn default() -> Self {
        Self {
            units: Units::Metres,
            up: crate::rig::UpAxis::Y,
            scale: 1.0,
            rotation_deg: Vec3::ZERO,
            translation: Vec3::ZERO,
        }
    }
}

impl MeshTransform {
    /// The whole transform as one affine map.
    pub fn matrix(&self) -> glam::Affine3A {
        let up = match self.up {
            crate::rig::UpAxis::Y => glam::Quat::IDENTITY,
            crate::rig::UpAxis::Z => glam::Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2),
        };
        let r = self.rotation_deg * (std::f32::consts::PI / 180.0);
        let turn = glam::Quat::from_euler(glam::EulerRot::ZYX, r.z, r.y, r.x);
        glam::Affine3A::from_scale_rotation_translation(
            Vec3::splat(self.units.metres() * self.scale),
            turn * up,
            self.translation,
        )
    }
}

/// Multisampling: 1 (off) or 4.
fn msaa<'de, D: serde::Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
    let v = u32::deserialize(d)?;
    if v == 1 || v == 4 {
        Ok(v)
    } else {
        Err(serde::de::Error::custom(format!(
            "msaa {v} is not supported: expected 1 or 4"
        )))
    }
}

fn yes() -> bool {
    true
}

/// Surface look of a mesh.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MaterialDesc {
    /// Linear RGB base colour, each 0..1.
    #[serde(deserialize_with = "crate::range::de::color")]
    pub color: (f32, f32, f32),
    /// Draw back faces too, lit from the viewer's side (cloth).
    pub double_sided: bool,
    /// 0 = glossy, 1 = matte.
    #[serde(deserialize_with = "crate::range::de::fraction")]
    pub roughness: f32,
}

impl Default for MaterialDesc {
    fn default() -> Self {
        Self {
            color: (0.7, 0.7, 0.7),
            double_sided: false,
            roughness: 0.7,
        }
    }
}

/// Which clip plays, and how an imported one (BVH, glTF) is fitted to the character.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionDesc {
    /// Clip file: a Drape clip ([`ClipFile`], `.ron`), a BVH file (`.bvh`) or the animations
    /// of a glTF 2.0 file (`.gltf`, `.glb`).
    pub clip: String,
    /// Playback speed multiplier (> 0).
    #[serde(default = "one")]
    #[serde(deserialize_with = "crate::range::de::playback_speed")]
    pub speed: f32,
    /// glTF: the animation to play, by name or by index (`"2"`); the first when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub animation: Option<String>,
    /// Source joint → character joint, overriding or completing the automatic map (an empty
    /// name drops the source joint).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub joint_map: std::collections::BTreeMap<String, String>,
    /// The source's unit, when the file's own or the guess from its height is wrong.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<Units>,
    /// The source's up axis, when the guess from its skeleton is wrong.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub up: Option<crate::rig::UpAxis>,
    /// What to keep of the root's motion (travel is scaled by the ratio of leg lengths).
    #[serde(default, skip_serializing_if = "is_default")]
    pub root_motion: crate::rig::retarget::RootMotion,
    /// Heading in degrees: absent turns the clip so it starts facing the character's
    /// forward (towards the default camera); a value keeps the file's heading turned by it.
    #[serde(
        default,
        deserialize_with = "crate::range::de::yaw",
        skip_serializing_if = "Option::is_none"
    )]
    pub yaw_deg: Option<f32>,
    /// Keep the feet planted while the source's feet are in contact with the ground.
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub foot_lock: bool,
    /// Source frame (0-based) whose pose is the source's rest pose, when the file's own rest
    /// pose is not the pose its bones were captured against (a T-pose first frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rest_frame: Option<u32>,
    /// Where the played part starts (seconds or source frames); the start of the file when
    /// absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub start: Option<ClipTime>,
    /// Where the played part ends (exclusive); the end of the file when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub end: Option<ClipTime>,
    /// Whether the clip loops, its root travel carried over from loop to loop; absent: the
    /// clip file's own setting (imported clips loop).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub looping: Option<bool>,
    /// Frames (at 60 Hz) over which a looping clip's end cross-fades into its start; absent:
    /// 6 for imported clips, none for Drape clips (made to loop).
    #[serde(
        default,
        deserialize_with = "crate::range::de::loop_blend",
        skip_serializing_if = "Option::is_none"
    )]
    pub loop_blend: Option<u32>,
}

impl MotionDesc {
    /// A motion that plays `clip` with every option at its default.
    pub fn new(clip: impl Into<String>) -> Self {
        Self {
            clip: clip.into(),
            speed: 1.0,
            animation: None,
            joint_map: Default::default(),
            units: None,
            up: None,
            root_motion: Default::default(),
            yaw_deg: None,
            foot_lock: true,
            rest_frame: None,
            start: None,
            end: None,
            looping: None,
            loop_blend: None,
        }
    }
}

/// A time in a clip.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum ClipTime {
    /// Seconds from the file's start.
    Seconds(#[serde(deserialize_with = "crate::range::de::clip_seconds")] f32),
    /// A frame of the file (0-based, at the file's own rate).
    Frame(u32),
}

/// A file's length unit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Units {
    /// Metres.
    Metres,
    /// Centimetres.
    Centimetres,
    /// Millimetres.
    Millimetres,
    /// Inches.
    Inches,
    /// Feet.
    Feet,
    /// Any other unit, in metres per unit.
    MetresPerUnit(#[serde(deserialize_with = "crate::range::de::metres_per_unit")] f32),
}

impl Units {
    /// Metres per unit.
    pub fn metres(self) -> f32 {
        match self {
            Units::Metres => 1.0,
            Units::Centimetres => 0.01,
            Units::Millimetres => 0.001,
            Units::Inches => 0.0254,
            Units::Feet => 0.3048,
            Units::MetresPerUnit(m) => m,
        }
    }
}

fn is_true(v: &bool) -> bool {
    *v
}

fn is_default<T: Default + PartialEq>(v: &T) -> bool {
    *v == T::default()
}

fn one() -> f32 {
    1.0
}

/// Camera placement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraDesc {
    /// Eye position in metres.
    #[serde(deserialize_with = "crate::range::de::position")]
    pub eye: Vec3,
    /// Look-at point in metres.
    #[serde(deserialize_with = "crate::range::de::position")]
    pub target: Vec3,
    /// Vertical field of view in degrees.
    #[serde(deserialize_with = "crate::range::de::fov")]
    pub fov_deg: f32,
    /// Keep the same offset to the character's root as it moves.
    pub follow: bool,
}

impl Default for CameraDesc {
    fn default() -> Self {
        Self {
            eye: Vec3::new(2.2, 1.5, 3.2),
            target: Vec3::new(0.0, 0.95, 0.0),
            fov_deg: 35.0,
            follow: true,
        }
    }
}

/// A directional light.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightDesc {
    /// Direction from the scene towards the light.
    #[serde(deserialize_with = "crate::range::de::direction")]
    pub direction: Vec3,
    /// Linear RGB colour.
    #[serde(deserialize_with = "crate::range::de::light_color")]
    pub color: (f32, f32, f32),
    /// Intensity multiplier.
    #[serde(deserialize_with = "crate::range::de::light_intensity")]
    pub intensity: f32,
}

/// The key and fill lights a scene gets when it names none.
pub fn default_lights() -> Vec<LightDesc> {
    vec![
        LightDesc {
            direction: Vec3::new(0.5, 1.0, 0.7),
            color: (1.0, 0.96, 0.9),
            intensity: 2.2,
        },
        LightDesc {
            direction: Vec3::new(-0.7, 0.4, -0.5),
            color: (0.6, 0.7, 1.0),
            intensity: 0.6,
        },
    ]
}

/// How ellipsoids are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum EllipsoidView {
    /// Not drawn.
    #[default]
    Hidden,
    /// Three great circles each.
    Wireframe,
    /// See-through shells.
    Transparent,
}

/// Render settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderDesc {
    /// Default image width in pixels.
    #[serde(deserialize_with = "crate::range::de::image_side")]
    pub width: u32,
    /// Default image height in pixels.
    #[serde(deserialize_with = "crate::range::de::image_side")]
    pub height: u32,
    /// Multisample count: 1 or 4.
    #[serde(deserialize_with = "msaa")]
    pub msaa: u32,
    /// Linear RGB background.
    #[serde(deserialize_with = "crate::range::de::color")]
    pub background: (f32, f32, f32),
    /// Draw the ground plane.
    pub ground: bool,
    /// Ellipsoid overlay.
    pub ellipsoids: EllipsoidView,
    /// Draw springs as lines.
    pub springs: bool,
    /// Draw particles as crosses coloured by behaviour.
    pub particles: bool,
}

impl Default for RenderDesc {
    fn default() -> Self {
        Self {
            width: 1280,
            height: 720,
            msaa: 4,
            background: (0.16, 0.18, 0.22),
            ground: true,
            ellipsoids: EllipsoidView::Hidden,
            springs: false,
            particles: false,
        }
    }
}

/// Joints and the ellipsoids they carry, in the rest pose.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkeletonFile {
    /// Joints, parents before children.
    pub joints: Vec<JointDesc>,
    /// Ellipsoids.
    pub ellipsoids: Vec<EllipsoidDesc>,
}

/// One joint.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointDesc {
    /// Unique name.
    pub name: String,
    /// Parent joint name; `None` for the root.
    pub parent: Option<String>,
    /// Rest translation from the parent, metres.
    #[serde(deserialize_with = "crate::range::de::joint_offset")]
    pub offset: Vec3,
}

/// One ellipsoid, placed in world rest space and carried by a joint.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EllipsoidDesc {
    /// Unique name.
    pub name: String,
    /// Carrying joint.
    pub joint: String,
    /// Centre in rest space, metres.
    #[serde(deserialize_with = "crate::range::de::position")]
    pub center: Vec3,
    /// Orientation as a quaternion (x, y, z, w).
    #[serde(default = "identity")]
    #[serde(deserialize_with = "crate::range::de::rotation")]
    pub rotation: Quat,
    /// Semi-axes along the rotated x, y, z, metres (> 0).
    #[serde(deserialize_with = "crate::range::de::radii")]
    pub radii: Vec3,
}

fn identity() -> Quat {
    Quat::IDENTITY
}

/// A keyframed clip.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClipFile {
    /// Keys per second (> 0).
    #[serde(deserialize_with = "crate::range::de::key_rate")]
    pub fps: f32,
    /// Whether the clip loops.
    pub looping: bool,
    /// Joint names, in the order of each key's rotations.
    pub joints: Vec<String>,
    /// Root translation per key, metres, added to the root's rest offset.
    #[serde(deserialize_with = "crate::range::de::root_translations")]
    pub root_translation: Vec<Vec3>,
    /// Per key, one local rotation (x, y, z, w) per joint.
    #[serde(deserialize_with = "crate::range::de::key_rotations")]
    pub rotations: Vec<Vec<Quat>>,
}

/// A per-vertex behaviour map, run-length encoded in vertex order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BehaviourMapFile {
    /// Vertex count of the mesh it belongs to.
    #[serde(deserialize_with = "crate::range::de::vertex_count")]
    pub vertices: usize,
    /// (behaviour, how many consecutive vertices) pairs.
    pub runs: Vec<(Behaviour, usize)>,
}

impl BehaviourMapFile {
    /// Run-length encodes a per-vertex map.
    pub fn encode(map: &[Behaviour]) -> Self {
        let mut runs: Vec<(Behaviour, usize)> = Vec::new();
        for &b in map {
            match runs.last_mut() {
                Some((last, n)) if *last == b => *n += 1,
                _ => runs.push((b, 1)),
            }
        }
        Self {
            vertices: map.len(),
            runs,
        }
    }

    /// Expands to one behaviour per vertex. The runs must add up to exactly `vertices`
    /// (itself bounded when the file is read); they are summed with overflow checks before
    /// anything is allocated, so a hostile run length costs nothing.
    pub fn decode(&self) -> Result<Vec<Behaviour>, String> {
        let mut total: usize = 0;
        for (k, &(_, n)) in self.runs.iter().enumerate() {
            total = match total.checked_add(n) {
                Some(t) if t <= self.vertices => t,
                _ => {
                    return Err(format!(
                        "run {} ({n} vertices) takes the runs past the map's {} vertices: expected runs adding up to `vertices`",
                        k + 1,
                        self.vertices
                    ))
                }
            };
        }
        if total != self.vertices {
            return Err(format!(
                "runs add up to {total} vertices but the map has {}: expected runs adding up to `vertices`",
                self.vertices
            ));
        }
        let mut out = Vec::with_capacity(total);
        for &(b, n) in &self.runs {
            out.extend(std::iter::repeat_n(b, n));
        }
        Ok(out)
    }
}
