//! The viewer's orbit camera, with the conventions animators know from Blender: orbit about
//! a pivot, pan in the view plane, zoom towards the pivot, frame the character, and front,
//! side and top views in perspective or orthographic projection.

use glam::{Mat4, Vec3, Vec4};

use crate::render::{Camera, Projection};

/// Radians of orbit per pixel of mouse motion.
const ORBIT_PER_PIXEL: f32 = 0.008;
/// Pitch stays this far from straight up or down, so the view never flips over the pole.
const PITCH_LIMIT: f32 = std::f32::consts::FRAC_PI_2 - 1e-3;
/// Closest and farthest zoom, metres from the pivot.
const DISTANCE_RANGE: (f32, f32) = (0.05, 200.0);

/// A canned view direction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewPreset {
    /// Looking at the character's front (from +Z), numpad 1.
    Front,
    /// From behind (from −Z), Ctrl+numpad 1.
    Back,
    /// From the character's left-hand side of the screen (from +X), numpad 3.
    Right,
    /// From −X, Ctrl+numpad 3.
    Left,
    /// From above, numpad 7.
    Top,
    /// From below, Ctrl+numpad 7.
    Bottom,
}

/// Orbit camera: a pivot, a direction given by yaw and pitch, a distance and a lens.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    /// Point orbited about, metres (before any follow offset is added).
    pub pivot: Vec3,
    /// Rotation about +Y of the eye around the pivot, radians; 0 puts the eye on +Z.
    pub yaw: f32,
    /// Elevation of the eye above the pivot's horizontal plane, radians.
    pub pitch: f32,
    /// Eye to pivot, metres.
    pub distance: f32,
    /// Vertical field of view, degrees (perspective; orthographic keeps the same framing).
    pub fov_deg: f32,
    /// Orthographic instead of perspective.
    pub orthographic: bool,
}

impl OrbitCamera {
    /// The orbit camera that sees what `c` sees.
    pub fn from_camera(c: &Camera) -> Self {
        let d = c.eye - c.target;
        let distance = d.length().clamp(DISTANCE_RANGE.0, DISTANCE_RANGE.1);
        let pitch = if d.length() > 0.0 {
            (d.y / d.length()).clamp(-1.0, 1.0).asin()
        } else {
            0.0
        };
        Self {
            pivot: c.target,
            yaw: d.x.atan2(d.z),
            pitch: pitch.clamp(-PITCH_LIMIT, PITCH_LIMIT),
            distance,
            fov_deg: c.fov_y_deg,
            orthographic: matches!(c.projection, Projection::Orthographic { .. }),
        }
    }

    /// Unit vector from the pivot towards the eye.
    pub fn back(&self) -> Vec3 {
        Vec3::new(
            self.pitch.cos() * self.yaw.sin(),
            self.pitch.sin(),
            self.pitch.cos() * self.yaw.cos(),
        )
    }

    /// Screen-right and screen-up directions in world space.
    pub fn right_up(&self) -> (Vec3, Vec3) {
        let back = self.back();
        let right = Vec3::Y.cross(back).try_normalize().unwrap_or(Vec3::X);
        (right, back.cross(right))
    }

    /// Half the visible height at the pivot's depth, metres.
    pub fn half_height(&self) -> f32 {
        self.distance * (self.fov_deg.clamp(1.0, 179.0).to_radians() * 0.5).tan()
    }

    /// The render camera, with the pivot shifted by `offset` (a follow offset).
    pub fn camera(&self, offset: Vec3) -> Camera {
        let target = self.pivot + offset;
        Camera {
            eye: target + self.back() * self.distance,
            target,
            up: Vec3::Y,
            fov_y_deg: self.fov_deg,
            // Near and far scale with the distance so zooming far out or close in keeps depth
            // precision.
            near: (self.distance * 0.01).clamp(0.005, 0.5),
            far: (self.distance * 50.0).max(50.0),
            projection: if self.orthographic {
                Projection::Orthographic {
                    half_height: self.half_height(),
                }
            } else {
                Projection::Perspective
            },
        }
    }

