//! Allowed ranges of every physical value a file may give, checked while it is deserialised.
//!
//! A range check made after deserialising can only guess where the value was written; one
//! made inside `Deserialize` fails while the parser still stands on the value, so the error
//! carries the parser's own line and column. Each [`Limit`] is used in two places: the
//! `deserialize_with` function generated for it (files) and the `validate` methods (values
//! built in code or edited in the viewer), so both agree.

use glam::{Quat, Vec3};
use serde::de::Error as _;
use serde::{Deserialize, Deserializer};

/// An inclusive range of a scalar with its meaning and unit, for messages.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limit {
    /// Smallest allowed value.
    pub min: f64,
    /// Largest allowed value.
    pub max: f64,
    /// What the value is, with its unit ("a particle mass in kg").
    pub what: &'static str,
}

impl Limit {
    /// Whether `v` is finite and inside the range.
    pub fn contains(&self, v: f64) -> bool {
        v.is_finite() && v >= self.min && v <= self.max
    }

    /// The sentence that says what is allowed.
    pub fn expected(&self) -> String {
        format!(
            "expected {} from {} to {}",
            self.what,
            num(self.min),
            num(self.max)
        )
    }

    /// `Ok(v)` inside the range, else a message naming the value and the range.
    pub fn check(&self, v: f64) -> Result<(), String> {
        if self.contains(v) {
            Ok(())
        } else {
            Err(format!("{} is out of range: {}", num(v), self.expected()))
        }
    }
}

