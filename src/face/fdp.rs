//! MPEG-4 facial definition points (FDPs) and facial animation parameters (FAPs): the ids the
//! face model uses, which of them a speech track carries, and how low-level FAPs move them.
//!
//! Coordinates follow MPEG-4's face frame: +x is the face's own left, +y up, +z out of the
//! face (towards a viewer looking at it), metres.

/// A feature point id, `group.index` as MPEG-4 writes it (2.1 is group 2, index 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct FpId {
    /// Group: 2 chin and inner lips, 3 eyes, 4 brows, 5 cheeks, 8 outer lips, 9 nose,
    /// 10 ears, 11 hairline.
    pub group: u8,
    /// Index within the group, from 1.
    pub index: u8,
}

impl FpId {
    /// The id `group.index`.
    pub const fn new(group: u8, index: u8) -> Self {
        Self { group, index }
    }

    /// Parses `"2.1"`; `None` when it is not `group.index` with both parts numbers.
    pub fn parse(s: &str) -> Option<Self> {
        let (g, i) = s.trim().split_once('.')?;
        Some(Self::new(g.parse().ok()?, i.parse().ok()?))
    }
}

impl std::fmt::Display for FpId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.group, self.index)
    }
}

const fn fp(group: u8, index: u8) -> FpId {
    FpId::new(group, index)
}

/// The pupils, as a track carries them: the face's gaze (see [`eye_turn`]).
pub const PUPILS: [FpId; 2] = [fp(3, 5), fp(3, 6)];

/// FAPs 23–26 turn the eyeballs: yaw of the left and right eye, pitch of the left and
/// right, in units of 10⁻⁵ rad; positive yaw looks towards the face's left, positive pitch
/// looks down. Per pupil of [`PUPILS`]: its (yaw FAP, pitch FAP).
pub const EYEBALL_FAPS: [(u8, u8); 2] = [(23, 25), (24, 26)];

/// FAPs 48–50 turn the head on its joint: pitch (positive: the chin down), yaw (positive:
/// towards the face's left) and roll (positive: the top of the head towards the face's
/// right), in units of 10⁻⁵ rad.
pub const HEAD_FAPS: [u8; 3] = [48, 49, 50];

/// The head's turn in one FAP frame (FAPs 1–68, `None` where not given): yaw about +y, then
/// pitch about +x, then roll about +z, in the face's frame.
pub fn head_turn(frame: &[Option<i32>]) -> glam::Quat {
    let a = |fap: u8| fap_angle(frame, fap);
    glam::Quat::from_rotation_y(a(49))
        * glam::Quat::from_rotation_x(a(48))
        * glam::Quat::from_rotation_z(a(50))
}

/// An angle FAP's value in one frame (FAPs 1–68), radians (0 where not given): angle FAPs
/// are in units of 10⁻⁵ rad.
pub fn fap_angle(frame: &[Option<i32>], fap: u8) -> f32 {
    frame
        .get(usize::from(fap).saturating_sub(1))
        .copied()
        .flatten()
        .map_or(0.0, |v| v as f32 * 1e-5)
}

/// The eyeball's turn for a yaw and pitch (radians): about +y, then about +x.
pub fn eye_rotation(yaw: f32, pitch: f32) -> glam::Quat {
    glam::Quat::from_rotation_y(yaw) * glam::Quat::from_rotation_x(pitch)
}

/// How a pupil moves when its eyeball, of radius `r`, turns by `yaw` and `pitch`.
pub fn pupil_shift(yaw: f32, pitch: f32, r: f32) -> glam::Vec3 {
    eye_rotation(yaw, pitch) * glam::Vec3::Z * r - glam::Vec3::Z * r
}

/// The eyeball's turn that moves its pupil by `shift` (an eyeball of radius `r`): yaw from
/// the sideways shift, pitch from the vertical one, each within ±45°.
pub fn eye_turn(shift: glam::Vec3, r: f32) -> glam::Quat {
    let r = r.max(1e-4);
    let lim = std::f32::consts::FRAC_PI_4;
    // The pupil at r·(cos p sin y, −sin p, cos p cos y) less r·(0, 0, 1).
    let pitch = (-shift.y / r).clamp(-1.0, 1.0).asin().clamp(-lim, lim);
    let yaw = (shift.x / (r * pitch.cos()))
        .clamp(-1.0, 1.0)
        .asin()
        .clamp(-lim, lim);
    eye_rotation(yaw, pitch)
}

