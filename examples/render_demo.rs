//! Renders a synthetic figure (capsule body, cloth top, double-sided skirt) with
//! the ellipsoid overlays, springs and particle crosses, and writes PNGs:
//!
//! - `/tmp/render_demo.png`: wireframe ellipsoids, skirt springs, hem particles
//! - `/tmp/render_demo_transparent.png`: skin hidden, transparent ellipsoids
//! - `/tmp/render_demo_feet.png`: close-up of the contact shadow
//! - `/tmp/render_demo_sheet.png`: contact sheet of a camera orbit
//!
//! It also prints the per-frame render time. Run: `cargo run --example render_demo`.

use std::time::Instant;

use anyhow::Context;
use drape::gpu::GpuContext;
use drape::render::{
    image_compare, push_particle_crosses, push_spring_lines, Camera, EllipsoidDraw, EllipsoidStyle,
    FrameInput, Light, LineVertex, MeshFrame, MeshStatic, Offscreen, RenderSettings, Renderer,
};
use glam::{Mat3, Quat, Vec3, Vec3A};

const WIDTH: u32 = 960;
const HEIGHT: u32 = 540;

/// Triangle mesh under construction.
#[derive(Default)]
struct Mesh {
    positions: Vec<Vec3A>,
    normals: Vec<Vec3A>,
    indices: Vec<u32>,
}

impl Mesh {
    /// Adds a triangle, wound counter-clockwise around `outward`.
    fn tri(&mut self, t: [u32; 3], outward: Vec3A) {
        let p = t.map(|i| self.positions[i as usize]);
        let n = (p[1] - p[0]).cross(p[2] - p[0]);
        if n.length_squared() < 1e-14 {
            return;
        }
        if n.dot(outward) >= 0.0 {
            self.indices.extend_from_slice(&t);
        } else {
            self.indices.extend_from_slice(&[t[0], t[2], t[1]]);
        }
    }

    /// Grid of (rows + 1) x (cols + 1) vertices from `f(u, v) -> (position, normal)`,
    /// u, v in 0..=1, triangulated with faces wound around the normal.
    fn grid(&mut self, rows: u32, cols: u32, f: impl Fn(f32, f32) -> (Vec3, Vec3)) -> u32 {
        let base = self.positions.len() as u32;
        for i in 0..=rows {
            for j in 0..=cols {
                let (p, n) = f(i as f32 / rows as f32, j as f32 / cols as f32);
                self.positions.push(p.into());
                self.normals.push(n.normalize_or_zero().into());
            }
        }
        let row = cols + 1;
        for i in 0..rows {
            for j in 0..cols {
                let a = base + i * row + j;
                let b = a + row;
                for t in [[a, b, a + 1], [a + 1, b, b + 1]] {
                    let out = t.iter().map(|&k| self.normals[k as usize]).sum::<Vec3A>();
                    self.tri(t, out);
                }
            }
        }
        base
    }

    /// Capsule from `a` to `b` of radius `r`: a UV sphere whose halves are pushed apart.
    fn capsule(&mut self, a: Vec3, b: Vec3, r: f32) {
        let axis = (b - a).normalize_or(Vec3::Y);
        let half = (b - a).length() * 0.5;
        let mid = (a + b) * 0.5;
        let rot = Quat::from_rotation_arc(Vec3::Y, axis);
        self.grid(24, 32, |u, v| {
            let theta = std::f32::consts::PI * u;
            let phi = std::f32::consts::TAU * v;
            let n = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            );
            let shift = if n.y >= 0.0 { half } else { -half };
            let local = n * r + Vec3::Y * shift;
            (mid + rot * local, rot * n)
        });
    }

    /// Ellipsoid shell (for the top) of the given centre and radii.
    fn ellipsoid(&mut self, c: Vec3, radii: Vec3, y_range: (f32, f32)) {
        self.grid(20, 40, |u, v| {
            let theta = std::f32::consts::PI * (y_range.0 + (y_range.1 - y_range.0) * u);
            let phi = std::f32::consts::TAU * v;
            let s = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            );
            (c + s * radii, s / radii)
        });
    }
}