    /// Orbits by a mouse motion in pixels: right drag turns the view right, down drag tilts
    /// it down (the eye rises), as in Blender.
    pub fn orbit(&mut self, dx: f32, dy: f32) {
        self.yaw -= dx * ORBIT_PER_PIXEL;
        self.pitch = (self.pitch + dy * ORBIT_PER_PIXEL).clamp(-PITCH_LIMIT, PITCH_LIMIT);
    }

    /// Pans by a mouse motion in pixels on a view `viewport_height` pixels tall, so the point
    /// at the pivot's depth stays under the cursor.
    pub fn pan(&mut self, dx: f32, dy: f32, viewport_height: f32) {
        let per_pixel = 2.0 * self.half_height() / viewport_height.max(1.0);
        let (right, up) = self.right_up();
        self.pivot += (-dx * right + dy * up) * per_pixel;
    }

    /// Zooms by wheel steps (positive is closer), 10% of the distance per step.
    pub fn zoom(&mut self, steps: f32) {
        self.distance =
            (self.distance * 0.9f32.powf(steps)).clamp(DISTANCE_RANGE.0, DISTANCE_RANGE.1);
    }

    /// Points at the centre of the box `min..max` and backs off until the box's bounding
    /// sphere fits the view vertically and horizontally (for a view of `aspect` width/height).
    pub fn frame(&mut self, min: Vec3, max: Vec3, aspect: f32) {
        if !(min.is_finite() && max.is_finite()) || min.cmpgt(max).any() {
            return;
        }
        self.pivot = (min + max) * 0.5;
        let radius = ((max - min).length() * 0.5).max(0.05);
        let half_v = (self.fov_deg.clamp(1.0, 179.0).to_radians() * 0.5).tan();
        let half = half_v * aspect.clamp(0.1, 10.0).min(1.0);
        // A sphere of radius r fits a cone of half-angle a at distance r / sin(a).
        let angle = half.atan();
        self.distance = (radius / angle.sin() * 1.05).clamp(DISTANCE_RANGE.0, DISTANCE_RANGE.1);
    }

    /// Looks along one of the axes, keeping pivot and distance.
    pub fn preset(&mut self, view: ViewPreset) {
        use std::f32::consts::{FRAC_PI_2, PI};
        let (yaw, pitch) = match view {
            ViewPreset::Front => (0.0, 0.0),
            ViewPreset::Back => (PI, 0.0),
            ViewPreset::Right => (FRAC_PI_2, 0.0),
            ViewPreset::Left => (-FRAC_PI_2, 0.0),
            ViewPreset::Top => (0.0, PITCH_LIMIT),
            ViewPreset::Bottom => (0.0, -PITCH_LIMIT),
        };
        self.yaw = yaw;
        self.pitch = pitch;
    }
}

/// The world-space ray through a point of the view (pixels from the top-left of a
/// `width`×`height` view): origin on the near plane and unit direction. `None` when the
/// camera matrix cannot be inverted.
pub fn view_ray(camera: &Camera, x: f32, y: f32, width: f32, height: f32) -> Option<(Vec3, Vec3)> {
    let w = width.max(1.0);
    let h = height.max(1.0);
    let vp: Mat4 = camera.view_proj(w / h);
    if vp.determinant().abs() < 1e-20 {
        return None;
    }
    let inv = vp.inverse();
    let ndc_x = 2.0 * x / w - 1.0;
    let ndc_y = 1.0 - 2.0 * y / h;
    let unproject = |z: f32| {
        let p = inv * Vec4::new(ndc_x, ndc_y, z, 1.0);
        (p.w.abs() > 1e-12).then(|| p.truncate() / p.w)
    };
    let near = unproject(0.0)?;
    let far = unproject(1.0)?;
    let dir = (far - near).try_normalize()?;
    Some((near, dir))
}

/// Where a world point lands in a `width`×`height` view, in pixels from the top-left, or
/// `None` when it is behind the camera.
pub fn project_point(camera: &Camera, p: Vec3, width: f32, height: f32) -> Option<(f32, f32)> {
    let clip = camera.view_proj(width.max(1.0) / height.max(1.0)) * p.extend(1.0);
    if clip.w <= 1e-6 {
        return None;
    }
    let ndc = clip.truncate() / clip.w;
    Some(((ndc.x + 1.0) * 0.5 * width, (1.0 - ndc.y) * 0.5 * height))
}