/// The 64 feature points the face model defines, with what each marks.
pub const FEATURE_POINTS: [(FpId, &str); 64] = [
    (fp(2, 1), "bottom of the chin"),
    (fp(2, 2), "middle of the upper inner lip"),
    (fp(2, 3), "middle of the lower inner lip"),
    (fp(2, 4), "left corner of the inner lip"),
    (fp(2, 5), "right corner of the inner lip"),
    (fp(2, 6), "upper inner lip, left of middle"),
    (fp(2, 7), "upper inner lip, right of middle"),
    (fp(2, 8), "lower inner lip, left of middle"),
    (fp(2, 9), "lower inner lip, right of middle"),
    (fp(2, 10), "chin boss"),
    (fp(2, 11), "left of the chin"),
    (fp(2, 12), "right of the chin"),
    (fp(2, 13), "left jaw angle"),
    (fp(2, 14), "right jaw angle"),
    (fp(3, 1), "left upper eyelid"),
    (fp(3, 2), "right upper eyelid"),
    (fp(3, 3), "left lower eyelid"),
    (fp(3, 4), "right lower eyelid"),
    (fp(3, 5), "left pupil"),
    (fp(3, 6), "right pupil"),
    (fp(3, 7), "left eye, outer corner"),
    (fp(3, 8), "right eye, outer corner"),
    (fp(3, 9), "left lower eyelid, outer"),
    (fp(3, 10), "right lower eyelid, outer"),
    (fp(3, 11), "left eye, inner corner"),
    (fp(3, 12), "right eye, inner corner"),
    (fp(3, 13), "left upper eyelid, outer"),
    (fp(3, 14), "right upper eyelid, outer"),
    (fp(4, 1), "left eyebrow, inner"),
    (fp(4, 2), "right eyebrow, inner"),
    (fp(4, 3), "left eyebrow, middle"),
    (fp(4, 4), "right eyebrow, middle"),
    (fp(4, 5), "left eyebrow, outer"),
    (fp(4, 6), "right eyebrow, outer"),
    (fp(5, 1), "left cheek"),
    (fp(5, 2), "right cheek"),
    (fp(5, 3), "left cheekbone"),
    (fp(5, 4), "right cheekbone"),
    (fp(8, 1), "middle of the upper outer lip"),
    (fp(8, 2), "middle of the lower outer lip"),
    (fp(8, 3), "left corner of the outer lip"),
    (fp(8, 4), "right corner of the outer lip"),
    (fp(8, 5), "upper outer lip, left of middle"),
    (fp(8, 6), "upper outer lip, right of middle"),
    (fp(8, 7), "lower outer lip, left of middle"),
    (fp(8, 8), "lower outer lip, right of middle"),
    (fp(8, 9), "left peak of the upper lip"),
    (fp(8, 10), "right peak of the upper lip"),
    (fp(9, 1), "left nostril wing"),
    (fp(9, 2), "right nostril wing"),
    (fp(9, 3), "nose tip"),
    (fp(9, 4), "left nostril, bottom"),
    (fp(9, 5), "right nostril, bottom"),
    (fp(9, 12), "top of the nose bridge"),
    (fp(9, 13), "left side of the nose bridge"),
    (fp(9, 14), "right side of the nose bridge"),
    (fp(9, 15), "below the nose (subnasale)"),
    (fp(10, 1), "left ear, top"),
    (fp(10, 2), "right ear, top"),
    (fp(10, 3), "left ear, lobe"),
    (fp(10, 4), "right ear, lobe"),
    (fp(11, 1), "middle of the hairline"),
    (fp(11, 2), "left of the hairline"),
    (fp(11, 3), "right of the hairline"),
];

/// The 27 points a speech track carries, as in the paper's stereo tracking: the lips, the
/// chin, the eyelids, the brows, the cheeks and the point below the nose (the jaw's
/// reference).
pub const TRACKED: [FpId; 27] = [
    fp(2, 1),
    fp(2, 2),
    fp(2, 3),
    fp(2, 4),
    fp(2, 5),
    fp(2, 6),
    fp(2, 7),
    fp(2, 8),
    fp(2, 9),
    fp(2, 10),
    fp(3, 1),
    fp(3, 2),
    fp(3, 3),
    fp(3, 4),
    fp(4, 1),
    fp(4, 2),
    fp(4, 3),
    fp(4, 4),
    fp(4, 5),
    fp(4, 6),
    fp(5, 1),
    fp(5, 2),
    fp(8, 1),
    fp(8, 2),
    fp(8, 3),
    fp(8, 4),
    fp(9, 15),
];