macro_rules! limits {
    ($( $(#[$doc:meta])* $name:ident = $min:expr, $max:expr, $what:expr; )*) => {
        $(
            $(#[$doc])*
            pub const $name: Limit = Limit { min: $min, max: $max, what: $what };
        )*
    };
}

limits! {
    /// Particle mass: a gram-scale cloth particle to a heavy skin node.
    PARTICLE_MASS = 1e-5, 10.0, "a particle mass in kg";
    /// Spring and pull stiffnesses.
    STIFFNESS = 0.0, 1e5, "a stiffness in N/m";
    /// Spring damping on the ends' relative velocity.
    SPRING_DAMPING = 0.0, 10.0, "a damping in N·s/m";
    /// Damping of the distance force along the ellipsoid normal.
    DISTANCE_DAMPING = 0.0, 10.0, "a damping in N·s/m";
    /// Change of a sticky particle's rest distance.
    REST_OFFSET = -0.1, 0.1, "an offset in metres";
    /// A fraction.
    FRACTION = 0.0, 1.0, "a fraction";
    /// Air drag of free particles.
    WIND_DRAG = 0.0, 1.0, "a drag coefficient in N·s/m";
    /// Velocity damping.
    DRAG = 0.0, 100.0, "a damping rate in 1/s";
    /// Collision inflation of the ellipsoids for one mesh.
    COLLISION_OFFSET = 0.0, 0.1, "an offset in metres";
    /// Gap kept from the layers beneath.
    LAYER_GAP = 0.0, 0.05, "a gap in metres";
    /// An areal density: tulle to leather for cloth, up to a layer of flesh for skin.
    AREAL_DENSITY = 0.005, 100.0, "an areal density in kg/m²";
    /// A cloth's stretch (membrane) stiffness.
    MEMBRANE_STIFFNESS = 0.0, 1e5, "a stretch stiffness in N/m";
    /// A spring's damping as a share of critical.
    DAMPING_RATIO = 0.0, 2.0, "a damping ratio (1 = critical)";
    /// A cloth's viscous stretch damping.
    MEMBRANE_DAMPING = 0.0, 100.0, "a stretch damping in N·s/m";
    /// A force per area and per metre of displacement (distance force, goal pulls).
    AREAL_STIFFNESS = 0.0, 1e7, "a stiffness per area in N/m³";
    /// A damping per area.
    AREAL_DAMPING = 0.0, 1e5, "a damping per area in N·s/m³";
    /// Layer order of a mesh.
    LAYER = 0.0, 64.0, "a layer number";
    /// Strain limit.
    MAX_STRETCH = 1.0, 10.0, "a stretch ratio (length / rest length)";
    /// The fixed frame step.
    FRAME_DT = 1e-4, 0.1, "a frame step in seconds";
    /// Settling frames before frame 1.
    SETTLE_FRAMES = 0.0, 600.0, "a number of settling frames";
    /// Strain-limiting passes per frame.
    CONSTRAINT_ITERATIONS = 0.0, 64.0, "a whole number of constraint passes";
    /// Substep counts.
    SUBSTEPS = 1.0, 4096.0, "a whole number of substeps";
    /// Each component of gravity.
    GRAVITY = -100.0, 100.0, "an acceleration component in m/s²";
    /// Each component of a direction vector (normalised on use).
    DIRECTION = -1e3, 1e3, "a direction component";
    /// Mean wind speed.
    WIND_SPEED = 0.0, 100.0, "a wind speed in m/s";
    /// Gust strength relative to the mean.
    GUST_AMPLITUDE = 0.0, 10.0, "a gust strength as a fraction of the wind speed";
    /// Gust frequency.
    GUST_FREQUENCY = 0.0, 100.0, "a frequency in Hz";
    /// A heading turn of an imported clip.
    YAW = -360.0, 360.0, "a turn in degrees";
    /// Metres per unit of a motion file.
    METRES_PER_UNIT = 1e-6, 1e3, "metres per unit";
    /// A time in a clip.
    CLIP_SECONDS = 0.0, 1e6, "a time in seconds";
    /// Frames a looping clip cross-fades over at its wrap.
    LOOP_BLEND = 0.0, 600.0, "a whole number of frames";
    /// Clip playback speed multiplier.
    PLAYBACK_SPEED = 1e-3, 100.0, "a playback speed multiplier";
    /// A mesh file's uniform scale at load.
    MESH_SCALE = 1e-4, 1e4, "a scale factor";
    /// A rotation angle about one axis.
    ANGLE_DEG = -360.0, 360.0, "an angle in degrees";
    /// A position in the world (camera, ellipsoid centre, face offset).
    POSITION = -1e4, 1e4, "a coordinate in metres";
    /// A joint's offset from its parent.
    JOINT_OFFSET = -100.0, 100.0, "a joint offset component in metres";
    /// An ellipsoid semi-axis.
    RADIUS = 1e-4, 10.0, "a semi-axis in metres";
    /// A quaternion component (normalised on use).
    QUAT_COMPONENT = -1e3, 1e3, "a quaternion component";
    /// A vertex coordinate in an OBJ file.
    OBJ_COORD = -1e4, 1e4, "a vertex coordinate in metres";
    /// A texture coordinate in an OBJ file (tiling allows values past 0..1).
    OBJ_UV = -1e4, 1e4, "a texture coordinate";
    /// A clip's key rate.
    KEY_RATE = 1.0, 1000.0, "a key rate in keys per second";
    /// A clip's root translation.
    ROOT_TRANSLATION = -1e4, 1e4, "a root translation component in metres";
    /// Vertical field of view.
    FOV = 1.0, 170.0, "a field of view in degrees";
    /// A light's intensity.
    LIGHT_INTENSITY = 0.0, 100.0, "a light intensity";
    /// A linear RGB channel of a light.
    LIGHT_CHANNEL = 0.0, 100.0, "a linear RGB channel";
    /// A linear RGB channel of a material or background.
    COLOR_CHANNEL = 0.0, 1.0, "a linear RGB channel";
    /// Image sides.
    IMAGE_SIDE = 1.0, 8192.0, "an image side in pixels";
}

/// The most vertices (and particles) one mesh or map may have: far above any garment or
/// body Drape is for, low enough that a count read from a file cannot ask for gigabytes.
pub const MAX_VERTICES: usize = 16 * 1024 * 1024;

/// A number as a person writes it: plain for everyday magnitudes, in exponent form for huge
/// or tiny ones (1e30, not thirty-one digits).
pub fn num(v: f64) -> String {
    let a = v.abs();
    let exp = v.is_finite() && a != 0.0 && !(1e-4..1e6).contains(&a);
    // Values read as f32 print with f32's shortest digits (0.3, not 0.30000001192092896).
    let single = v as f32;
    match (exp, single as f64 == v) {
        (true, true) => format!("{single:e}"),
        (true, false) => format!("{v:e}"),
        (false, true) => format!("{single}"),
        (false, false) => format!("{v}"),
    }
}

/// A `Vec3` every component of which is inside `limit`.
pub fn check_vec3(limit: &Limit, v: Vec3) -> Result<(), String> {
    for c in v.to_array() {
        if !limit.contains(c as f64) {
            return Err(format!(
                "({}, {}, {}) is out of range: {} in every component",
                num(v.x as f64),
                num(v.y as f64),
                num(v.z as f64),
                limit.expected()
            ));
        }
    }
    Ok(())
}

/// A direction: finite components in range, not (nearly) zero.
pub fn check_direction(v: Vec3) -> Result<(), String> {
    check_vec3(&DIRECTION, v)?;
    if v.length() < 1e-6 {
        return Err(format!(
            "({}, {}, {}) is not a direction: expected a non-zero vector",
            v.x, v.y, v.z
        ));
    }
    Ok(())
}

/// A rotation quaternion: finite components in range, not (nearly) zero.
pub fn check_quat(q: Quat) -> Result<(), String> {
    for c in q.to_array() {
        if !QUAT_COMPONENT.contains(c as f64) {
            return Err(format!(
                "quaternion ({}, {}, {}, {}) is out of range: {} in every component",
                q.x,
                q.y,
                q.z,
                q.w,
                QUAT_COMPONENT.expected()
            ));
        }
    }
    if q.length() < 1e-6 {
        return Err(
            "a zero quaternion is not a rotation: expected (x, y, z, w) of non-zero length".into(),
        );
    }
    Ok(())
}

/// `deserialize_with` functions, one per limit, for the field types files use.
pub mod de {
    use super::*;

    macro_rules! scalar_fns {
        ($( $fn_name:ident : $ty:ty => $limit:expr; )*) => {
            $(
                #[doc = concat!("Deserialises a `", stringify!($ty), "` inside [`", stringify!($limit), "`].")]
                pub fn $fn_name<'de, D: Deserializer<'de>>(d: D) -> Result<$ty, D::Error> {
                    let v = <$ty>::deserialize(d)?;
                    $limit.check(v as f64).map_err(D::Error::custom)?;
                    Ok(v)
                }
            )*
        };
    }

    scalar_fns! {
        particle_mass: f32 => PARTICLE_MASS;
        stiffness: f32 => STIFFNESS;
        spring_damping: f32 => SPRING_DAMPING;
        distance_damping: f32 => DISTANCE_DAMPING;
        rest_offset: f32 => REST_OFFSET;
        fraction: f32 => FRACTION;
        wind_drag: f32 => WIND_DRAG;
        drag: f32 => DRAG;
        collision_offset: f32 => COLLISION_OFFSET;
        layer_gap: f32 => LAYER_GAP;
        frame_dt: f32 => FRAME_DT;
        substeps: u32 => SUBSTEPS;
        settle_frames: u32 => SETTLE_FRAMES;
        constraint_iterations: u32 => CONSTRAINT_ITERATIONS;
        wind_speed: f32 => WIND_SPEED;
        gust_amplitude: f32 => GUST_AMPLITUDE;
        gust_frequency: f32 => GUST_FREQUENCY;
        playback_speed: f32 => PLAYBACK_SPEED;
        clip_seconds: f32 => CLIP_SECONDS;
        angle: f32 => ANGLE_DEG;
        metres_per_unit: f32 => METRES_PER_UNIT;
        key_rate: f32 => KEY_RATE;
        fov: f32 => FOV;
        light_intensity: f32 => LIGHT_INTENSITY;
        image_side: u32 => IMAGE_SIDE;
        mesh_scale: f32 => MESH_SCALE;
        areal_density: f32 => AREAL_DENSITY;
        membrane_stiffness: f32 => MEMBRANE_STIFFNESS;
        damping_ratio: f32 => DAMPING_RATIO;
        membrane_damping: f32 => MEMBRANE_DAMPING;
        areal_stiffness: f32 => AREAL_STIFFNESS;
        areal_damping: f32 => AREAL_DAMPING;
    }

    /// An optional strain limit inside [`MAX_STRETCH`].
    pub fn max_stretch<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f32>, D::Error> {
        let v = Option::<f32>::deserialize(d)?;
        if let Some(s) = v {
            MAX_STRETCH.check(s as f64).map_err(D::Error::custom)?;
        }
        Ok(v)
    }

    /// An optional rate inside [`KEY_RATE`].
    pub fn opt_key_rate<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f32>, D::Error> {
        let v = Option::<f32>::deserialize(d)?;
        if let Some(s) = v {
            KEY_RATE.check(s as f64).map_err(D::Error::custom)?;
        }
        Ok(v)
    }

    /// An optional heading turn inside [`YAW`].
    pub fn yaw<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f32>, D::Error> {
        let v = Option::<f32>::deserialize(d)?;
        if let Some(s) = v {
            YAW.check(s as f64).map_err(D::Error::custom)?;
        }
        Ok(v)
    }

    /// An optional cross-fade length inside [`LOOP_BLEND`].
    pub fn loop_blend<'de, D: Deserializer<'de>>(d: D) -> Result<Option<u32>, D::Error> {
        let v = Option::<u32>::deserialize(d)?;
        if let Some(s) = v {
            LOOP_BLEND.check(s as f64).map_err(D::Error::custom)?;
        }
        Ok(v)
    }

    /// An optional layer number inside [`LAYER`].
    pub fn layer<'de, D: Deserializer<'de>>(d: D) -> Result<Option<u32>, D::Error> {
        let v = Option::<u32>::deserialize(d)?;
        if let Some(s) = v {
            LAYER.check(s as f64).map_err(D::Error::custom)?;
        }
        Ok(v)
    }

    macro_rules! vec3_fns {
        ($( $fn_name:ident => $limit:expr; )*) => {
            $(
                #[doc = concat!("Deserialises a `Vec3` with every component inside [`", stringify!($limit), "`].")]
                pub fn $fn_name<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
                    let v = Vec3::deserialize(d)?;
                    check_vec3(&$limit, v).map_err(D::Error::custom)?;
                    Ok(v)
                }
            )*
        };
    }

    vec3_fns! {
        gravity => GRAVITY;
        position => POSITION;
        joint_offset => JOINT_OFFSET;
        radii => RADIUS;
        wind_direction => DIRECTION;
        angles_deg => ANGLE_DEG;
    }

    /// A non-zero direction.
    pub fn direction<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
        let v = Vec3::deserialize(d)?;
        check_direction(v).map_err(D::Error::custom)?;
        Ok(v)
    }

    /// A rotation quaternion.
    pub fn rotation<'de, D: Deserializer<'de>>(d: D) -> Result<Quat, D::Error> {
        let q = Quat::deserialize(d)?;
        check_quat(q).map_err(D::Error::custom)?;
        Ok(q)
    }

    /// An RGB colour with channels inside [`COLOR_CHANNEL`].
    pub fn color<'de, D: Deserializer<'de>>(d: D) -> Result<(f32, f32, f32), D::Error> {
        rgb(d, &COLOR_CHANNEL)
    }

    /// An RGB light colour with channels inside [`LIGHT_CHANNEL`].
    pub fn light_color<'de, D: Deserializer<'de>>(d: D) -> Result<(f32, f32, f32), D::Error> {
        rgb(d, &LIGHT_CHANNEL)
    }

    fn rgb<'de, D: Deserializer<'de>>(d: D, limit: &Limit) -> Result<(f32, f32, f32), D::Error> {
        let c = <(f32, f32, f32)>::deserialize(d)?;
        check_vec3(limit, Vec3::new(c.0, c.1, c.2)).map_err(D::Error::custom)?;
        Ok(c)
    }

    /// A vertex count no larger than [`MAX_VERTICES`].
    pub fn vertex_count<'de, D: Deserializer<'de>>(d: D) -> Result<usize, D::Error> {
        let v = u64::deserialize(d)?;
        if v > MAX_VERTICES as u64 {
            return Err(D::Error::custom(format!(
                "{v} vertices is out of range: expected at most {MAX_VERTICES}"
            )));
        }
        Ok(v as usize)
    }

    /// One root translation, checked where it is written.
    struct RootTranslation(Vec3);

    impl<'de> Deserialize<'de> for RootTranslation {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let v = Vec3::deserialize(d)?;
            check_vec3(&ROOT_TRANSLATION, v).map_err(D::Error::custom)?;
            Ok(Self(v))
        }
    }

    /// One key rotation, checked where it is written.
    struct KeyRotation(Quat);

    impl<'de> Deserialize<'de> for KeyRotation {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let q = Quat::deserialize(d)?;
            check_quat(q).map_err(D::Error::custom)?;
            Ok(Self(q))
        }
    }

    /// A clip's root translations, each inside [`ROOT_TRANSLATION`].
    pub fn root_translations<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec3>, D::Error> {
        let v = Vec::<RootTranslation>::deserialize(d)?;
        Ok(v.into_iter().map(|r| r.0).collect())
    }

    /// A clip's keys of rotations, each a valid quaternion.
    pub fn key_rotations<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Vec<Quat>>, D::Error> {
        let v = Vec::<Vec<KeyRotation>>::deserialize(d)?;
        Ok(v.into_iter()
            .map(|key| key.into_iter().map(|r| r.0).collect())
            .collect())
    }
}
