//! Retargeting: a [`SourceMotion`] from a capture file onto the character's skeleton.
//!
//! Joints are matched by role (pelvis, spine, chest, neck, head, and per side the upper arm,
//! forearm, hand, thigh, calf and foot), found from the names of the common conventions and
//! from the hierarchy. Each driven joint takes the world-space rotation its source joint
//! makes away from the source's rest pose, after a per-joint rest alignment that turns the
//! character's bind-pose bone onto the source's rest-pose bone, so a T-pose capture plays
//! on an A-pose character. Root travel is scaled by the ratio of leg lengths, the clip is
//! turned to face the character's forward, and feet the source plants stay where they
//! landed (two-bone IK on the leg).

use glam::{Quat, Vec3, Vec3A};

use super::motion::{SourceMotion, UpAxis};
use super::{Body, Clip, NO_PARENT};

/// The farthest a retargeted root may go from its start, metres (as far as a clip file's
/// root translation may say).
pub const MAX_ROOT_M: f32 = 1e4;

/// Key rate of retargeted clips: the simulation's fixed step.
pub const CLIP_FPS: f64 = 60.0;

/// What to keep of the root's motion.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum RootMotion {
    /// Travel and height, scaled by the ratio of leg lengths.
    #[default]
    Full,
    /// Travel over the ground only; the pelvis keeps its standing height.
    Horizontal,
    /// No travel: the root stays over its start; its height still follows the source (a
    /// squat still goes down).
    InPlace,
}

/// How to retarget.
#[derive(Clone, Debug)]
pub struct RetargetOptions {
    /// Source joint → character joint, overriding or completing the automatic map. An
    /// empty target drops the source joint.
    pub joint_map: Vec<(String, String)>,
    /// Metres per source unit, when the file's own (or the guess) is wrong. Only reported:
    /// travel is scaled by leg lengths whatever the unit.
    pub metres_per_unit: Option<f32>,
    /// The source's up axis, when the guess from the skeleton is wrong.
    pub up: Option<UpAxis>,
    /// What to keep of the root's motion.
    pub root_motion: RootMotion,
    /// Heading: `None` turns the clip so its first frame faces the character's forward
    /// (+Z, towards the default camera); `Some(deg)` keeps the file's heading turned by
    /// `deg` degrees about the up axis.
    pub yaw_deg: Option<f32>,
    /// Keep feet planted while the source's foot is in contact with the ground.
    pub foot_lock: bool,
    /// Source frame whose pose is the source's rest pose (`None`: the file's own rest pose,
    /// the BVH zero pose or the glTF node transforms).
    pub rest_frame: Option<usize>,
    /// Source frames to play, `start..end` (clamped to the motion).
    pub frames: Option<(usize, usize)>,
    /// Whether the clip loops.
    pub looping: bool,
    /// Frames (at 60 Hz) the end of a looping clip cross-fades into its start.
    pub loop_blend: usize,
}

impl Default for RetargetOptions {
    fn default() -> Self {
        Self {
            joint_map: Vec::new(),
            metres_per_unit: None,
            up: None,
            root_motion: RootMotion::Full,
            yaw_deg: None,
            foot_lock: true,
            rest_frame: None,
            frames: None,
            looping: true,
            loop_blend: 6,
        }
    }
}

/// Why a motion cannot be retargeted.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum RetargetError {
    /// The motion's arrays disagree (an importer bug, or a hand-built motion).
    #[error("the motion's joint and frame arrays disagree")]
    Inconsistent,
    /// No frames in the chosen range.
    #[error("no frames to play between source frames {0} and {1}")]
    NoFrames(usize, usize),
    /// The rest frame is past the motion's end.
    #[error("rest frame {0} is past the motion's last frame ({1})")]
    RestFrame(usize, usize),
    /// A joint map entry names a source joint the file does not have.
    #[error(
        "joint map names source joint `{0}`, which the motion does not have: expected one of {1}"
    )]
    UnknownSource(String, String),
    /// A joint map entry names a character joint the skeleton does not have.
    #[error("joint map names character joint `{0}`, which the skeleton does not have: expected one of {1}")]
    UnknownTarget(String, String),
    /// Nothing could be matched to the character's pelvis (or root).
    #[error("no source joint could be matched to the character's root `{0}`: add it to joint_map (source joints: {1})")]
    NoRoot(String, String),
    /// The root goes farther than a scene allows.
    #[error("the root goes {0:.3e} m from where it starts (source frame {1}): expected at most {2} m, as a clip file allows; check the file's units")]
    TooFar(f32, usize, f32),
    /// Too many frames after resampling.
    #[error("{0} frames at 60 Hz of a {1}-joint skeleton is more than the {2} rotations a clip may hold")]
    TooLong(usize, usize, usize),
}

/// One joint pair of the map.
#[derive(Clone, Debug, PartialEq)]
pub struct MappedJoint {
    /// Source joint name.
    pub source: String,
    /// Character joint name.
    pub target: String,
    /// Whether it came from the scene's `joint_map`.
    pub from_map: bool,
}

/// The retargeted clip and what was done to make it.
#[derive(Clone, Debug)]
pub struct Retargeted {
    /// The clip, at 60 keys a second, one rotation per character joint.
    pub clip: Clip,
    /// Source → character joints, in character joint order.
    pub mapped: Vec<MappedJoint>,
    /// Source joints that drive nothing (their rotation still reaches the joints below).
    pub dropped: Vec<String>,
    /// Character joints no source joint drives (they keep their rest pose).
    pub undriven: Vec<String>,
    /// Metres per source unit used in the report.
    pub metres_per_unit: f32,
    /// How the unit was found: "file", "scene", or a guess from the skeleton's height.
    pub unit_source: &'static str,
    /// The source's up axis.
    pub up: UpAxis,
    /// Whether the up axis was guessed.
    pub up_guessed: bool,
    /// Character leg length over source leg length (source units): the root travel's scale.
    pub leg_scale: f32,
    /// Turn about the up axis applied to the source, degrees.
    pub yaw_deg: f32,
    /// Source frames played and the source's frame rate.
    pub source_frames: (usize, usize),
    /// Source frame rate.
    pub source_fps: f64,
    /// Per foot (left, right), the 60 Hz frames it was held planted.
    pub planted_frames: [usize; 2],
}

// ---------------------------------------------------------------------------------------
// Roles

/// A joint's role in a humanoid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Role {
    Pelvis,
    Spine,
    Chest,
    Neck,
    Head,
    UpperArm(Side),
    ForeArm(Side),
    Hand(Side),
    Thigh(Side),
    Calf(Side),
    Foot(Side),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Side {
    L,
    R,
}

const SIDES: [Side; 2] = [Side::L, Side::R];

