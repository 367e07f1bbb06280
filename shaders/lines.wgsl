// Overlay lines (springs, particle crosses, ellipsoid wireframes).

struct VsIn {
    @location(0) position: vec3<f32>,
    @location(1) color: vec4<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
};

@vertex
fn vs_main(v: VsIn) -> VsOut {
    // Pull lines 3 mm towards the eye: springs run along mesh edges and would
    // otherwise z-fight with the surface they lie on.
    let to_eye = frame.eye.xyz - v.position;
    let p = v.position + to_eye * (0.003 / max(length(to_eye), 1e-4));
    var out: VsOut;
    out.clip = frame.view_proj * vec4<f32>(p, 1.0);
    out.color = v.color;
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    return in.color;
}

// Occluded parts of the ellipsoid wireframe (depth test inverted): faint, so the
// proxies stay readable inside the skin without cluttering the view.
@fragment
fn fs_hidden(in: VsOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.color.rgb, in.color.a * 0.22);
}