/// Points on the upper lip alone; the corners ([`LIP_CORNERS`]) belong to both lips.
pub const UPPER_LIP_POINTS: [FpId; 8] = [
    fp(2, 2),
    fp(2, 6),
    fp(2, 7),
    fp(8, 1),
    fp(8, 5),
    fp(8, 6),
    fp(8, 9),
    fp(8, 10),
];
/// Points on the lower lip alone.
pub const LOWER_LIP_POINTS: [FpId; 6] =
    [fp(2, 3), fp(2, 8), fp(2, 9), fp(8, 2), fp(8, 7), fp(8, 8)];
/// The lips' corners, inner and outer.
pub const LIP_CORNERS: [FpId; 4] = [fp(2, 4), fp(2, 5), fp(8, 3), fp(8, 4)];
const LEFT_UPPER_LID: [FpId; 2] = [fp(3, 1), fp(3, 13)];
const RIGHT_UPPER_LID: [FpId; 2] = [fp(3, 2), fp(3, 14)];
const LEFT_LOWER_LID: [FpId; 2] = [fp(3, 3), fp(3, 9)];
const RIGHT_LOWER_LID: [FpId; 2] = [fp(3, 4), fp(3, 10)];
const LEFT_EYE_CORNERS: [FpId; 2] = [fp(3, 7), fp(3, 11)];
const RIGHT_EYE_CORNERS: [FpId; 2] = [fp(3, 8), fp(3, 12)];

/// What a vertex a face lists with point `id` (its `lips`, which hold the eyelids' edges
/// too) follows: the groups of points it blends, and the points that hold it where they
/// are when the track does not drive them (an eyelid's corners stay put while it blinks).
/// A lip vertex blends its own lip and the corners (a corner, both lips); an eyelid vertex
/// its lid. `None`: any other point, which is followed alone.
pub fn follow_group(id: FpId) -> Option<(&'static [&'static [FpId]], &'static [FpId])> {
    type Group = (&'static [&'static [FpId]], &'static [FpId]);
    const UPPER: Group = (&[&UPPER_LIP_POINTS, &LIP_CORNERS], &[]);
    const LOWER: Group = (&[&LOWER_LIP_POINTS, &LIP_CORNERS], &[]);
    const CORNER: Group = (&[&UPPER_LIP_POINTS, &LOWER_LIP_POINTS, &LIP_CORNERS], &[]);
    const LIDS: [([FpId; 2], [FpId; 2]); 4] = [
        (LEFT_UPPER_LID, LEFT_EYE_CORNERS),
        (RIGHT_UPPER_LID, RIGHT_EYE_CORNERS),
        (LEFT_LOWER_LID, LEFT_EYE_CORNERS),
        (RIGHT_LOWER_LID, RIGHT_EYE_CORNERS),
    ];
    const LID_GROUPS: [Group; 4] = [
        (&[&LIDS[0].0], &LIDS[0].1),
        (&[&LIDS[1].0], &LIDS[1].1),
        (&[&LIDS[2].0], &LIDS[2].1),
        (&[&LIDS[3].0], &LIDS[3].1),
    ];
    if UPPER_LIP_POINTS.contains(&id) {
        Some(UPPER)
    } else if LOWER_LIP_POINTS.contains(&id) {
        Some(LOWER)
    } else if LIP_CORNERS.contains(&id) {
        Some(CORNER)
    } else {
        LIDS.iter()
            .position(|(lid, _)| lid.contains(&id))
            .map(|k| LID_GROUPS[k])
    }
}

/// The point below the nose whose angle to the chin gives the jaw rotation.
pub const JAW_TOP: FpId = fp(9, 15);
/// The chin point of that angle.
pub const JAW_CHIN: FpId = fp(2, 1);

/// Whether `id` is one of the model's 64 feature points.
pub fn is_feature_point(id: FpId) -> bool {
    FEATURE_POINTS.iter().any(|(f, _)| *f == id)
}

/// Position of `id` in [`FEATURE_POINTS`].
pub fn fp_index(id: FpId) -> Option<usize> {
    FEATURE_POINTS.iter().position(|(f, _)| *f == id)
}

