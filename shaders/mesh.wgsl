// Lit meshes (skin, cloth): per-pixel Lambert + soft Blinn-Phong, hemispheric ambient.

struct Material {
    // rgb: base colour (linear), a: roughness.
    color: vec4<f32>,
    // x: use vertex colour, y: double sided, z: textured.
    flags: vec4<u32>,
};

@group(1) @binding(0) var<uniform> material: Material;
@group(1) @binding(1) var albedo_tex: texture_2d<f32>;
@group(1) @binding(2) var albedo_sampler: sampler;

struct VsIn {
    @location(0) position: vec4<f32>,
    @location(1) normal: vec4<f32>,
    @location(2) color: vec3<f32>,
    @location(3) uv: vec2<f32>,
    // Per instance: the rigid transform of this copy of the mesh.
    @location(4) m0: vec4<f32>,
    @location(5) m1: vec4<f32>,
    @location(6) m2: vec4<f32>,
    @location(7) m3: vec4<f32>,
};

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    @location(3) uv: vec2<f32>,
};

@vertex
fn vs_main(v: VsIn) -> VsOut {
    var out: VsOut;
    let model = mat4x4<f32>(v.m0, v.m1, v.m2, v.m3);
    out.world = (model * vec4<f32>(v.position.xyz, 1.0)).xyz;
    out.clip = frame.view_proj * vec4<f32>(out.world, 1.0);
    // Rigid: the rotation turns normals as it turns positions.
    out.normal = (model * vec4<f32>(v.normal.xyz, 0.0)).xyz;
    out.color = v.color;
    out.uv = v.uv;
    return out;
}

@fragment
fn fs_main(in: VsOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    var n = in.normal;
    let len2 = dot(n, n);
    // Degenerate normals (collapsed triangles) would produce NaNs; fall back to "up".
    n = select(vec3<f32>(0.0, 1.0, 0.0), n * inverseSqrt(len2), len2 > 1e-12);
    // Cloth is seen from both sides: light the inside with the flipped normal.
    if (material.flags.y != 0u && !front) {
        n = -n;
    }
    let v = normalize(frame.eye.xyz - in.world);
    // Sampled unconditionally: texture sampling must stay in uniform control flow.
    let texel = textureSample(albedo_tex, albedo_sampler, in.uv).rgb;
    let base = select(material.color.rgb, material.color.rgb * texel, material.flags.z != 0u);
    let albedo = select(base, in.color, material.flags.x != 0u);
    let roughness = clamp(material.color.a, 0.0, 1.0);
    let gloss = 1.0 - roughness;
    let shininess = mix(8.0, 96.0, gloss * gloss);
    // Normalised Blinn-Phong keeps highlight energy roughly constant across shininess.
    let spec_norm = (shininess + 8.0) / 25.13;

    var color = albedo * hemi_ambient(n);
    let nl = min(frame.counts.x, MAX_LIGHTS);
    for (var i = 0u; i < nl; i = i + 1u) {
        let l = frame.light_dir[i].xyz;
        let ndl = max(dot(n, l), 0.0);
        let h = normalize(l + v);
        let spec = pow(max(dot(n, h), 0.0), shininess) * spec_norm * 0.04 * gloss;
        color += frame.light_color[i].rgb * ndl * (albedo + vec3<f32>(spec));
    }
    // Faint sky-coloured rim so silhouettes separate from a dark background.
    let fres = pow(1.0 - clamp(dot(n, v), 0.0, 1.0), 4.0);
    color += frame.sky.rgb * fres * 0.25;
    return vec4<f32>(shoulder(color), 1.0);
}