/// Splits a joint name into lower-case words: at separators, at lower→upper case changes,
/// before the last capital of a run of capitals followed by a lower-case letter (`LHip` →
/// `l`, `hip`), and between letters and digits.
fn words(name: &str) -> Vec<String> {
    // A namespace (`mixamorig:`, `Character1:`) is not part of the joint's name.
    let name = name.rsplit(':').next().unwrap_or(name);
    let chars: Vec<char> = name.chars().collect();
    let mut out = Vec::new();
    let mut cur = String::new();
    for (i, &c) in chars.iter().enumerate() {
        if !c.is_alphanumeric() {
            if !cur.is_empty() {
                out.push(std::mem::take(&mut cur));
            }
            continue;
        }
        // The previous character as written (`cur` holds it lower-cased).
        let prev = (!cur.is_empty()).then(|| chars[i - 1]);
        if let Some(p) = prev {
            let next_lower = chars.get(i + 1).is_some_and(|n| n.is_lowercase());
            let split = (p.is_lowercase() && c.is_uppercase())
                || (p.is_uppercase() && c.is_uppercase() && next_lower)
                || (p.is_ascii_digit() != c.is_ascii_digit());
            if split {
                out.push(std::mem::take(&mut cur));
            }
        }
        cur.extend(c.to_lowercase());
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

/// A name's side and its core: the words that are not a side, a number or a rig prefix,
/// joined (`mixamorig:LeftUpLeg` → (L, "upleg"), `Bip01 L Thigh` → (L, "thigh"),
/// `DEF-upper_arm.L.001` → (L, "upperarm"), `left_hip` → (L, "hip")).
fn side_and_core(name: &str) -> (Option<Side>, String) {
    const PREFIXES: &[&str] = &[
        "mixamorig",
        "bip",
        "def",
        "org",
        "mch",
        "jnt",
        "cc",
        "base",
        "b",
        "j",
        "bn",
        "sk",
    ];
    let w = words(name);
    let mut side = None;
    let mut core = String::new();
    for (i, word) in w.iter().enumerate() {
        match word.as_str() {
            "left" | "l" | "lft" => side = Some(Side::L),
            "right" | "r" | "rt" | "rgt" => side = Some(Side::R),
            _ if word.chars().all(|c| c.is_ascii_digit()) => {}
            // Rig prefixes only count before the name proper.
            p if core.is_empty() && i + 1 < w.len() && PREFIXES.contains(&p) => {}
            _ => core.push_str(word),
        }
    }
    (side, core)
}

/// The limb roles a name can have by its core alone.
fn limb_role(core: &str) -> Option<fn(Side) -> Role> {
    Some(match core {
        "upperarm" | "uparm" | "arm" | "shoulder" | "shldr" | "humerus" => Role::UpperArm,
        "forearm" | "lowerarm" | "elbow" | "lowarm" | "radius" => Role::ForeArm,
        "hand" | "wrist" => Role::Hand,
        "thigh" | "upleg" | "upperleg" | "hip" | "femur" | "uleg" => Role::Thigh,
        "calf" | "leg" | "lowerleg" | "shin" | "knee" | "lowleg" | "tibia" | "lleg" => Role::Calf,
        "foot" | "ankle" => Role::Foot,
        _ => return None,
    })
}

/// A skeleton's joints, as the role finder sees them.
struct Tree<'a> {
    names: &'a [String],
    parents: &'a [u32],
}

impl Tree<'_> {
    fn parent(&self, j: usize) -> Option<usize> {
        let p = *self.parents.get(j)?;
        (p != NO_PARENT).then_some(p as usize)
    }

    fn depth(&self, mut j: usize) -> usize {
        let mut d = 0;
        while let Some(p) = self.parent(j) {
            d += 1;
            j = p;
            if d > self.names.len() {
                break;
            }
        }
        d
    }

    fn is_ancestor(&self, a: usize, mut j: usize) -> bool {
        let mut guard = 0;
        while let Some(p) = self.parent(j) {
            if p == a {
                return true;
            }
            j = p;
            guard += 1;
            if guard > self.names.len() {
                break;
            }
        }
        false
    }

    /// Ancestors of `j`, nearest first.
    fn ancestors(&self, j: usize) -> Vec<usize> {
        let mut out = Vec::new();
        let mut j = j;
        while let Some(p) = self.parent(j) {
            out.push(p);
            j = p;
            if out.len() > self.names.len() {
                break;
            }
        }
        out
    }

    /// The roles of a humanoid skeleton: `roles[j]` for each joint that has one.
    fn roles(&self) -> Vec<Option<Role>> {
        let n = self.names.len();
        let parsed: Vec<(Option<Side>, String)> =
            self.names.iter().map(|s| side_and_core(s)).collect();
        let mut roles = vec![None; n];
        let shallowest = |pred: &dyn Fn(usize) -> bool| -> Option<usize> {
            (0..n)
                .filter(|&j| pred(j))
                .min_by_key(|&j| (self.depth(j), j))
        };
        // Limbs from the extremity inwards: the hand or foot nearest the root (an SMPL
        // `left_wrist` above `left_hand`, an `ankle` above a `foot` that is the toes), then
        // the nearest ancestor of it with the next role's name.
        for side in SIDES {
            let sided = |j: usize, f: fn(Side) -> Role, extra: &[&str]| {
                parsed[j].0 == Some(side)
                    && (limb_role(&parsed[j].1).is_some_and(|r| r(side) == f(side))
                        || extra.contains(&parsed[j].1.as_str()))
            };
            let chain = |end: Option<usize>, roles_up: &[fn(Side) -> Role]| -> Vec<usize> {
                let mut out = Vec::new();
                let Some(mut at) = end else {
                    return out;
                };
                out.push(at);
                for &r in roles_up {
                    let Some(a) = self.ancestors(at).into_iter().find(|&a| {
                        parsed[a].0 == Some(side)
                            && limb_role(&parsed[a].1).is_some_and(|f| f(side) == r(side))
                    }) else {
                        break;
                    };
                    out.push(a);
                    at = a;
                }
                out
            };
            let hand = shallowest(&|j| sided(j, Role::Hand, &[]));
            let arm = chain(hand, &[Role::ForeArm, Role::UpperArm]);
            for (&j, r) in arm.iter().zip([Role::Hand, Role::ForeArm, Role::UpperArm]) {
                roles[j] = Some(r(side));
            }
            // SMPL's `left_ankle` is the foot and its `left_foot` the toes: an ankle wins.
            let ankle = shallowest(&|j| parsed[j].0 == Some(side) && parsed[j].1 == "ankle");
            let foot = ankle.or_else(|| shallowest(&|j| sided(j, Role::Foot, &[])));
            let leg = chain(foot, &[Role::Calf, Role::Thigh]);
            for (&j, r) in leg.iter().zip([Role::Foot, Role::Calf, Role::Thigh]) {
                roles[j] = Some(r(side));
            }
        }
        let find = |roles: &[Option<Role>], r: Role| roles.iter().position(|x| *x == Some(r));
        // The pelvis: an unsided hips/pelvis joint, else the joint both thighs hang from.
        let pelvis = shallowest(&|j| {
            parsed[j].0.is_none() && matches!(parsed[j].1.as_str(), "hips" | "hip" | "pelvis")
        })
        .or_else(|| {
            let (l, r) = (
                find(&roles, Role::Thigh(Side::L))?,
                find(&roles, Role::Thigh(Side::R))?,
            );
            self.ancestors(l)
                .into_iter()
                .find(|&a| self.is_ancestor(a, r))
        })
        .or_else(|| (0..n).find(|&j| self.parent(j).is_none()));
        let Some(pelvis) = pelvis else {
            return roles;
        };
        roles[pelvis] = Some(Role::Pelvis);
        // Head and neck by name, below the pelvis.
        let below = |j: usize| self.is_ancestor(pelvis, j);
        let head = shallowest(&|j| below(j) && parsed[j].0.is_none() && parsed[j].1 == "head");
        if let Some(h) = head {
            roles[h] = Some(Role::Head);
        }
        let neck = shallowest(&|j| {
            below(j)
                && parsed[j].0.is_none()
                && parsed[j].1.starts_with("neck")
                && head.is_none_or(|h| self.is_ancestor(j, h))
        });
        if let Some(k) = neck {
            roles[k] = Some(Role::Neck);
        }
        // The chest is where the arms branch off the spine; the spine is the joint halfway
        // up the chain from the pelvis to it.
        let top = neck.or(head);
        let arms: Vec<usize> = SIDES
            .iter()
            .filter_map(|&s| find(&roles, Role::UpperArm(s)))
            .collect();
        let mut chain: Vec<usize> = match top {
            Some(t) => self
                .ancestors(t)
                .into_iter()
                .take_while(|&a| a != pelvis)
                .collect(),
            None => Vec::new(),
        };
        chain.reverse(); // pelvis side first
        let chest = chain
            .iter()
            .rev()
            .copied()
            .find(|&c| !arms.is_empty() && arms.iter().all(|&a| self.is_ancestor(c, a)))
            .or_else(|| chain.last().copied());
        if let Some(c) = chest {
            let upto: Vec<usize> = chain.iter().copied().take_while(|&j| j != c).collect();
            if !upto.is_empty() {
                roles[upto[(upto.len() - 1) / 2]] = Some(Role::Spine);
                roles[c] = Some(Role::Chest);
            } else {
                // One joint between the pelvis and the neck: it is the spine and the chest.
                roles[c] = Some(Role::Chest);
            }
        }
        roles
    }
}

impl Role {
    /// The shipped character's name for the joint with this role.
    fn character_name(self) -> &'static str {
        let sided = |s: Side, l: &'static str, r: &'static str| if s == Side::L { l } else { r };
        match self {
            Role::Pelvis => "pelvis",
            Role::Spine => "spine",
            Role::Chest => "chest",
            Role::Neck => "neck",
            Role::Head => "head",
            Role::UpperArm(s) => sided(s, "upperarm_l", "upperarm_r"),
            Role::ForeArm(s) => sided(s, "forearm_l", "forearm_r"),
            Role::Hand(s) => sided(s, "hand_l", "hand_r"),
            Role::Thigh(s) => sided(s, "thigh_l", "thigh_r"),
            Role::Calf(s) => sided(s, "calf_l", "calf_r"),
            Role::Foot(s) => sided(s, "foot_l", "foot_r"),
        }
    }
}

/// Which of the shipped character's joints (`pelvis`, `thigh_l`…) each joint of a humanoid
/// hierarchy is, by the rules of the automatic motion map; `None` for joints with no role.
pub fn humanoid_roles(names: &[String], parents: &[u32]) -> Vec<Option<&'static str>> {
    Tree { names, parents }
        .roles()
        .into_iter()
        .map(|r| r.map(Role::character_name))
        .collect()
}

/// One vertex's skinning: up to four joints of the skeleton and their weights, heaviest
/// first, summing to 1.
pub type VertexSkin = ([u32; 4], [f32; 4]);