/// Facial animation parameter units, in metres (MPEG-4 defines each as 1/1024 of a distance
/// on the neutral face; angles are 1e-5 rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fapu {
    /// Eye separation / 1024.
    pub es: f32,
    /// Eye to nose separation / 1024.
    pub ens: f32,
    /// Mouth to nose separation / 1024.
    pub mns: f32,
    /// Mouth width / 1024.
    pub mw: f32,
    /// Iris diameter / 1024 (by convention the distance between the eyelids of an open eye).
    pub irisd: f32,
}

/// A FAP's unit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Unit {
    /// Eye separation.
    Es,
    /// Eye to nose.
    Ens,
    /// Mouth to nose.
    Mns,
    /// Mouth width.
    Mw,
    /// Iris diameter.
    Irisd,
}

impl Fapu {
    /// The eyeball's radius, metres: about the iris diameter (IRISD0, the eyelids' opening).
    pub fn eyeball_radius(&self) -> f32 {
        self.irisd * 1024.0
    }

    /// Metres per FAP unit.
    pub fn metres(&self, u: Unit) -> f32 {
        match u {
            Unit::Es => self.es,
            Unit::Ens => self.ens,
            Unit::Mns => self.mns,
            Unit::Mw => self.mw,
            Unit::Irisd => self.irisd,
        }
    }
}

/// How one low-level FAP moves one feature point: along `axis` (0 x, 1 y, 2 z) by
/// `sign × value × unit`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FapMotion {
    /// FAP number (3–68).
    pub fap: u8,
    /// The point it moves.
    pub point: FpId,
    /// 0 = x (left), 1 = y (up), 2 = z (forward).
    pub axis: usize,
    /// +1 or −1: the direction of a positive value.
    pub sign: f32,
    /// Its unit.
    pub unit: Unit,
}

const fn fm(fap: u8, point: FpId, axis: usize, sign: f32, unit: Unit) -> FapMotion {
    FapMotion {
        fap,
        point,
        axis,
        sign,
        unit,
    }
}

