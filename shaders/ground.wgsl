// Ground plane at y = 0: subtle checker + grid fading into the background, with
// contact shading (ambient occlusion) and a soft key-light shadow from the
// collision ellipsoids.

const GROUND_HALF: f32 = 20.0;

struct VsOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) vi: u32) -> VsOut {
    // Two CCW triangles (seen from above) without a vertex buffer.
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(-1.0, 1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(1.0, -1.0),
    );
    let c = corners[vi] * GROUND_HALF * frame.background.w;
    var out: VsOut;
    out.world = vec3<f32>(c.x, 0.0, c.y);
    out.clip = frame.view_proj * vec4<f32>(out.world, 1.0);
    return out;
}

// Box-filtered checker (no shimmering at grazing angles): +-1 pattern filtered over the pixel footprint.
fn filtered_checker(p: vec2<f32>, w: vec2<f32>) -> f32 {
    let fw = max(w, vec2<f32>(1e-4));
    let i = 2.0 * (abs(fract((p - 0.5 * fw) * 0.5) - 0.5) - abs(fract((p + 0.5 * fw) * 0.5) - 0.5)) / fw;
    return 0.5 - 0.5 * i.x * i.y;
}

// Anti-aliased grid line intensity (1 on a line, 0 away), lines of `width` world units.
fn grid_line(p: vec2<f32>, width: f32) -> f32 {
    let fw = max(fwidth(p), vec2<f32>(1e-5));
    let d = abs(fract(p - 0.5) - 0.5);
    let a = 1.0 - smoothstep(vec2<f32>(width * 0.5), vec2<f32>(width * 0.5) + fw * 1.5, d);
    // Fade lines once they are thinner than a pixel, instead of aliasing.
    let fade = 1.0 - smoothstep(0.02, 0.12, max(fw.x, fw.y));
    return max(a.x, a.y) * fade;
}

struct Shade {
    ao: f32,
    shadow: f32,
};

// Ambient occlusion of the ground point `p` by all ellipsoids.
fn ground_ao(p: vec3<f32>) -> f32 {
    var ao = 1.0;
    let ne = min(frame.counts.y, MAX_ELLIPSOIDS);
    for (var i = 0u; i < ne; i = i + 1u) {
        let e = frame.ellipsoids[i];
        let size = e.center.w;
        let off = p - e.center.xyz;
        let l = length(off);
        // Beyond ~8 sizes both terms below are under 2 %: skip the matrix work.
        if (l > size * 8.0 + 0.1) {
            continue;
        }
        let q = e.inv_axes * off;
        // Approximate distance to the ellipsoid surface (iq's bound): follows the
        // footprint of long, flat ellipsoids such as feet much better than a sphere.
        let k0 = length(q);
        let k1 = max(length(q * e.inv_radii.xyz), 1e-6);
        let dist = max(k0 * (k0 - 1.0) / k1, 0.0);
        // Near-field contact term: dark right under/next to the surface.
        let reach = 1.2 * size + 0.04;
        let contact = 1.0 - smoothstep(0.0, reach, dist);
        // Far-field term: cosine-weighted solid angle of an equal-volume sphere,
        // gives the faint wide shadow under the body.
        let height = max(-off.y, 0.0);
        let far = (height / max(l, 1e-4)) * (size * size) / max(l * l, 1e-6);
        let occ = clamp(max(contact * contact * 0.9, far), 0.0, 0.92);
        ao *= 1.0 - occ;
    }
    return ao;
}