/// A mesh file's skin weights, given on its own rig's joints (`names`, `parents`: parents by
/// index, [`NO_PARENT`] for a top joint), carried onto `skeleton`: each file joint is the
/// skeleton's joint of the same name, else the one its role names (as motion import finds
/// roles), else that of the nearest joint above it that has one, else the skeleton's root.
/// Weights landing on the same joint add up; the four heaviest are kept and normalised.
/// Per vertex, `None` where the file gives no weight. Also returns how many file joints
/// found a joint by name or role (a rig that matches none has nothing to say).
pub fn carry_skin_weights(
    names: &[String],
    parents: &[u32],
    weights: &[[(u32, f32); 4]],
    skeleton: &super::Skeleton,
) -> (Vec<Option<VertexSkin>>, usize) {
    let roles = humanoid_roles(names, parents);
    let own: Vec<Option<u32>> = names
        .iter()
        .zip(&roles)
        .map(|(n, r)| {
            skeleton
                .find(n)
                .or_else(|| r.and_then(|r| skeleton.find(r)))
        })
        .collect();
    let matched = own.iter().filter(|o| o.is_some()).count();
    let target: Vec<u32> = (0..names.len())
        .map(|k| {
            // Bounded by the joint count, so a cycle in the parents cannot hang it.
            let mut j = k;
            for _ in 0..=names.len() {
                if let Some(t) = own[j] {
                    return t;
                }
                match parents.get(j) {
                    Some(&p) if (p as usize) < names.len() => j = p as usize,
                    _ => break,
                }
            }
            0
        })
        .collect();
    let out = weights
        .iter()
        .map(|w| {
            let mut acc: [(u32, f32); 4] = [(0, 0.0); 4];
            let mut used = 0;
            for &(j, x) in w {
                // NaN and negative weights count as none.
                if x.is_nan() || x <= 0.0 {
                    continue;
                }
                let Some(&t) = target.get(j as usize) else {
                    continue;
                };
                match acc[..used].iter_mut().find(|a| a.0 == t) {
                    Some(a) => a.1 += x,
                    None => {
                        acc[used] = (t, x);
                        used += 1;
                    }
                }
            }
            let total: f32 = acc[..used].iter().map(|a| a.1).sum();
            if used == 0 || !total.is_finite() || total <= 0.0 {
                return None;
            }
            acc[..used].sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            let mut bones = [acc[0].0; 4];
            let mut ws = [0.0f32; 4];
            for (k, a) in acc[..used].iter().enumerate() {
                bones[k] = a.0;
                ws[k] = a.1 / total;
            }
            Some((bones, ws))
        })
        .collect();
    (out, matched)
}

/// The shipped character's joint that a lone name (no hierarchy, as in a joint-centre file)
/// stands for: the character's own names, limb names with a side (`LeftUpLeg`, `l_knee`),
/// and the torso's usual names (`hips`, `spine1`, `spine2`, `chest`, `neck`, `head`).
pub fn humanoid_role_of_name(name: &str) -> Option<&'static str> {
    // Numbered spines (Mixamo's Spine, Spine1, Spine2) differ only in the digits, which
    // the word splitter drops: the top one is the chest, the middle one has no joint here.
    let raw: String = name
        .rsplit(':')
        .next()
        .unwrap_or(name)
        .chars()
        .filter(|c| c.is_alphanumeric())
        .flat_map(char::to_lowercase)
        .collect();
    match raw.as_str() {
        "spine2" | "spine02" | "spine3" | "spine03" => return Some("chest"),
        "spine1" | "spine01" => return None,
        _ => {}
    }
    let (side, core) = side_and_core(name);
    if let Some(side) = side {
        return limb_role(&core).map(|f| f(side).character_name());
    }
    Some(match core.as_str() {
        "pelvis" | "hips" | "hip" | "root" => "pelvis",
        "spine" | "abdomen" | "waist" | "lowerback" => "spine",
        "chest" | "upperchest" | "thorax" | "upperback" => "chest",
        "neck" | "neck1" => "neck",
        "head" => "head",
        _ => return None,
    })
}

// ---------------------------------------------------------------------------------------
// Poses

/// World rotation and position of every joint.
#[derive(Clone)]
struct Pose {
    rot: Vec<Quat>,
    pos: Vec<Vec3>,
}

/// Forward kinematics over parents-first joints.
fn fk(parents: &[u32], local_rot: &[Quat], local_pos: &[Vec3], pre: Quat, out: &mut Pose) {
    for j in 0..parents.len() {
        let p = parents[j];
        if p == NO_PARENT {
            out.rot[j] = (pre * local_rot[j]).normalize();
            out.pos[j] = pre * local_pos[j];
        } else {
            let p = p as usize;
            out.rot[j] = (out.rot[p] * local_rot[j]).normalize();
            out.pos[j] = out.pos[p] + out.rot[p] * local_pos[j];
        }
    }
}

/// The rotation turning `from` onto `to` by the shortest arc (identity for degenerate input).
fn arc(from: Vec3, to: Vec3) -> Quat {
    let (a, b) = (from.normalize_or_zero(), to.normalize_or_zero());
    if a == Vec3::ZERO || b == Vec3::ZERO {
        return Quat::IDENTITY;
    }
    Quat::from_rotation_arc(a, b)
}

/// The rotation turning the frame (primary `a1`, secondary `a2`) onto (`b1`, `b2`): the
/// primary directions match exactly, the secondary as nearly as they can.
fn frame_turn(a1: Vec3, a2: Vec3, b1: Vec3, b2: Vec3) -> Quat {
    let q = arc(a1, b1);
    let axis = b1.normalize_or_zero();
    let (s, t) = (q * a2, b2);
    let s = s - axis * s.dot(axis);
    let t = t - axis * t.dot(axis);
    if s.length_squared() < 1e-12 || t.length_squared() < 1e-12 {
        return q;
    }
    (arc(s, t) * q).normalize()
}

/// Rotation about +Y taking the horizontal part of `from` onto that of `to`.
fn yaw_between(from: Vec3, to: Vec3) -> f32 {
    let a = from.z.atan2(from.x);
    let b = to.z.atan2(to.x);
    // Rotating by θ about +Y maps the angle atan2(z, x) to atan2(z, x) - θ.
    a - b
}

/// Facing direction (horizontal) from the left and right hips: a body facing +Z has its
/// left side at +X.
fn facing(left_hip: Vec3, right_hip: Vec3) -> Option<Vec3> {
    let lateral = left_hip - right_hip;
    let f = lateral.cross(Vec3::Y);
    let f = Vec3::new(f.x, 0.0, f.z);
    (f.length_squared() > 1e-12).then(|| f.normalize())
}

/// Samples the source at `t` seconds (clamped) into local arrays: slerp and lerp between the
/// two nearest frames.
fn sample_source(m: &SourceMotion, t: f64, rot: &mut [Quat], pos: &mut [Vec3]) {
    let n = m.joints();
    let frames = m.frames();
    let ft = (t * m.fps).clamp(0.0, (frames.saturating_sub(1)) as f64);
    let f0 = (ft.floor() as usize).min(frames.saturating_sub(1));
    let f1 = (f0 + 1).min(frames.saturating_sub(1));
    let a = (ft - f0 as f64) as f32;
    for j in 0..n {
        let (q0, q1) = (m.rotations[f0 * n + j], m.rotations[f1 * n + j]);
        rot[j] = q0.slerp(q1, a).normalize();
        pos[j] = m.translations[f0 * n + j].lerp(m.translations[f1 * n + j], a);
    }
}

/// Guesses the up axis from the rest pose: the head (or the deepest joint above the
/// pelvis) lies above the pelvis.
fn guess_up(rest: &Pose, pelvis: usize, head: Option<usize>) -> UpAxis {
    let Some(h) = head else {
        return UpAxis::Y;
    };
    let d = rest.pos[h] - rest.pos[pelvis];
    if d.z.abs() > d.y.abs() {
        UpAxis::Z
    } else {
        UpAxis::Y
    }
}

/// The common units, metres per unit.
const UNITS: &[(&str, f32)] = &[
    ("metres", 1.0),
    ("centimetres", 0.01),
    ("millimetres", 0.001),
    ("inches", 0.0254),
    ("feet", 0.3048),
];

/// Names a unit for reports.
pub fn unit_name(metres_per_unit: f32) -> String {
    UNITS
        .iter()
        .find(|(_, m)| (m / metres_per_unit - 1.0).abs() < 1e-3)
        .map_or_else(
            || format!("{metres_per_unit:.4} m per unit"),
            |(n, _)| (*n).to_string(),
        )
}

/// Guesses metres per unit from a standing height in source units: the common unit that
/// makes it a human height (1.2–2.3 m), else the one implied by the character's legs.
fn guess_unit(height: f32, leg_scale: f32) -> (f32, &'static str) {
    let best = UNITS
        .iter()
        .map(|&(_, m)| (m, ((height * m) / 1.6).ln().abs()))
        .min_by(|a, b| a.1.total_cmp(&b.1));
    match best {
        Some((m, _)) if (1.2..=2.3).contains(&(height * m)) => {
            (m, "guessed from the skeleton's height")
        }
        _ => (
            leg_scale,
            "not a common unit: scaled to the character's legs",
        ),
    }
}

// ---------------------------------------------------------------------------------------
// Retargeting

/// Leg length (hip to knee to ankle) of a side in a pose, if the roles exist.
fn leg_length(pose: &Pose, roles: &[Option<Role>], side: Side) -> Option<f32> {
    let f = |r: Role| roles.iter().position(|x| *x == Some(r));
    let (t, c, a) = (
        f(Role::Thigh(side))?,
        f(Role::Calf(side))?,
        f(Role::Foot(side))?,
    );
    Some((pose.pos[c] - pose.pos[t]).length() + (pose.pos[a] - pose.pos[c]).length())
}