/// Skirt: flared, folded open cylinder. Returns the mesh and its grid size.
fn skirt() -> (Mesh, u32, u32) {
    let (rows, cols) = (14u32, 64u32);
    let mut m = Mesh::default();
    let surface = |u: f32, v: f32| {
        let phi = std::f32::consts::TAU * v;
        let y = 1.02 - 0.47 * u;
        // Folds grow towards the hem, like fabric hanging from a gathered waist.
        let r = 0.165 + 0.17 * u.powf(1.3) + 0.022 * u * (phi * 9.0).sin();
        Vec3::new(r * phi.cos(), y, r * phi.sin() * 0.8)
    };
    m.grid(rows, cols, |u, v| {
        let p = surface(u, v);
        let eps = 1e-3;
        let du = surface((u + eps).min(1.0), v) - surface((u - eps).max(0.0), v);
        let dv = surface(u, v + eps) - surface(u, v - eps);
        let mut n = du.cross(dv);
        // Point the normal outwards (away from the skirt axis).
        if n.dot(Vec3::new(p.x, 0.0, p.z)) < 0.0 {
            n = -n;
        }
        (p, n)
    });
    (m, rows, cols)
}

/// Collision proxies for the figure.
fn ellipsoids() -> Vec<EllipsoidDraw> {
    let e = |c: [f32; 3], r: [f32; 3], rot: Quat| EllipsoidDraw {
        center: Vec3::from(c),
        axes: Mat3::from_quat(rot) * Mat3::from_diagonal(Vec3::from(r)),
    };
    let id = Quat::IDENTITY;
    let mut v = vec![
        e([0.0, 1.63, 0.0], [0.085, 0.11, 0.095], id),
        e([0.0, 1.48, 0.0], [0.05, 0.06, 0.05], id),
        e([0.0, 1.30, 0.0], [0.16, 0.17, 0.10], id),
        e([0.0, 1.08, 0.0], [0.14, 0.10, 0.095], id),
        e([0.0, 0.95, 0.0], [0.16, 0.09, 0.10], id),
    ];
    for s in [-1.0f32, 1.0] {
        let out = Quat::from_rotation_z(s * 0.10);
        v.push(e([s * 0.085, 0.70, 0.0], [0.072, 0.21, 0.075], id));
        v.push(e([s * 0.09, 0.29, 0.0], [0.052, 0.20, 0.055], id));
        v.push(e([s * 0.09, 0.04, 0.05], [0.048, 0.04, 0.115], id));
        v.push(e([s * 0.215, 1.26, 0.0], [0.048, 0.15, 0.05], out));
        v.push(e([s * 0.255, 0.98, 0.02], [0.040, 0.13, 0.042], out));
        v.push(e([s * 0.275, 0.80, 0.03], [0.030, 0.055, 0.045], out));
    }
    v
}

/// Skin as capsules roughly following the proxies.
fn body() -> Mesh {
    let mut m = Mesh::default();
    let c =
        |m: &mut Mesh, a: [f32; 3], b: [f32; 3], r: f32| m.capsule(Vec3::from(a), Vec3::from(b), r);
    c(&mut m, [0.0, 1.58, 0.0], [0.0, 1.68, 0.0], 0.092);
    c(&mut m, [0.0, 1.44, 0.0], [0.0, 1.52, 0.0], 0.05);
    for s in [-1.0f32, 1.0] {
        c(&mut m, [s * 0.085, 0.88, 0.0], [s * 0.09, 0.52, 0.0], 0.07);
        c(&mut m, [s * 0.09, 0.48, 0.0], [s * 0.09, 0.12, 0.0], 0.052);
        c(
            &mut m,
            [s * 0.09, 0.045, -0.02],
            [s * 0.09, 0.045, 0.14],
            0.042,
        );
        c(
            &mut m,
            [s * 0.20, 1.39, 0.0],
            [s * 0.235, 1.12, 0.01],
            0.046,
        );
        c(
            &mut m,
            [s * 0.24, 1.09, 0.01],
            [s * 0.27, 0.86, 0.03],
            0.038,
        );
        c(
            &mut m,
            [s * 0.273, 0.82, 0.03],
            [s * 0.279, 0.76, 0.035],
            0.034,
        );
    }
    m
}