/// The low-level FAPs that move points this model animates (MPEG-4 FAP table: number,
/// point, direction of a positive value, unit). FAPs 1–2 (visemes and expressions), eyeball,
/// tongue, head and ear rotations move nothing the mask models and are read but ignored.
pub const FAP_MOTIONS: &[FapMotion] = &[
    fm(3, fp(2, 1), 1, -1.0, Unit::Mns),    // open_jaw
    fm(4, fp(2, 2), 1, -1.0, Unit::Mns),    // lower_t_midlip
    fm(5, fp(2, 3), 1, 1.0, Unit::Mns),     // raise_b_midlip
    fm(6, fp(2, 4), 0, 1.0, Unit::Mw),      // stretch_l_cornerlip
    fm(7, fp(2, 5), 0, -1.0, Unit::Mw),     // stretch_r_cornerlip
    fm(8, fp(2, 6), 1, -1.0, Unit::Mns),    // lower_t_lip_lm
    fm(9, fp(2, 7), 1, -1.0, Unit::Mns),    // lower_t_lip_rm
    fm(10, fp(2, 8), 1, 1.0, Unit::Mns),    // raise_b_lip_lm
    fm(11, fp(2, 9), 1, 1.0, Unit::Mns),    // raise_b_lip_rm
    fm(12, fp(2, 4), 1, 1.0, Unit::Mns),    // raise_l_cornerlip
    fm(13, fp(2, 5), 1, 1.0, Unit::Mns),    // raise_r_cornerlip
    fm(14, fp(2, 1), 2, 1.0, Unit::Mns),    // thrust_jaw
    fm(15, fp(2, 1), 0, -1.0, Unit::Mw),    // shift_jaw (to the right)
    fm(16, fp(2, 3), 2, 1.0, Unit::Mns),    // push_b_lip
    fm(17, fp(2, 2), 2, 1.0, Unit::Mns),    // push_t_lip
    fm(18, fp(2, 10), 1, 1.0, Unit::Mns),   // depress_chin
    fm(19, fp(3, 1), 1, -1.0, Unit::Irisd), // close_t_l_eyelid
    fm(20, fp(3, 2), 1, -1.0, Unit::Irisd), // close_t_r_eyelid
    fm(21, fp(3, 3), 1, 1.0, Unit::Irisd),  // close_b_l_eyelid
    fm(22, fp(3, 4), 1, 1.0, Unit::Irisd),  // close_b_r_eyelid
    fm(31, fp(4, 1), 1, 1.0, Unit::Ens),    // raise_l_i_eyebrow
    fm(32, fp(4, 2), 1, 1.0, Unit::Ens),    // raise_r_i_eyebrow
    fm(33, fp(4, 3), 1, 1.0, Unit::Ens),    // raise_l_m_eyebrow
    fm(34, fp(4, 4), 1, 1.0, Unit::Ens),    // raise_r_m_eyebrow
    fm(35, fp(4, 5), 1, 1.0, Unit::Ens),    // raise_l_o_eyebrow
    fm(36, fp(4, 6), 1, 1.0, Unit::Ens),    // raise_r_o_eyebrow
    fm(37, fp(4, 1), 0, -1.0, Unit::Es),    // squeeze_l_eyebrow
    fm(38, fp(4, 2), 0, 1.0, Unit::Es),     // squeeze_r_eyebrow
    fm(39, fp(5, 1), 0, 1.0, Unit::Es),     // puff_l_cheek
    fm(40, fp(5, 2), 0, -1.0, Unit::Es),    // puff_r_cheek
    fm(41, fp(5, 3), 1, 1.0, Unit::Ens),    // lift_l_cheek
    fm(42, fp(5, 4), 1, 1.0, Unit::Ens),    // lift_r_cheek
    fm(51, fp(8, 1), 1, -1.0, Unit::Mns),   // lower_t_midlip_o
    fm(52, fp(8, 2), 1, 1.0, Unit::Mns),    // raise_b_midlip_o
    fm(53, fp(8, 3), 0, 1.0, Unit::Mw),     // stretch_l_cornerlip_o
    fm(54, fp(8, 4), 0, -1.0, Unit::Mw),    // stretch_r_cornerlip_o
    fm(55, fp(8, 5), 1, -1.0, Unit::Mns),   // lower_t_lip_lm_o
    fm(56, fp(8, 6), 1, -1.0, Unit::Mns),   // lower_t_lip_rm_o
    fm(57, fp(8, 7), 1, 1.0, Unit::Mns),    // raise_b_lip_lm_o
    fm(58, fp(8, 8), 1, 1.0, Unit::Mns),    // raise_b_lip_rm_o
    fm(59, fp(8, 3), 1, 1.0, Unit::Mns),    // raise_l_cornerlip_o
    fm(60, fp(8, 4), 1, 1.0, Unit::Mns),    // raise_r_cornerlip_o
    fm(61, fp(9, 1), 0, 1.0, Unit::Ens),    // stretch_l_nose
    fm(62, fp(9, 2), 0, -1.0, Unit::Ens),   // stretch_r_nose
    fm(63, fp(9, 3), 1, 1.0, Unit::Ens),    // raise_nose
    fm(64, fp(9, 3), 0, -1.0, Unit::Ens),   // bend_nose (to the right)
];

/// Number of FAPs in a FAP file's mask line.
pub const FAP_COUNT: usize = 68;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pupil_shift_gives_back_its_eye_turn() {
        for (yaw, pitch) in [(0.3, -0.2), (-0.5, 0.4), (0.0, 0.0), (0.1, 0.7)] {
            let r = 0.012;
            let q = eye_turn(pupil_shift(yaw, pitch, r), r);
            let want = eye_rotation(yaw, pitch);
            for v in [glam::Vec3::X, glam::Vec3::Y, glam::Vec3::Z] {
                assert!((q * v - want * v).length() < 1e-4, "{yaw} {pitch}");
            }
        }
        // Past 45° it stops at 45°.
        let q = eye_turn(glam::Vec3::new(0.012, 0.0, 0.0), 0.012);
        assert!(((q * glam::Vec3::Z).x - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-5);
    }

    #[test]
    fn ids_are_unique_and_tracked_ones_exist() {
        for (k, (a, _)) in FEATURE_POINTS.iter().enumerate() {
            assert!(FEATURE_POINTS[k + 1..].iter().all(|(b, _)| b != a), "{a}");
        }
        for t in TRACKED {
            assert!(is_feature_point(t), "{t}");
        }
        for m in FAP_MOTIONS {
            assert!(is_feature_point(m.point), "FAP {}", m.fap);
        }
        assert_eq!(FpId::parse(" 9.15 "), Some(FpId::new(9, 15)));
        assert_eq!(FpId::parse("9"), None);
        assert_eq!(FpId::new(2, 10).to_string(), "2.10");
    }
}