/// Retargets `src` onto `body`'s skeleton.
pub fn retarget(
    src: &SourceMotion,
    body: &Body,
    opts: &RetargetOptions,
) -> Result<Retargeted, RetargetError> {
    if !src.is_consistent() || src.frames() == 0 {
        return Err(RetargetError::Inconsistent);
    }
    let skel = &body.skeleton;
    let (sn, tn) = (src.joints(), skel.len());
    let all_src = || list(&src.names);
    let all_tgt = || list(&skel.names);

    // --- The map: roles on both sides, then the scene's overrides.
    let s_tree = Tree {
        names: &src.names,
        parents: &src.parents,
    };
    let t_tree = Tree {
        names: &skel.names,
        parents: &skel.parents,
    };
    let s_roles = s_tree.roles();
    let t_roles = t_tree.roles();
    // driver[t] = source joint driving character joint t.
    let mut driver: Vec<Option<usize>> = vec![None; tn];
    let mut from_map = vec![false; tn];
    for t in 0..tn {
        if let Some(r) = t_roles[t] {
            driver[t] = s_roles.iter().position(|x| *x == Some(r));
        }
    }
    for (s_name, t_name) in &opts.joint_map {
        let Some(s) = src.find(s_name) else {
            return Err(RetargetError::UnknownSource(s_name.clone(), all_src()));
        };
        for d in driver.iter_mut() {
            if *d == Some(s) {
                *d = None;
            }
        }
        if t_name.is_empty() {
            continue;
        }
        let Some(t) = skel.find(t_name).map(|t| t as usize) else {
            return Err(RetargetError::UnknownTarget(t_name.clone(), all_tgt()));
        };
        driver[t] = Some(s);
        from_map[t] = true;
    }
    let root_t = (0..tn).find(|&t| skel.parents[t] == NO_PARENT).unwrap_or(0);
    let Some(root_s) = driver[root_t] else {
        return Err(RetargetError::NoRoot(skel.names[root_t].clone(), all_src()));
    };

    // --- Frames to play and the rest pose.
    let total = src.frames();
    let (first, last) = match opts.frames {
        Some((a, b)) => (a.min(total), b.min(total)),
        None => (0, total),
    };
    if last <= first {
        return Err(RetargetError::NoFrames(first, last));
    }
    let duration = (last - first - 1) as f64 / src.fps;
    let out_frames = (duration * CLIP_FPS + 1e-6).floor() as usize + 1;
    if out_frames.saturating_mul(tn) > super::clip::MAX_CLIP_ROTATIONS {
        return Err(RetargetError::TooLong(
            out_frames,
            tn,
            super::clip::MAX_CLIP_ROTATIONS,
        ));
    }
    let mut s_rot = src.rest_rotations.clone();
    let s_pos = src.offsets.clone();
    if let Some(f) = opts.rest_frame {
        if f >= total {
            return Err(RetargetError::RestFrame(f, total - 1));
        }
        s_rot.copy_from_slice(&src.rotations[f * sn..(f + 1) * sn]);
        // The rest pose keeps the skeleton's offsets: a rest frame gives the joints' turns.
    }
    let mut s_rest = Pose {
        rot: vec![Quat::IDENTITY; sn],
        pos: vec![Vec3::ZERO; sn],
    };
    fk(&src.parents, &s_rot, &s_pos, Quat::IDENTITY, &mut s_rest);
    let head_s = s_roles.iter().position(|x| *x == Some(Role::Head));
    let (up, up_guessed) = match opts.up.or(src.up) {
        Some(u) => (u, false),
        None => (guess_up(&s_rest, root_s, head_s), true),
    };
    // Z-up sources turn onto Y-up: +Z becomes +Y, +Y becomes -Z.
    let to_y_up = match up {
        UpAxis::Y => Quat::IDENTITY,
        UpAxis::Z => Quat::from_rotation_x(-std::f32::consts::FRAC_PI_2),
    };
    fk(&src.parents, &s_rot, &s_pos, to_y_up, &mut s_rest);

    let mut t_rest = Pose {
        rot: vec![Quat::IDENTITY; tn],
        pos: vec![Vec3::ZERO; tn],
    };
    let t_offsets: Vec<Vec3> = skel.rest_offsets.iter().map(|&v| Vec3::from(v)).collect();
    fk(
        &skel.parents,
        &skel.rest_rotations,
        &t_offsets,
        Quat::IDENTITY,
        &mut t_rest,
    );

    // --- Scale and units.
    let leg = |p: &Pose, roles: &[Option<Role>]| {
        let l: Vec<f32> = SIDES
            .iter()
            .filter_map(|&s| leg_length(p, roles, s))
            .collect();
        (!l.is_empty()).then(|| l.iter().sum::<f32>() / l.len() as f32)
    };
    let s_leg = leg(&s_rest, &s_roles);
    let t_leg = leg(&t_rest, &t_roles);
    let s_height = {
        let lo = s_rest.pos.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
        let hi = s_rest
            .pos
            .iter()
            .map(|p| p.y)
            .fold(f32::NEG_INFINITY, f32::max);
        (hi - lo).max(0.0)
    };
    let t_height = {
        let lo = t_rest.pos.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
        let hi = t_rest
            .pos
            .iter()
            .map(|p| p.y)
            .fold(f32::NEG_INFINITY, f32::max);
        (hi - lo).max(1e-3)
    };
    let leg_scale = match (s_leg, t_leg) {
        (Some(s), Some(t)) if s > 1e-6 => t / s,
        _ if s_height > 1e-6 => t_height / s_height,
        _ => 1.0,
    };
    let (metres_per_unit, unit_source) = match (opts.metres_per_unit, src.metres_per_unit) {
        (Some(m), _) => (m, "scene"),
        (None, Some(m)) => (m, "file"),
        (None, None) => guess_unit(s_height, leg_scale),
    };

    // --- Rest alignment: per driven joint, the world turn A with A·(character bone) =
    // (source bone), measured with the source's rest pose turned to face +Z, so a limb's
    // twist is the shortest arc in a common frame.
    let t_find = |r: Role| t_roles.iter().position(|x| *x == Some(r));
    let s_find = |r: Role| s_roles.iter().position(|x| *x == Some(r));
    let rest_facing = match (s_find(Role::Thigh(Side::L)), s_find(Role::Thigh(Side::R))) {
        (Some(l), Some(r)) => facing(s_rest.pos[l], s_rest.pos[r]),
        _ => None,
    };
    let t_facing = match (t_find(Role::Thigh(Side::L)), t_find(Role::Thigh(Side::R))) {
        (Some(l), Some(r)) => facing(t_rest.pos[l], t_rest.pos[r]),
        _ => None,
    }
    .unwrap_or(Vec3::Z);
    let face_rest = rest_facing.map_or(Quat::IDENTITY, |f| {
        Quat::from_rotation_y(yaw_between(f, t_facing))
    });
    let align = alignments(
        src,
        body,
        (&s_rest, &t_rest),
        &driver,
        (&s_roles, &t_roles),
        face_rest,
    );

    // --- Heading of the motion.
    let mut rot = vec![Quat::IDENTITY; sn];
    let mut pos = vec![Vec3::ZERO; sn];
    let mut pose = Pose {
        rot: vec![Quat::IDENTITY; sn],
        pos: vec![Vec3::ZERO; sn],
    };
    let t0 = first as f64 / src.fps;
    sample_source(src, t0, &mut rot, &mut pos);
    fk(&src.parents, &rot, &pos, to_y_up, &mut pose);
    // The heading over the first second, not of the first frame alone: captures often
    // start with a calibration T-pose facing the studio's axis.
    let yaw = match opts.yaw_deg {
        Some(d) => d.to_radians(),
        None => match (s_find(Role::Thigh(Side::L)), s_find(Role::Thigh(Side::R))) {
            (Some(l), Some(r)) => {
                let mut sum = Vec3::ZERO;
                let end = (t0 + 1.0).min((last - 1) as f64 / src.fps);
                let mut t = t0;
                while t <= end + 1e-9 {
                    sample_source(src, t, &mut rot, &mut pos);
                    fk(&src.parents, &rot, &pos, to_y_up, &mut pose);
                    sum += facing(pose.pos[l], pose.pos[r]).unwrap_or(Vec3::ZERO);
                    t += 1.0 / CLIP_FPS;
                }
                let f = Vec3::new(sum.x, 0.0, sum.z);
                if f.length_squared() > 1e-12 {
                    yaw_between(f, t_facing)
                } else {
                    0.0
                }
            }
            _ => 0.0,
        },
    };
    sample_source(src, t0, &mut rot, &mut pos);
    let pre = Quat::from_rotation_y(yaw) * to_y_up;
    let start_root = {
        fk(&src.parents, &rot, &pos, pre, &mut pose);
        pose.pos[root_s]
    };

    // --- Every 60 Hz frame: world rotations, then locals.
    let mut clip_rot = vec![Quat::IDENTITY; out_frames * tn];
    let mut root_pos = vec![Vec3::ZERO; out_frames];
    let mut t_world = vec![Quat::IDENTITY; tn];
    // Source ankle positions (metres of the character) for contact detection.
    let feet_s: Vec<Option<usize>> = SIDES.iter().map(|&s| s_find(Role::Foot(s))).collect();
    let mut ankle_track = vec![[Vec3::ZERO; 2]; out_frames];
    for f in 0..out_frames {
        let t = t0 + f as f64 / CLIP_FPS;
        sample_source(src, t, &mut rot, &mut pos);
        fk(&src.parents, &rot, &pos, pre, &mut pose);
        for j in 0..tn {
            let parent = skel.parents[j];
            let parent_rot = if parent == NO_PARENT {
                Quat::IDENTITY
            } else {
                t_world[parent as usize]
            };
            t_world[j] = match driver[j] {
                // Gt = Gs · Gs_rest⁻¹ · A · Gt_rest, in the turned frame of the motion.
                Some(s) => {
                    (pose.rot[s] * s_rest.rot[s].inverse() * align[j] * t_rest.rot[j]).normalize()
                }
                None => (parent_rot * skel.rest_rotations[j]).normalize(),
            };
            clip_rot[f * tn + j] = (parent_rot.inverse() * t_world[j]).normalize();
        }
        root_pos[f] = (pose.pos[root_s] - start_root) * leg_scale;
        for (k, foot) in feet_s.iter().enumerate() {
            if let Some(a) = foot {
                ankle_track[f][k] = (pose.pos[*a] - start_root) * leg_scale;
            }
        }
    }

    // --- Root: travel and height. The height is set so the character's ankles, at their
    // lowest, stand at their rest height: the capture's floor becomes the scene's. "Lowest"
    // is the 5th percentile of each frame's lower ankle, so a stray frame (a calibration
    // T-pose with flat feet, a glitch) does not lift the whole clip off the floor.
    let mut clip = Clip {
        fps: CLIP_FPS as f32,
        looping: opts.looping,
        joints: tn,
        rotations: clip_rot,
        root_translation: vec![Vec3A::ZERO; out_frames],
    };
    let feet_t: Vec<Option<usize>> = SIDES.iter().map(|&s| t_find(Role::Foot(s))).collect();
    let mut world = vec![glam::Affine3A::IDENTITY; tn];
    let mut lows = Vec::with_capacity(out_frames);
    let mut local = vec![Quat::IDENTITY; tn];
    for (f, p) in root_pos.iter().enumerate() {
        local.copy_from_slice(&clip.rotations[f * tn..(f + 1) * tn]);
        let r = Vec3A::new(0.0, p.y, 0.0);
        skel.forward_kinematics(&local, r, &mut world);
        let low = feet_t
            .iter()
            .flatten()
            .map(|&a| world[a].translation.y)
            .fold(f32::INFINITY, f32::min);
        lows.push(low);
    }
    let lowest = percentile(&mut lows, 0.05);
    let ankle_rest = feet_t
        .iter()
        .flatten()
        .map(|&a| t_rest.pos[a].y)
        .fold(f32::INFINITY, f32::min);
    let ground = if lowest.is_finite() && ankle_rest.is_finite() {
        ankle_rest - lowest
    } else {
        0.0
    };
    for (out, &p) in clip.root_translation.iter_mut().zip(&root_pos) {
        let y = p.y + ground;
        *out = Vec3A::from(match opts.root_motion {
            RootMotion::Full => Vec3::new(p.x, y, p.z),
            RootMotion::Horizontal => Vec3::new(p.x, 0.0, p.z),
            RootMotion::InPlace => Vec3::new(0.0, y, 0.0),
        });
    }

    if let Some((f, t)) = clip
        .root_translation
        .iter()
        .enumerate()
        .find(|(_, t)| !(t.is_finite() && t.abs().max_element() <= MAX_ROOT_M))
    {
        let source_frame = first + (f as f64 * src.fps / CLIP_FPS) as usize;
        return Err(RetargetError::TooFar(
            t.abs().max_element(),
            source_frame,
            MAX_ROOT_M,
        ));
    }

    // --- Feet that stay planted.
    let mut planted = [0usize; 2];
    if opts.foot_lock {
        for (k, &side) in SIDES.iter().enumerate() {
            let roles = (
                t_find(Role::Thigh(side)),
                t_find(Role::Calf(side)),
                t_find(Role::Foot(side)),
            );
            if let ((Some(th), Some(ca), Some(ft)), Some(_)) = (roles, feet_s[k]) {
                let track: Vec<Vec3> = ankle_track.iter().map(|a| a[k]).collect();
                let contact = contacts(&track);

                planted[k] = plant(&mut clip, skel, (th, ca, ft), &contact);
            }
        }
    }
    if opts.looping {
        clip.blend_loop(opts.loop_blend);
    }

    // --- Report.
    let mapped: Vec<MappedJoint> = (0..tn)
        .filter_map(|t| {
            driver[t].map(|s| MappedJoint {
                source: src.names[s].clone(),
                target: skel.names[t].clone(),
                from_map: from_map[t],
            })
        })
        .collect();
    let dropped = (0..sn)
        .filter(|s| !driver.contains(&Some(*s)))
        .map(|s| src.names[s].clone())
        .collect();
    let undriven = (0..tn)
        .filter(|&t| driver[t].is_none())
        .map(|t| skel.names[t].clone())
        .collect();
    Ok(Retargeted {
        clip,
        mapped,
        dropped,
        undriven,
        metres_per_unit,
        unit_source,
        up,
        up_guessed,
        leg_scale,
        yaw_deg: yaw.to_degrees(),
        source_frames: (first, last),
        source_fps: src.fps,
        planted_frames: planted,
    })
}

