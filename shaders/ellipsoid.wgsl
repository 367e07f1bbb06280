// Transparent ellipsoid overlay: one instanced unit sphere per ellipsoid.

struct VsIn {
    @location(0) unit: vec3<f32>,
    // Per instance: the affine map unit sphere -> world (columns = semi-axes).
    @location(1) axis_x: vec3<f32>,
    @location(2) axis_y: vec3<f32>,
    @location(3) axis_z: vec3<f32>,
    @location(4) center: vec3<f32>,
    // Per instance: inverse-transpose of the axes, for normals.
    @location(5) nrm_x: vec3<f32>,
    @location(6) nrm_y: vec3<f32>,
    @location(7) nrm_z: vec3<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
};

@vertex
fn vs_main(v: VsIn) -> VsOut {
    let axes = mat3x3<f32>(v.axis_x, v.axis_y, v.axis_z);
    let nrm = mat3x3<f32>(v.nrm_x, v.nrm_y, v.nrm_z);
    var out: VsOut;
    out.world = v.center + axes * v.unit;
    out.normal = nrm * v.unit;
    out.clip = frame.view_proj * vec4<f32>(out.world, 1.0);
    return out;
}

const TINT: vec3<f32> = vec3<f32>(0.10, 0.55, 0.85);

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let n = normalize(in.normal);
    let v = normalize(frame.eye.xyz - in.world);
    var color = TINT * hemi_ambient(n) * 1.5;
    let nl = min(frame.counts.x, MAX_LIGHTS);
    for (var i = 0u; i < nl; i = i + 1u) {
        let l = frame.light_dir[i].xyz;
        let h = normalize(l + v);
        color += frame.light_color[i].rgb * (TINT * max(dot(n, l), 0.0) + vec3<f32>(0.25 * pow(max(dot(n, h), 0.0), 48.0)));
    }
    // Glass-like: more opaque at grazing angles so each ellipsoid's outline reads.
    let fres = pow(1.0 - clamp(dot(n, v), 0.0, 1.0), 2.0);
    let alpha = mix(0.30, 0.65, fres);
    return vec4<f32>(shoulder(color), alpha);
}