/// Cloth top: a sleeveless shell over the torso.
fn top() -> Mesh {
    let mut m = Mesh::default();
    m.ellipsoid(
        Vec3::new(0.0, 1.22, 0.0),
        Vec3::new(0.175, 0.26, 0.115),
        (0.08, 0.75),
    );
    m
}

fn main() -> anyhow::Result<()> {
    let ctx = GpuContext::headless().context("creating headless GPU context")?;
    println!("adapter: {}", ctx.describe());

    let body = body();
    let top = top();
    let (skirt, rows, cols) = skirt();
    let meshes = [&body, &top, &skirt];
    let statics = [
        MeshStatic {
            name: "body",
            indices: &body.indices,
            vertex_count: body.positions.len() as u32,
            color: [0.52, 0.32, 0.23],
            double_sided: false,
            roughness: 0.55,
            uvs: None,
            texture: None,
        },
        MeshStatic {
            name: "top",
            indices: &top.indices,
            vertex_count: top.positions.len() as u32,
            color: [0.10, 0.20, 0.38],
            double_sided: true,
            roughness: 0.8,
            uvs: None,
            texture: None,
        },
        MeshStatic {
            name: "skirt",
            indices: &skirt.indices,
            vertex_count: skirt.positions.len() as u32,
            color: [0.34, 0.035, 0.045],
            double_sided: true,
            roughness: 0.7,
            uvs: None,
            texture: None,
        },
    ];
    let ellipsoids = ellipsoids();

    // Springs along the skirt grid, and crosses on the hem particles.
    let idx = |i: u32, j: u32| i * (cols + 1) + j;
    let mut springs = Vec::new();
    for i in 0..=rows {
        for j in 0..=cols {
            if j < cols {
                springs.push([idx(i, j), idx(i, j + 1)]);
            }
            if i < rows {
                springs.push([idx(i, j), idx(i + 1, j)]);
            }
        }
    }
    let mut lines: Vec<LineVertex> = Vec::new();
    push_spring_lines(
        &skirt.positions,
        &springs,
        [1.0, 0.85, 0.3, 0.22],
        &mut lines,
    );
    let hem = &skirt.positions[idx(rows, 0) as usize..];
    push_particle_crosses(hem, &[[1.0, 0.95, 0.5, 1.0]], 0.012, &mut lines);

    let lights = [
        Light {
            direction: Vec3::new(0.55, 1.0, 0.65),
            color: [1.0, 0.95, 0.88],
            intensity: 2.0,
        },
        Light {
            direction: Vec3::new(-0.8, 0.35, 0.4),
            color: [0.55, 0.65, 0.85],
            intensity: 0.45,
        },
        Light {
            direction: Vec3::new(-0.2, 0.6, -1.0),
            color: [0.9, 0.9, 1.0],
            intensity: 0.7,
        },
    ];
    let camera = Camera {
        eye: Vec3::new(1.5, 1.45, 3.4),
        target: Vec3::new(0.0, 0.88, 0.0),
        up: Vec3::Y,
        fov_y_deg: 36.0,
        near: 0.05,
        far: 100.0,
        projection: Default::default(),
    };
    let frames_for = |visible: [bool; 3]| -> Vec<MeshFrame<'_>> {
        meshes
            .iter()
            .zip(visible)
            .map(|(m, visible)| MeshFrame {
                positions: &m.positions,
                normals: &m.normals,
                visible,
                vertex_colors: None,
                instances: &[],
            })
            .collect()
    };

    // `DRAPE_SAMPLES=1` renders without MSAA (to compare cost and look).
    let samples = std::env::var("DRAPE_SAMPLES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4);
    let mut renderer = Renderer::new(&ctx.device, Offscreen::format(), samples, &statics);
    let mut offscreen = Offscreen::new(&ctx, WIDTH, HEIGHT);

    // Main image: everything, wireframe proxies.
    let wire_settings = RenderSettings {
        background: [0.045, 0.05, 0.06],
        // `DRAPE_NO_GROUND=1` drops the ground plane (to measure its cost).
        ground: std::env::var_os("DRAPE_NO_GROUND").is_none(),
        ellipsoids: EllipsoidStyle::Wireframe,
    };
    let all = frames_for([true, true, true]);
    let input = FrameInput {
        camera,
        lights: &lights,
        meshes: &all,
        ellipsoids: &ellipsoids,
        lines: &lines,
        settings: &wire_settings,
    };
    let img = offscreen.render(&ctx, &mut renderer, &input)?;
    img.save("/tmp/render_demo.png")?;

    // Transparent proxies: skin hidden so they are visible, cloth kept.
    let glass_settings = RenderSettings {
        ellipsoids: EllipsoidStyle::Transparent,
        ..wire_settings.clone()
    };
    let clothes_only = frames_for([false, true, true]);
    let glass_input = FrameInput {
        meshes: &clothes_only,
        lines: &[],
        settings: &glass_settings,
        ..input
    };
    offscreen
        .render(&ctx, &mut renderer, &glass_input)?
        .save("/tmp/render_demo_transparent.png")?;

    // Close-up of the feet: judges the contact shadow.
    let feet_input = FrameInput {
        camera: Camera {
            eye: Vec3::new(0.55, 0.45, 1.1),
            target: Vec3::new(0.0, 0.1, 0.0),
            ..camera
        },
        lines: &[],
        settings: &RenderSettings {
            ellipsoids: EllipsoidStyle::Hidden,
            ..wire_settings.clone()
        },
        ..input
    };
    offscreen
        .render(&ctx, &mut renderer, &feet_input)?
        .save("/tmp/render_demo_feet.png")?;

    // Orbit for the contact sheet, timing each frame (render + readback).
    let plain = RenderSettings {
        ellipsoids: EllipsoidStyle::Hidden,
        ..wire_settings.clone()
    };
    let mut sheet_frames = Vec::new();
    let mut with_readback = Vec::new();
    let n = 12;
    for k in 0..n {
        let a = std::f32::consts::TAU * k as f32 / n as f32;
        let eye = Vec3::new(3.7 * a.sin(), 1.45, 3.7 * a.cos());
        let orbit = FrameInput {
            camera: Camera { eye, ..camera },
            lines: &[],
            settings: &plain,
            ..input
        };
        let start = Instant::now();
        sheet_frames.push(offscreen.render(&ctx, &mut renderer, &orbit)?);
        with_readback.push(start.elapsed().as_secs_f64() * 1000.0);
    }
    image_compare::contact_sheet(&sheet_frames, 4, 240).save("/tmp/render_demo_sheet.png")?;

    // Render-only timing of the main view (no readback), waiting for the GPU each frame.
    let mut render_only = Vec::new();
    for _ in 0..20 {
        let start = Instant::now();
        renderer.render(
            &ctx.device,
            &ctx.queue,
            offscreen.view(),
            WIDTH,
            HEIGHT,
            &input,
        );
        ctx.device
            .poll(wgpu::PollType::wait_indefinitely())
            .context("waiting for the GPU")?;
        render_only.push(start.elapsed().as_secs_f64() * 1000.0);
    }

    let tris: usize = statics.iter().map(|s| s.indices.len() / 3).sum();
    println!(
        "{WIDTH}x{HEIGHT}, MSAA {}x, {tris} triangles, {} ellipsoids, {} line vertices",
        renderer.sample_count(),
        ellipsoids.len(),
        lines.len()
    );
    println!(
        "median ms/frame: render + readback (orbit, no overlay) {:.1}, render only (main view) {:.1}",
        median(&mut with_readback),
        median(&mut render_only)
    );
    println!("wrote /tmp/render_demo.png and /tmp/render_demo_{{transparent,feet,sheet}}.png");
    Ok(())
}

/// Median of a non-empty sample (timings are noisy on shared machines).
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}