fn list(names: &[String]) -> String {
    const SHOWN: usize = 40;
    let mut s: Vec<String> = names.iter().take(SHOWN).map(|n| format!("`{n}`")).collect();
    if names.len() > SHOWN {
        s.push(format!("and {} more", names.len() - SHOWN));
    }
    s.join(", ")
}

/// Per character joint, the rest alignment turn (see [`retarget`]).
fn alignments(
    src: &SourceMotion,
    body: &Body,
    (s_rest, t_rest): (&Pose, &Pose),
    driver: &[Option<usize>],
    (s_roles, t_roles): (&[Option<Role>], &[Option<Role>]),
    face_rest: Quat,
) -> Vec<Quat> {
    let skel = &body.skeleton;
    let tn = skel.len();
    let t_tree = Tree {
        names: &skel.names,
        parents: &skel.parents,
    };
    let s_tree = Tree {
        names: &src.names,
        parents: &src.parents,
    };
    let t_find = |r: Role| t_roles.iter().position(|x| *x == Some(r));
    let s_find = |r: Role| s_roles.iter().position(|x| *x == Some(r));
    let sp = |s: usize| face_rest * s_rest.pos[s];
    let mut align = vec![Quat::IDENTITY; tn];
    let mut done = vec![false; tn];
    for t in 0..tn {
        let Some(s) = driver[t] else {
            continue;
        };
        // Character bones: to each child joint that is driven, paired with the source
        // joint driving it (when it lies below this one's source).
        let pairs: Vec<(Vec3, Vec3)> = (0..tn)
            .filter(|&c| skel.parents[c] == t as u32)
            .filter_map(|c| {
                let sc = driver[c]?;
                s_tree
                    .is_ancestor(s, sc)
                    .then(|| (t_rest.pos[c] - t_rest.pos[t], sp(sc) - sp(s)))
            })
            .collect();
        let turn = match t_roles[t] {
            // The pelvis and the chest have a frame: up the spine, across the hips or
            // shoulders.
            Some(Role::Pelvis) | Some(Role::Chest) => {
                let (l, r) = if t_roles[t] == Some(Role::Pelvis) {
                    (Role::Thigh(Side::L), Role::Thigh(Side::R))
                } else {
                    (Role::UpperArm(Side::L), Role::UpperArm(Side::R))
                };
                let up = if t_roles[t] == Some(Role::Pelvis) {
                    (
                        t_find(Role::Spine).or(t_find(Role::Chest)),
                        s_find(Role::Spine).or(s_find(Role::Chest)),
                    )
                } else {
                    (
                        t_find(Role::Neck).or(t_find(Role::Head)),
                        s_find(Role::Neck).or(s_find(Role::Head)),
                    )
                };
                match (t_find(l), t_find(r), s_find(l), s_find(r), up) {
                    (Some(tl), Some(tr), Some(sl), Some(sr), (Some(tu), Some(su))) => {
                        Some(frame_turn(
                            t_rest.pos[tu] - t_rest.pos[t],
                            t_rest.pos[tl] - t_rest.pos[tr],
                            sp(su) - sp(s),
                            sp(sl) - sp(sr),
                        ))
                    }
                    _ => None,
                }
            }
            _ => None,
        };
        let turn = turn.or_else(|| {
            if let Some(&(a, b)) = pairs.first() {
                return Some(arc(a, b));
            }
            // A leaf (hand, foot, head): its own ellipsoids give the character's bone, the
            // source child most in line with the bone above gives the source's.
            let t_dir = {
                let cs: Vec<Vec3> = body
                    .ellipsoids
                    .iter()
                    .filter(|e| e.joint == t as u32)
                    .map(|e| Vec3::from(e.rest.center) - t_rest.pos[t])
                    .collect();
                (!cs.is_empty()).then(|| cs.iter().copied().sum::<Vec3>() / cs.len() as f32)
            }?;
            let above = src.parents.get(s).copied().filter(|&p| p != NO_PARENT)?;
            let along = (sp(s) - sp(above as usize)).normalize_or_zero();
            let mut dirs: Vec<Vec3> = (0..src.joints())
                .filter(|&c| src.parents[c] == s as u32)
                .map(|c| sp(c) - sp(s))
                .collect();
            if let Some(e) = src.end_sites[s] {
                dirs.push(face_rest * (s_rest.rot[s] * e));
            }
            let best = dirs
                .into_iter()
                .filter(|d| d.length_squared() > 1e-12)
                .max_by(|a, b| {
                    a.normalize()
                        .dot(along)
                        .total_cmp(&b.normalize().dot(along))
                })?;
            Some(arc(t_dir, best))
        });
        if let Some(q) = turn {
            // A measured in the faced frame; back to the source's own.
            align[t] = (face_rest.inverse() * q).normalize();
            done[t] = true;
        }
    }
    // Joints without a bone of their own take their parent's alignment.
    for t in 0..tn {
        if !done[t] {
            if let Some(p) = t_tree.parent(t) {
                align[t] = align[p];
            }
        }
    }
    align
}

