// Shared declarations, prepended to every Drape shader (see src/render/pipelines.rs).
// Layouts must match `FrameUniform` / `EllipsoidGpu` in src/render/uniforms.rs.

const MAX_LIGHTS: u32 = 4u;
const MAX_ELLIPSOIDS: u32 = 32u;

struct EllipsoidGpu {
    // xyz: centre, w: mean radius (size used for soft shading falloffs).
    center: vec4<f32>,
    // Maps world offsets from the centre into the ellipsoid's unit-sphere space.
    inv_axes: mat3x3<f32>,
    // xyz: 1 / radius per local axis (for the distance approximation).
    inv_radii: vec4<f32>,
};

struct Frame {
    view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    background: vec4<f32>,
    sky: vec4<f32>,
    ground_bounce: vec4<f32>,
    // xyz: unit vector towards the light.
    light_dir: array<vec4<f32>, 4>,
    // rgb: colour * intensity.
    light_color: array<vec4<f32>, 4>,
    // x: light count, y: ellipsoid count.
    counts: vec4<u32>,
    // Bounding sphere of all ellipsoids: xyz centre, w radius.
    bounds: vec4<f32>,
    ellipsoids: array<EllipsoidGpu, 32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;

// Hemispheric ambient: sky from above, warm ground bounce from below.
fn hemi_ambient(n: vec3<f32>) -> vec3<f32> {
    let t = clamp(n.y * 0.5 + 0.5, 0.0, 1.0);
    return mix(frame.ground_bounce.rgb, frame.sky.rgb, t);
}

// Gentle highlight shoulder: identity below 0.7, then rolls off towards 1 so
// strong key lights desaturate skin highlights smoothly instead of clipping.
fn shoulder(c: vec3<f32>) -> vec3<f32> {
    let a = 0.7;
    let over = max(c - vec3<f32>(a), vec3<f32>(0.0));
    let rolled = vec3<f32>(a) + (1.0 - a) * (vec3<f32>(1.0) - exp(-over / (1.0 - a)));
    return select(c, rolled, c > vec3<f32>(a));
}
