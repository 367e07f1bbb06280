//! CPU mirrors of the WGSL uniform/vertex layouts (see `shaders/common.wgsl`).

use super::{EllipsoidDraw, FrameInput, Light};

/// Maximum lights the shaders evaluate.
pub(crate) const MAX_LIGHTS: usize = 4;
/// Maximum ellipsoids used for ground contact shading (uniform array size).
pub const MAX_SHADING_ELLIPSOIDS: usize = 32;

/// Sky colour of the hemispheric ambient (linear): a cool, dim blue.
const SKY: [f32; 3] = [0.20, 0.23, 0.28];
/// Ground bounce of the hemispheric ambient (linear): warm and darker than the sky.
const GROUND_BOUNCE: [f32; 3] = [0.09, 0.08, 0.07];

/// One ellipsoid as the ground shader sees it (`EllipsoidGpu` in WGSL).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct EllipsoidGpu {
    center: [f32; 4],
    /// mat3x3 columns, each padded to 16 bytes as WGSL uniform layout requires.
    inv_axes: [[f32; 4]; 3],
    inv_radii: [f32; 4],
}

/// Per-frame uniform block (`Frame` in WGSL).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct FrameUniform {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    background: [f32; 4],
    sky: [f32; 4],
    ground_bounce: [f32; 4],
    light_dir: [[f32; 4]; MAX_LIGHTS],
    light_color: [[f32; 4]; MAX_LIGHTS],
    counts: [u32; 4],
    /// Bounding sphere of all shading ellipsoids (xyz centre, w radius); lets
    /// the ground shader skip its per-ellipsoid loops far from the character.
    bounds: [f32; 4],
    ellipsoids: [EllipsoidGpu; MAX_SHADING_ELLIPSOIDS],
}

/// Per-mesh material uniform (`Material` in mesh.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct MaterialUniform {
    pub color: [f32; 4],
    pub flags: [u32; 4],
}

/// Per-instance data of the transparent ellipsoid pipeline.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct EllipsoidInstance {
    axes: [[f32; 3]; 3],
    center: [f32; 3],
    normal: [[f32; 3]; 3],
}

fn pad3(v: glam::Vec3, w: f32) -> [f32; 4] {
    [v.x, v.y, v.z, w]
}

impl FrameUniform {
    /// Fills the block from this frame's input.
    pub(crate) fn from_input(input: &FrameInput<'_>, aspect: f32) -> Self {
        let mut u: FrameUniform = bytemuck::Zeroable::zeroed();
        u.view_proj = input.camera.view_proj(aspect).to_cols_array_2d();
        u.eye = pad3(input.camera.eye, 1.0);
        let bg = input.settings.background;
        // w: how far the view reaches, as a multiple of a single character's (the ground's
        // size and fog scale with it, so a crowd seen from afar still stands on a floor).
        let reach = (input.camera.eye - input.camera.target).length() / 4.0;
        u.background = [bg[0], bg[1], bg[2], reach.clamp(1.0, 10.0)];
        u.sky = [SKY[0], SKY[1], SKY[2], 1.0];
        u.ground_bounce = [GROUND_BOUNCE[0], GROUND_BOUNCE[1], GROUND_BOUNCE[2], 1.0];

        let mut n_lights = 0;
        for light in input.lights.iter().filter_map(light_gpu).take(MAX_LIGHTS) {
            u.light_dir[n_lights] = light.0;
            u.light_color[n_lights] = light.1;
            n_lights += 1;
        }
        let mut n_ell = 0;
        let mut lo = glam::Vec3::splat(f32::INFINITY);
        let mut hi = glam::Vec3::splat(f32::NEG_INFINITY);
        for (e, gpu) in input
            .ellipsoids
            .iter()
            .filter_map(|e| ellipsoid_gpu(e).map(|g| (e, g)))
            .take(MAX_SHADING_ELLIPSOIDS)
        {
            u.ellipsoids[n_ell] = gpu;
            n_ell += 1;
            // World AABB half extent of an ellipsoid along axis i is |row i| of its axes.
            let t = e.axes.transpose();
            let half = glam::Vec3::new(t.x_axis.length(), t.y_axis.length(), t.z_axis.length());
            lo = lo.min(e.center - half);
            hi = hi.max(e.center + half);
        }
        if n_ell > 0 {
            u.bounds = pad3((lo + hi) * 0.5, (hi - lo).length() * 0.5);
        }
        // Both counts are bounded by the small array sizes above.
        u.counts = [n_lights as u32, n_ell as u32, 0, 0];
        u
    }
}

/// Normalised direction and premultiplied colour; `None` for a zero direction
/// (it cannot be normalised) so one bad light does not blacken the frame with NaNs.
fn light_gpu(light: &Light) -> Option<([f32; 4], [f32; 4])> {
    let d = light.direction.try_normalize()?;
    let c = light.color;
    let i = light.intensity.max(0.0);
    Some((pad3(d, 0.0), [c[0] * i, c[1] * i, c[2] * i, 1.0]))
}

/// Semi-axis lengths and the unit-sphere map; `None` for degenerate ellipsoids.
fn ellipsoid_gpu(e: &EllipsoidDraw) -> Option<EllipsoidGpu> {
    let radii = glam::Vec3::new(
        e.axes.x_axis.length(),
        e.axes.y_axis.length(),
        e.axes.z_axis.length(),
    );
    if radii.min_element() < 1e-5 || !e.center.is_finite() {
        return None;
    }
    let det = e.axes.determinant();
    if det.abs() < 1e-12 || !det.is_finite() {
        return None;
    }
    let inv = e.axes.inverse();
    // Geometric mean radius: equal-volume sphere, used for falloff widths.
    let size = (radii.x * radii.y * radii.z).cbrt();
    let cols = inv.to_cols_array_2d();
    Some(EllipsoidGpu {
        center: pad3(e.center, size),
        inv_axes: [
            [cols[0][0], cols[0][1], cols[0][2], 0.0],
            [cols[1][0], cols[1][1], cols[1][2], 0.0],
            [cols[2][0], cols[2][1], cols[2][2], 0.0],
        ],
        inv_radii: pad3(radii.recip(), 0.0),
    })
}

impl EllipsoidInstance {
    /// Instance data for one ellipsoid; `None` when its axes are singular.
    pub(crate) fn new(e: &EllipsoidDraw) -> Option<Self> {
        let det = e.axes.determinant();
        if det.abs() < 1e-12 || !det.is_finite() {
            return None;
        }
        let normal = e.axes.inverse().transpose();
        Some(Self {
            axes: [
                e.axes.x_axis.to_array(),
                e.axes.y_axis.to_array(),
                e.axes.z_axis.to_array(),
            ],
            center: e.center.to_array(),
            normal: [
                normal.x_axis.to_array(),
                normal.y_axis.to_array(),
                normal.z_axis.to_array(),
            ],
        })
    }
}