/// The `q` quantile of `v` (reordered), infinity when empty.
fn percentile(v: &mut [f32], q: f32) -> f32 {
    if v.is_empty() {
        return f32::INFINITY;
    }
    let k = ((v.len() - 1) as f32 * q).round() as usize;
    let (_, x, _) = v.select_nth_unstable_by(k, f32::total_cmp);
    *x
}

/// Frames in which a foot is in contact (`track`: its ankle, in the character's metres):
/// low (within 4 cm of its floor height, the 10th percentile of its height over the clip)
/// and nearly still (under 0.25 m/s over the ground). Spans shorter than four
/// frames are dropped.
fn contacts(track: &[Vec3]) -> Vec<bool> {
    let n = track.len();
    let mut heights: Vec<f32> = track.iter().map(|p| p.y).collect();
    let lowest = percentile(&mut heights, 0.1);
    let mut c: Vec<bool> = (0..n)
        .map(|f| {
            let prev = track[f.saturating_sub(1)];
            let next = track[(f + 1).min(n - 1)];
            let dt = ((f + 1).min(n - 1) - f.saturating_sub(1)).max(1) as f32 / CLIP_FPS as f32;
            let v = next - prev;
            let speed = Vec3::new(v.x, 0.0, v.z).length() / dt;
            track[f].y - lowest < 0.04 && speed < 0.25
        })
        .collect();
    let mut f = 0;
    while f < n {
        if !c[f] {
            f += 1;
            continue;
        }
        let start = f;
        while f < n && c[f] {
            f += 1;
        }
        if f - start < 4 {
            c[start..f].fill(false);
        }
    }
    c
}

/// Holds the foot of leg `(thigh, calf, foot)` where it landed during each contact span,
/// blending in and out over a few frames, by two-bone IK; returns the frames held.
fn plant(
    clip: &mut Clip,
    skel: &super::Skeleton,
    (thigh, calf, foot): (usize, usize, usize),
    contact: &[bool],
) -> usize {
    const BLEND: usize = 4;
    let tn = skel.len();
    let n = clip.frames();
    let mut world = vec![glam::Affine3A::IDENTITY; tn];
    let mut ankle = vec![Vec3::ZERO; n];
    let mut local = vec![Quat::IDENTITY; tn];
    for (f, a) in ankle.iter_mut().enumerate() {
        local.copy_from_slice(&clip.rotations[f * tn..(f + 1) * tn]);
        skel.forward_kinematics(&local, clip.root_translation[f], &mut world);
        *a = world[foot].translation.into();
    }
    // Goal and weight per frame.
    let mut goal = ankle.clone();
    let mut weight = vec![0.0f32; n];
    let mut held = 0;
    let mut f = 0;
    while f < n {
        if !contact[f] {
            f += 1;
            continue;
        }
        let start = f;
        while f < n && contact[f] {
            f += 1;
        }
        let landed = ankle[start];
        let lo = start.saturating_sub(BLEND);
        let hi = (f + BLEND).min(n);
        for g in lo..hi {
            let w = if g < start {
                (g + 1 - lo) as f32 / (BLEND + 1) as f32
            } else if g >= f {
                (hi - g) as f32 / (BLEND + 1) as f32
            } else {
                1.0
            };
            if w > weight[g] {
                weight[g] = w;
                goal[g] = Vec3::new(landed.x, ankle[g].y, landed.z);
            }
        }
        held += f - start;
    }
    for f in 0..n {
        if weight[f] <= 0.0 {
            continue;
        }
        local.copy_from_slice(&clip.rotations[f * tn..(f + 1) * tn]);
        skel.forward_kinematics(&local, clip.root_translation[f], &mut world);
        let target = ankle[f].lerp(goal[f], weight[f]);
        let rot = |m: &glam::Affine3A| Quat::from_mat3a(&m.matrix3).normalize();
        let (h, k, a) = (
            Vec3::from(world[thigh].translation),
            Vec3::from(world[calf].translation),
            Vec3::from(world[foot].translation),
        );
        let (g_thigh, g_calf, g_foot) = (rot(&world[thigh]), rot(&world[calf]), rot(&world[foot]));
        let (q1, q2) = two_bone(h, k, a, target);
        let new_thigh = (q1 * g_thigh).normalize();
        let new_calf = (q2 * q1 * g_calf).normalize();
        let parent_of = |j: usize| skel.parents[j];
        let parent_rot = match parent_of(thigh) {
            NO_PARENT => Quat::IDENTITY,
            p => rot(&world[p as usize]),
        };
        // The thigh's parent, the calf's parent (the thigh, in a plain leg) and the foot's
        // keep their world turns; the foot keeps its world orientation.
        clip.rotations[f * tn + thigh] = (parent_rot.inverse() * new_thigh).normalize();
        if parent_of(calf) == thigh as u32 {
            clip.rotations[f * tn + calf] = (new_thigh.inverse() * new_calf).normalize();
        }
        if parent_of(foot) == calf as u32 {
            clip.rotations[f * tn + foot] = (new_calf.inverse() * g_foot).normalize();
        }
    }
    held
}