// Soft shadow of the ellipsoids along the key light direction `l` (unit, l.y > 0).
fn ground_shadow(p: vec3<f32>, l: vec3<f32>) -> f32 {
    var shadow = 1.0;
    let ne = min(frame.counts.y, MAX_ELLIPSOIDS);
    for (var i = 0u; i < ne; i = i + 1u) {
        let e = frame.ellipsoids[i];
        let size = e.center.w;
        let q = e.inv_axes * (p - e.center.xyz);
        // Closest approach of the ray p + t * l to the ellipsoid, in its
        // unit-sphere space; a miss distance under 1 means the ray hits.
        let dq = e.inv_axes * l;
        let t = -dot(q, dq) / max(dot(dq, dq), 1e-8);
        if (t <= 0.0) {
            continue;
        }
        let m = length(q + dq * t);
        // Penumbra widens with distance to the occluder (area light look).
        let w = clamp((0.02 + 0.06 * t) / max(size, 1e-3), 0.08, 0.9);
        let s = 1.0 - smoothstep(1.0 - w, 1.0 + w, m);
        shadow *= 1.0 - 0.75 * s;
    }
    return shadow;
}

fn contact_shading(p: vec3<f32>, key_dir: vec3<f32>, has_key: bool) -> Shade {
    var out = Shade(1.0, 1.0);
    if (frame.counts.y == 0u) {
        return out;
    }
    // Whole-character early outs against the bounding sphere: most ground
    // pixels are far from the character and its shadow, and neighbouring
    // pixels take the same branch, so this is cheap even on SIMD rasterisers.
    let bc = frame.bounds.xyz;
    let br = frame.bounds.w;
    if (length(p - bc) < br * 1.6 + 0.3) {
        out.ao = ground_ao(p);
    }
    if (has_key) {
        let t = dot(bc - p, key_dir);
        let miss = length(bc - p - key_dir * t);
        if (t > 0.0 && miss < br * 1.2 + 0.1 + 0.06 * t) {
            out.shadow = ground_shadow(p, key_dir);
        }
    }
    return out;
}

@fragment
fn fs_main(in: VsOut) -> @location(0) vec4<f32> {
    let p = in.world;
    let xz = p.xz;
    // Checker of 0.5 m tiles plus 1 m grid lines: low contrast so the character reads first.
    let checker = filtered_checker(xz * 2.0, fwidth(xz * 2.0));
    let line = grid_line(xz, 0.01);
    let dist_eye = length(frame.eye.xyz - p);
    let s = frame.background.w;
    let detail = 1.0 - smoothstep(5.0 * s, 16.0 * s, dist_eye);
    var albedo = vec3<f32>(0.105, 0.105, 0.11);
    albedo *= 1.0 + (checker - 0.5) * 0.12 * detail;
    albedo *= 1.0 + line * 0.35 * detail;

    let nl = min(frame.counts.x, MAX_LIGHTS);
    let has_key = nl > 0u && frame.light_dir[0].y > 0.02;
    let key = select(vec3<f32>(0.0, 1.0, 0.0), frame.light_dir[0].xyz, nl > 0u);
    let shade = contact_shading(p, key, has_key);

    let up = vec3<f32>(0.0, 1.0, 0.0);
    var color = albedo * hemi_ambient(up) * shade.ao;
    // Contact darkening also applies to direct light: it stands in for the
    // shadow the body casts for light coming from all around.
    let direct_ao = mix(1.0, shade.ao, 0.8);
    for (var i = 0u; i < nl; i = i + 1u) {
        let ndl = max(frame.light_dir[i].y, 0.0);
        // Only the key light (index 0) casts the ellipsoid shadow; fill lights are soft anyway.
        let vis = select(direct_ao, shade.shadow * direct_ao, i == 0u);
        color += albedo * frame.light_color[i].rgb * ndl * vis;
    }
    // Fade into the background with distance and towards the plane's edge, so
    // the floor reads as an infinite studio floor without a visible border.
    let edge = smoothstep(GROUND_HALF * s * 0.4, GROUND_HALF * s * 0.95, length(xz));
    let fog = max(edge, smoothstep(3.5 * s, 14.0 * s, dist_eye));
    color = mix(shoulder(color), frame.background.rgb, fog);
    return vec4<f32>(color, 1.0);
}