/// Two-bone IK: the world turns of the upper bone (`q1`, about the hip `h`) and of the
/// lower bone (`q2`, applied after `q1`, about the new knee) that bring ankle `a` to
/// `target`, keeping the knee in the plane it bends in now.
fn two_bone(h: Vec3, k: Vec3, a: Vec3, target: Vec3) -> (Quat, Quat) {
    let (l1, l2) = ((k - h).length(), (a - k).length());
    let to = target - h;
    let d = to.length().clamp((l1 - l2).abs() + 1e-5, l1 + l2 - 1e-5);
    let Some(dir) = to.try_normalize() else {
        return (Quat::IDENTITY, Quat::IDENTITY);
    };
    // The plane the knee bends in now: its offset from the line hip → ankle.
    let bend = k - h;
    let now = (a - h).normalize_or_zero();
    let side = bend - now * bend.dot(now);
    let mut pole = side - dir * side.dot(dir);
    if pole.length_squared() < 1e-12 {
        // A straight leg: bend the knee forward, as knees do.
        pole = Vec3::Z - dir * Vec3::Z.dot(dir);
    }
    let pole = pole.normalize_or_zero();
    let along = (l1 * l1 - l2 * l2 + d * d) / (2.0 * d);
    let across = (l1 * l1 - along * along).max(0.0).sqrt();
    let knee = h + dir * along + pole * across;
    let q1 = arc(k - h, knee - h);
    let lower_now = q1 * (a - k);
    let q2 = arc(lower_now, h + dir * d - knee);
    (q1, q2)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Roles of a skeleton given as (name, parent name) pairs, parents first.
    fn roles_of(joints: &[(&str, Option<&str>)]) -> Vec<(String, Role)> {
        let names: Vec<String> = joints.iter().map(|j| j.0.to_string()).collect();
        let parents: Vec<u32> = joints
            .iter()
            .map(|j| match j.1 {
                None => NO_PARENT,
                Some(p) => names.iter().position(|n| n == p).unwrap() as u32,
            })
            .collect();
        let t = Tree {
            names: &names,
            parents: &parents,
        };
        t.roles()
            .into_iter()
            .enumerate()
            .filter_map(|(j, r)| r.map(|r| (names[j].clone(), r)))
            .collect()
    }

    #[test]
    fn a_rigs_weights_are_carried_to_the_joints_they_stand_for() {
        // The character's skeleton (names and parents of the fit's seventeen joints).
        let names: Vec<String> = crate::rig::fit::JOINTS
            .iter()
            .map(|j| j.0.to_string())
            .collect();
        let parents: Vec<u32> = crate::rig::fit::JOINTS
            .iter()
            .map(|j| {
                j.1.and_then(crate::rig::fit::joint_index)
                    .map_or(NO_PARENT, |p| p as u32)
            })
            .collect();
        let n = names.len();
        let sk = crate::rig::Skeleton::new(
            names,
            parents,
            vec![Vec3::Y * 0.1; n],
            vec![Quat::IDENTITY; n],
        );
        // A Mixamo rig under an armature root, with a middle spine and a finger.
        let rig = [
            ("Armature", None),
            ("mixamorig:Hips", Some("Armature")),
            ("mixamorig:Spine", Some("mixamorig:Hips")),
            ("mixamorig:Spine1", Some("mixamorig:Spine")),
            ("mixamorig:Spine2", Some("mixamorig:Spine1")),
            ("mixamorig:Neck", Some("mixamorig:Spine2")),
            ("mixamorig:Head", Some("mixamorig:Neck")),
            ("mixamorig:LeftShoulder", Some("mixamorig:Spine2")),
            ("mixamorig:LeftArm", Some("mixamorig:LeftShoulder")),
            ("mixamorig:LeftForeArm", Some("mixamorig:LeftArm")),
            ("mixamorig:LeftHand", Some("mixamorig:LeftForeArm")),
            ("mixamorig:LeftHandIndex1", Some("mixamorig:LeftHand")),
            ("mixamorig:LeftUpLeg", Some("mixamorig:Hips")),
            ("mixamorig:LeftLeg", Some("mixamorig:LeftUpLeg")),
            ("mixamorig:LeftFoot", Some("mixamorig:LeftLeg")),
            ("mixamorig:RightUpLeg", Some("mixamorig:Hips")),
            ("mixamorig:RightLeg", Some("mixamorig:RightUpLeg")),
            ("mixamorig:RightFoot", Some("mixamorig:RightLeg")),
        ];
        let rig_names: Vec<String> = rig.iter().map(|j| j.0.to_string()).collect();
        let rig_parents: Vec<u32> = rig
            .iter()
            .map(|j| {
                j.1.map_or(NO_PARENT, |p| {
                    rig.iter().position(|r| r.0 == p).unwrap() as u32
                })
            })
            .collect();
        let at = |name: &str| rig.iter().position(|r| r.0 == name).unwrap() as u32;
        let joint = |name: &str| sk.find(name).unwrap();
        let weights = [
            // A fingertip: finger and hand both go to the hand.
            [
                (at("mixamorig:LeftHandIndex1"), 0.7),
                (at("mixamorig:LeftHand"), 0.3),
                (0, 0.0),
                (0, 0.0),
            ],
            // The middle spine goes to the spine above the hips, and merges with it.
            [
                (at("mixamorig:Spine1"), 0.5),
                (at("mixamorig:Spine"), 0.25),
                (at("mixamorig:Spine2"), 0.25),
                (0, 0.0),
            ],
            // The armature itself (no role, nothing above): the skeleton's root.
            [(at("Armature"), 2.0), (0, 0.0), (0, 0.0), (0, 0.0)],
            // No weight, NaN and a joint index the rig lacks: nothing from the file.
            [
                (at("mixamorig:Head"), f32::NAN),
                (99, 1.0),
                (0, 0.0),
                (0, -1.0),
            ],
        ];
        let (out, matched) = carry_skin_weights(&rig_names, &rig_parents, &weights, &sk);
        assert_eq!(
            matched, 14,
            "every joint but the armature, middle spine, shoulder and finger"
        );
        assert_eq!(out[0], Some(([joint("hand_l"); 4], [1.0, 0.0, 0.0, 0.0])));
        let spine = out[1].unwrap();
        assert_eq!(spine.0[0], joint("spine"));
        assert!((spine.1[0] - 0.75).abs() < 1e-6, "{spine:?}");
        assert_eq!(spine.0[1], joint("chest"));
        assert!((spine.1[1] - 0.25).abs() < 1e-6, "{spine:?}");
        assert_eq!(out[2], Some(([0; 4], [1.0, 0.0, 0.0, 0.0])));
        assert_eq!(out[3], None);
    }

    fn has(roles: &[(String, Role)], name: &str, role: Role) {
        assert!(
            roles.iter().any(|(n, r)| n == name && *r == role),
            "{name} should be {role:?}: {roles:?}"
        );
    }

    /// A humanoid chain in a convention: pelvis, spine joints, neck, head, and per side the
    /// given limb names (clavicle or none, upper arm, twist or none, forearm, hand, thigh,
    /// calf, foot, toe).
    fn humanoid<'a>(
        pelvis: &'a str,
        spine: &[&'a str],
        neck: &'a str,
        head: &'a str,
        side: [[&'a str; 9]; 2],
    ) -> Vec<(&'a str, Option<&'a str>)> {
        let mut j = vec![(pelvis, None)];
        let mut prev = pelvis;
        for s in spine {
            j.push((*s, Some(prev)));
            prev = s;
        }
        let chest = prev;
        j.push((neck, Some(chest)));
        j.push((head, Some(neck)));
        for [clav, upper, twist, fore, hand, thigh, calf, foot, toe] in side {
            let mut at = chest;
            for n in [clav, upper, twist, fore, hand] {
                if !n.is_empty() {
                    j.push((n, Some(at)));
                    at = n;
                }
            }
            let mut at = pelvis;
            for n in [thigh, calf, foot, toe] {
                if !n.is_empty() {
                    j.push((n, Some(at)));
                    at = n;
                }
            }
        }
        j
    }

    fn check_limbs(r: &[(String, Role)], side: [[&str; 9]; 2]) {
        for (names, s) in side.iter().zip(SIDES) {
            has(r, names[1], Role::UpperArm(s));
            has(r, names[3], Role::ForeArm(s));
            has(r, names[4], Role::Hand(s));
            has(r, names[5], Role::Thigh(s));
            has(r, names[6], Role::Calf(s));
            has(r, names[7], Role::Foot(s));
        }
    }

    #[test]
    fn the_common_naming_conventions_find_every_role() {
        // Mixamo.
        let side = [
            [
                "mixamorig:LeftShoulder",
                "mixamorig:LeftArm",
                "",
                "mixamorig:LeftForeArm",
                "mixamorig:LeftHand",
                "mixamorig:LeftUpLeg",
                "mixamorig:LeftLeg",
                "mixamorig:LeftFoot",
                "mixamorig:LeftToeBase",
            ],
            [
                "mixamorig:RightShoulder",
                "mixamorig:RightArm",
                "",
                "mixamorig:RightForeArm",
                "mixamorig:RightHand",
                "mixamorig:RightUpLeg",
                "mixamorig:RightLeg",
                "mixamorig:RightFoot",
                "mixamorig:RightToeBase",
            ],
        ];
        let r = roles_of(&humanoid(
            "mixamorig:Hips",
            &["mixamorig:Spine", "mixamorig:Spine1", "mixamorig:Spine2"],
            "mixamorig:Neck",
            "mixamorig:Head",
            side,
        ));
        has(&r, "mixamorig:Hips", Role::Pelvis);
        has(&r, "mixamorig:Spine", Role::Spine);
        has(&r, "mixamorig:Spine2", Role::Chest);
        has(&r, "mixamorig:Neck", Role::Neck);
        has(&r, "mixamorig:Head", Role::Head);
        check_limbs(&r, side);
        assert!(!r.iter().any(|(n, _)| n.contains("Shoulder")), "{r:?}");

        // 3ds Max Biped / Truebones: a `Bip01` above the pelvis, spaces, `L`/`R`.
        let side = [
            [
                "Bip01 L Clavicle",
                "Bip01 L UpperArm",
                "",
                "Bip01 L Forearm",
                "Bip01 L Hand",
                "Bip01 L Thigh",
                "Bip01 L Calf",
                "Bip01 L Foot",
                "Bip01 L Toe0",
            ],
            [
                "Bip01 R Clavicle",
                "Bip01 R UpperArm",
                "",
                "Bip01 R Forearm",
                "Bip01 R Hand",
                "Bip01 R Thigh",
                "Bip01 R Calf",
                "Bip01 R Foot",
                "Bip01 R Toe0",
            ],
        ];
        let mut j = vec![("Bip01", None)];
        j.extend(
            humanoid(
                "Bip01 Pelvis",
                &["Bip01 Spine", "Bip01 Spine1", "Bip01 Spine2"],
                "Bip01 Neck",
                "Bip01 Head",
                side,
            )
            .into_iter()
            .map(|(n, p)| (n, p.or(Some("Bip01")))),
        );
        let r = roles_of(&j);
        has(&r, "Bip01 Pelvis", Role::Pelvis);
        has(&r, "Bip01 Spine", Role::Spine);
        has(&r, "Bip01 Spine2", Role::Chest);
        has(&r, "Bip01 Neck", Role::Neck);
        has(&r, "Bip01 Head", Role::Head);
        check_limbs(&r, side);
        assert!(!r.iter().any(|(n, _)| n == "Bip01"), "{r:?}");

        // SMPL: `left_shoulder` is the upper arm, `left_ankle` the foot, `left_foot` the toes.
        let side = [
            [
                "left_collar",
                "left_shoulder",
                "",
                "left_elbow",
                "left_wrist",
                "left_hip",
                "left_knee",
                "left_ankle",
                "left_foot",
            ],
            [
                "right_collar",
                "right_shoulder",
                "",
                "right_elbow",
                "right_wrist",
                "right_hip",
                "right_knee",
                "right_ankle",
                "right_foot",
            ],
        ];
        let mut j = humanoid(
            "pelvis",
            &["spine1", "spine2", "spine3"],
            "neck",
            "head",
            side,
        );
        j.push(("left_hand", Some("left_wrist")));
        j.push(("right_hand", Some("right_wrist")));
        let r = roles_of(&j);
        has(&r, "pelvis", Role::Pelvis);
        has(&r, "spine1", Role::Spine);
        has(&r, "spine3", Role::Chest);
        has(&r, "neck", Role::Neck);
        check_limbs(&r, side);
        assert!(
            !r.iter().any(|(n, _)| n == "left_foot" || n == "left_hand"),
            "{r:?}"
        );

        // MakeHuman: `root`, numbered spine joints counted down, `.L`/`.R`, twist bones.
        let side = [
            [
                "clavicle.L",
                "upperarm01.L",
                "upperarm02.L",
                "lowerarm01.L",
                "wrist.L",
                "upperleg01.L",
                "lowerleg01.L",
                "foot.L",
                "toe1-1.L",
            ],
            [
                "clavicle.R",
                "upperarm01.R",
                "upperarm02.R",
                "lowerarm01.R",
                "wrist.R",
                "upperleg01.R",
                "lowerleg01.R",
                "foot.R",
                "toe1-1.R",
            ],
        ];
        let r = roles_of(&humanoid(
            "root",
            &["spine05", "spine04", "spine03", "spine02", "spine01"],
            "neck01",
            "head",
            side,
        ));
        has(&r, "root", Role::Pelvis);
        has(&r, "spine01", Role::Chest);
        has(&r, "spine04", Role::Spine);
        has(&r, "neck01", Role::Neck);
        // The twist bone nearest the elbow drives the upper arm: it carries the twist.
        let s2 = side.map(|mut s| {
            s[1] = s[2];
            s
        });
        check_limbs(&r, s2);

        // Rigify deform bones.
        let side = [
            [
                "DEF-shoulder.L",
                "DEF-upper_arm.L",
                "DEF-upper_arm.L.001",
                "DEF-forearm.L",
                "DEF-hand.L",
                "DEF-thigh.L",
                "DEF-shin.L",
                "DEF-foot.L",
                "DEF-toe.L",
            ],
            [
                "DEF-shoulder.R",
                "DEF-upper_arm.R",
                "DEF-upper_arm.R.001",
                "DEF-forearm.R",
                "DEF-hand.R",
                "DEF-thigh.R",
                "DEF-shin.R",
                "DEF-foot.R",
                "DEF-toe.R",
            ],
        ];
        let r = roles_of(&humanoid(
            "DEF-pelvis",
            &["DEF-spine", "DEF-spine.001", "DEF-spine.003"],
            "DEF-neck",
            "DEF-head",
            side,
        ));
        has(&r, "DEF-pelvis", Role::Pelvis);
        has(&r, "DEF-head", Role::Head);
        let s2 = side.map(|mut s| {
            s[1] = s[2];
            s
        });
        check_limbs(&r, s2);
    }

    #[test]
    fn daz_xsens_and_kinect_names_find_every_role() {
        // The Daz / MotionBuilder-friendly CMU conversion.
        let side = [
            [
                "lCollar", "lShldr", "", "lForeArm", "lHand", "lThigh", "lShin", "lFoot", "",
            ],
            [
                "rCollar", "rShldr", "", "rForeArm", "rHand", "rThigh", "rShin", "rFoot", "",
            ],
        ];
        let r = roles_of(&humanoid(
            "hip",
            &["abdomen", "chest"],
            "neck",
            "head",
            side,
        ));
        has(&r, "hip", Role::Pelvis);
        has(&r, "abdomen", Role::Spine);
        has(&r, "chest", Role::Chest);
        check_limbs(&r, side);
        // Xsens MVN: spine segments named after vertebrae (`L5` is not a left anything).
        let side = [
            [
                "LeftShoulder",
                "LeftUpperArm",
                "",
                "LeftForeArm",
                "LeftHand",
                "LeftUpperLeg",
                "LeftLowerLeg",
                "LeftFoot",
                "LeftToe",
            ],
            [
                "RightShoulder",
                "RightUpperArm",
                "",
                "RightForeArm",
                "RightHand",
                "RightUpperLeg",
                "RightLowerLeg",
                "RightFoot",
                "RightToe",
            ],
        ];
        let r = roles_of(&humanoid(
            "Pelvis",
            &["L5", "L3", "T12", "T8"],
            "Neck",
            "Head",
            side,
        ));
        has(&r, "Pelvis", Role::Pelvis);
        has(&r, "T8", Role::Chest);
        has(&r, "L3", Role::Spine);
        check_limbs(&r, side);
        // Kinect v2: sides as suffixes, the pelvis named `SpineBase`.
        let side = [
            [
                "",
                "ShoulderLeft",
                "",
                "ElbowLeft",
                "WristLeft",
                "HipLeft",
                "KneeLeft",
                "AnkleLeft",
                "FootLeft",
            ],
            [
                "",
                "ShoulderRight",
                "",
                "ElbowRight",
                "WristRight",
                "HipRight",
                "KneeRight",
                "AnkleRight",
                "FootRight",
            ],
        ];
        let r = roles_of(&humanoid(
            "SpineBase",
            &["SpineMid", "SpineShoulder"],
            "Neck",
            "Head",
            side,
        ));
        has(&r, "SpineBase", Role::Pelvis);
        has(&r, "SpineShoulder", Role::Chest);
        check_limbs(&r, side);
    }

    #[test]
    fn names_split_into_side_and_core() {
        assert_eq!(
            side_and_core("mixamorig:LeftUpLeg"),
            (Some(Side::L), "upleg".into())
        );
        assert_eq!(
            side_and_core("LHipJoint"),
            (Some(Side::L), "hipjoint".into())
        );
        assert_eq!(
            side_and_core("Bip01 R Forearm"),
            (Some(Side::R), "forearm".into())
        );
        assert_eq!(
            side_and_core("DEF-upper_arm.L.001"),
            (Some(Side::L), "upperarm".into())
        );
        assert_eq!(
            side_and_core("right_ankle"),
            (Some(Side::R), "ankle".into())
        );
        assert_eq!(side_and_core("Spine1"), (None, "spine".into()));
        assert_eq!(side_and_core("HeadTop_End"), (None, "headtopend".into()));
        assert_eq!(side_and_core("Bip01"), (None, "".into()));
        assert_eq!(side_and_core("hand_r"), (Some(Side::R), "hand".into()));
    }

    #[test]
    fn two_bone_ik_reaches_the_target_and_keeps_the_bend_plane() {
        let h = Vec3::new(0.0, 1.0, 0.0);
        let k = Vec3::new(0.0, 0.55, 0.05);
        let a = Vec3::new(0.0, 0.1, 0.0);
        let target = Vec3::new(0.05, 0.2, 0.1);
        let (q1, q2) = two_bone(h, k, a, target);
        let knee = h + q1 * (k - h);
        let ankle = knee + q2 * (q1 * (a - k));
        assert!((ankle - target).length() < 1e-4, "{ankle:?}");
        // Bone lengths are kept.
        assert!(((knee - h).length() - (k - h).length()).abs() < 1e-5);
        // The knee still bends forward (+Z), as it did.
        let dir = (target - h).normalize();
        let off = (knee - h) - dir * (knee - h).dot(dir);
        assert!(off.z > 0.0, "{off:?}");
    }

    #[test]
    fn a_loop_cross_fade_meets_the_start_and_keeps_the_travel() {
        let n = 30;
        let mut clip = Clip {
            fps: 60.0,
            looping: true,
            joints: 1,
            rotations: (0..n)
                .map(|k| Quat::from_rotation_y(k as f32 * 0.1))
                .collect(),
            root_translation: (0..n)
                .map(|k| Vec3A::new(0.0, 0.0, k as f32 * 0.01))
                .collect(),
        };
        clip.blend_loop(5);
        assert_eq!(clip.frames(), 25);
        // Key 0 is nearly the old key 25, moved back by its travel; key 4 nearly the old 4.
        assert!(clip.rotations[0].angle_between(Quat::from_rotation_y(2.5)) < 0.2 * 2.4);
        assert!(clip.rotations[4].angle_between(Quat::from_rotation_y(0.4)) < 0.25);
        assert!((clip.root_translation[0].z - 0.0).abs() < 1e-6);
        assert!((clip.root_translation[4].z - 0.04).abs() < 1e-6);
    }
}
