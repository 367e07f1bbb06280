//! Offscreen rendering with CPU readback (tests, golden images, recordings).

use super::{FrameInput, Renderer};
use crate::gpu::{GpuContext, GpuError};

/// Renders one frame into an Rgba8UnormSrgb texture and reads it back (rows
/// un-padded: bytes per row padded to 256 for the copy, stripped on readback).
pub struct Offscreen {
    width: u32,
    height: u32,
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    format: wgpu::TextureFormat,
    readback: wgpu::Buffer,
    padded_bytes_per_row: u32,
}

impl Offscreen {
    /// Allocates the colour target and readback buffer for `width` x `height`
    /// (each clamped to at least 1 pixel).
    pub fn new(ctx: &GpuContext, width: u32, height: u32) -> Offscreen {
        Self::with_format(ctx, width, height, Self::format())
    }

    /// Like [`Offscreen::new`] with another colour format (e.g. a window's surface format,
    /// to capture exactly what a window shows). 8-bit RGBA and BGRA formats read back as
    /// RGBA. The texture can also be sampled, so a view can show it.
    pub fn with_format(
        ctx: &GpuContext,
        width: u32,
        height: u32,
        format: wgpu::TextureFormat,
    ) -> Offscreen {
        let width = width.max(1);
        let height = height.max(1);
        let texture = ctx.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("drape offscreen target"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::COPY_SRC
                | wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        // Buffer copies need rows aligned to COPY_BYTES_PER_ROW_ALIGNMENT (256).
        let padded_bytes_per_row = (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT)
            * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("drape offscreen readback"),
            size: u64::from(padded_bytes_per_row) * u64::from(height),
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Offscreen {
            width,
            height,
            texture,
            view,
            format,
            readback,
            padded_bytes_per_row,
        }
    }

    /// The colour format of the offscreen target; build the [`Renderer`] with it.
    pub fn format() -> wgpu::TextureFormat {
        wgpu::TextureFormat::Rgba8UnormSrgb
    }

    /// The colour format of this target.
    pub fn target_format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// Target size in pixels.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The colour target, e.g. to draw extra passes before [`Offscreen::read`].
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// Renders `input` with `renderer` and returns the frame as an sRGB RGBA image.
    ///
    /// Validation and out-of-memory errors raised while rendering are captured
    /// with error scopes and returned as [`GpuError::Device`], instead of going
    /// to wgpu's default handler (which panics).
    pub fn render(
        &mut self,
        ctx: &GpuContext,
        renderer: &mut Renderer,
        input: &FrameInput<'_>,
    ) -> Result<image::RgbaImage, GpuError> {
        let oom = ctx.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let validation = ctx.device.push_error_scope(wgpu::ErrorFilter::Validation);
        renderer.render(
            &ctx.device,
            &ctx.queue,
            &self.view,
            self.width,
            self.height,
            input,
        );
        let validation = pollster::block_on(validation.pop());
        let oom = pollster::block_on(oom.pop());
        if let Some(err) = validation.or(oom) {
            return Err(GpuError::Device(err.to_string()));
        }
        self.read(ctx)
    }

    /// Copies the current contents of the target to the CPU.
    pub fn read(&self, ctx: &GpuContext) -> Result<image::RgbaImage, GpuError> {
        let mut encoder = ctx
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("drape offscreen readback"),
            });
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_bytes_per_row),
                    rows_per_image: Some(self.height),
                },
            },
            wgpu::Extent3d {
                width: self.width,
                height: self.height,
                depth_or_array_layers: 1,
            },
        );
        ctx.queue.submit(std::iter::once(encoder.finish()));

        let slice = self.readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |result| {
            // The receiver only disappears if this function already returned with an error.
            let _ = tx.send(result);
        });
        ctx.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Readback(format!("device poll failed: {e}")))?;
        rx.recv()
            .map_err(|_| GpuError::Readback("map callback never ran".into()))?
            .map_err(|e| GpuError::Readback(format!("buffer map failed: {e}")))?;

        let row_bytes = (self.width * 4) as usize;
        let mut pixels = Vec::with_capacity(row_bytes * self.height as usize);
        let copied = slice.get_mapped_range().map(|data| {
            for row in data.chunks(self.padded_bytes_per_row as usize) {
                pixels.extend_from_slice(&row[..row_bytes]);
            }
        });
        // Unmap on every path: a buffer left mapped would fail the next readback too.
        self.readback.unmap();
        copied.map_err(|e| GpuError::Readback(format!("mapped range unavailable: {e}")))?;
        if matches!(
            self.format,
            wgpu::TextureFormat::Bgra8Unorm | wgpu::TextureFormat::Bgra8UnormSrgb
        ) {
            for px in pixels.chunks_exact_mut(4) {
                px.swap(0, 2);
            }
        }
        image::RgbaImage::from_raw(self.width, self.height, pixels)
            .ok_or_else(|| GpuError::Readback("readback size mismatch".into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{
        Camera, EllipsoidDraw, EllipsoidStyle, Light, LineVertex, MeshFrame, MeshStatic,
        RenderSettings,
    };
    use glam::{Mat3, Vec3, Vec3A};

    fn context() -> GpuContext {
        // Fail loudly (with the install hint) rather than skipping: a missing
        // adapter on CI must not look like a passing renderer.
        match GpuContext::headless() {
            Ok(ctx) => ctx,
            Err(e) => panic!("{e}"),
        }
    }

    fn to_pixel(cam: &Camera, w: u32, h: u32, p: Vec3) -> (u32, u32) {
        let clip = cam.view_proj(w as f32 / h as f32) * p.extend(1.0);
        let ndc = clip.truncate() / clip.w;
        let x = ((ndc.x * 0.5 + 0.5) * w as f32) as u32;
        let y = ((0.5 - ndc.y * 0.5) * h as f32) as u32;
        (x.min(w - 1), y.min(h - 1))
    }

    fn luma(img: &image::RgbaImage, (x, y): (u32, u32)) -> f32 {
        let p = img.get_pixel(x, y).0;
        0.2126 * f32::from(p[0]) + 0.7152 * f32::from(p[1]) + 0.0722 * f32::from(p[2])
    }

    /// A unit cube (24 vertices, flat normals) centred at `c`.
    fn cube(c: Vec3, h: f32) -> (Vec<Vec3A>, Vec<Vec3A>, Vec<u32>) {
        let (mut p, mut n, mut idx) = (Vec::new(), Vec::new(), Vec::new());
        for axis in [Vec3::X, Vec3::Y, Vec3::Z, -Vec3::X, -Vec3::Y, -Vec3::Z] {
            let u = axis.any_orthonormal_vector();
            let v = axis.cross(u);
            let base = p.len() as u32;
            for (a, b) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                p.push(Vec3A::from(c + (axis + u * a + v * b) * h));
                n.push(Vec3A::from(axis));
            }
            // u x v = axis, so (0, 1, 2) is counter-clockwise seen from outside.
            idx.extend_from_slice(&[base, base + 1, base + 2, base, base + 2, base + 3]);
        }
        (p, n, idx)
    }

    #[test]
    fn offscreen_renders_meshes_lines_and_resizes() {
        let ctx = context();
        let (pos, nrm, idx) = cube(Vec3::new(0.0, 0.5, 0.0), 0.3);
        let statics = [MeshStatic {
            name: "cube",
            indices: &idx,
            vertex_count: pos.len() as u32,
            color: [0.8, 0.2, 0.1],
            double_sided: false,
            roughness: 0.5,
            uvs: None,
            texture: None,
        }];
        let colors = vec![[0.0, 1.0, 0.0]; pos.len()];
        let camera = Camera {
            eye: Vec3::new(0.0, 1.0, 3.0),
            target: Vec3::new(0.0, 0.5, 0.0),
            up: Vec3::Y,
            fov_y_deg: 40.0,
            near: 0.05,
            far: 50.0,
            projection: Default::default(),
        };
        let settings = RenderSettings {
            background: [0.2, 0.4, 0.6],
            ground: true,
            ellipsoids: EllipsoidStyle::Wireframe,
        };
        let ellipsoids = [EllipsoidDraw {
            center: Vec3::new(0.0, 0.5, 0.0),
            axes: Mat3::from_diagonal(Vec3::splat(0.35)),
        }];
        // A bright red line well in front of the cube.
        let lines = [
            LineVertex {
                position: [-1.0, 1.2, 1.0],
                color: [1.0, 0.0, 0.0, 1.0],
            },
            LineVertex {
                position: [1.0, 1.2, 1.0],
                color: [1.0, 0.0, 0.0, 1.0],
            },
        ];
        let lights = [Light {
            direction: Vec3::new(0.3, 1.0, 0.6),
            color: [1.0; 3],
            intensity: 1.5,
        }];
        for samples in [1, 4] {
            let mut renderer = Renderer::new(&ctx.device, Offscreen::format(), samples, &statics);
            for (w, h, vertex_colors) in [(96, 64, None), (128, 72, Some(colors.as_slice()))] {
                let meshes = [MeshFrame {
                    positions: &pos,
                    normals: &nrm,
                    visible: true,
                    vertex_colors,
                    instances: &[],
                }];
                let input = FrameInput {
                    camera,
                    lights: &lights,
                    meshes: &meshes,
                    ellipsoids: &ellipsoids,
                    lines: &lines,
                    settings: &settings,
                };
                let mut off = Offscreen::new(&ctx, w, h);
                let img = match off.render(&ctx, &mut renderer, &input) {
                    Ok(img) => img,
                    Err(e) => panic!("render failed ({samples}x, {w}x{h}): {e}"),
                };
                assert_eq!(img.dimensions(), (w, h));
                // Top-left corner is background: linear 0.2/0.4/0.6 encoded as sRGB.
                let bg = img.get_pixel(0, 0).0;
                for (c, want) in bg.iter().zip([124u8, 170, 203]) {
                    assert!(c.abs_diff(want) <= 3, "background {bg:?}");
                }
                // A quadrant of the front face, clear of the wireframe's great circles.
                let (fx, fy) = to_pixel(&camera, w, h, Vec3::new(0.15, 0.65, 0.3));
                let centre = img.get_pixel(fx, fy).0;
                match vertex_colors {
                    None => assert!(centre[0] > centre[1] + 40, "cube not red: {centre:?}"),
                    Some(_) => assert!(centre[1] > centre[0] + 40, "cube not green: {centre:?}"),
                }
                let on_line = to_pixel(&camera, w, h, Vec3::new(0.5, 1.2, 1.0));
                let line_px = img.get_pixel(on_line.0, on_line.1).0;
                assert!(
                    line_px[0] > 180 && line_px[0] > line_px[1] + 80,
                    "line missing: {line_px:?}"
                );
            }
        }
    }

    #[test]
    fn ground_is_darkened_under_ellipsoids() {
        let ctx = context();
        let mut renderer = Renderer::new(&ctx.device, Offscreen::format(), 1, &[]);
        let (w, h) = (128, 128);
        // Straight down; +Z as the up hint because +Y is the view direction.
        let camera = Camera {
            eye: Vec3::new(0.0, 3.0, 0.0),
            target: Vec3::ZERO,
            up: Vec3::Z,
            fov_y_deg: 40.0,
            near: 0.05,
            far: 50.0,
            projection: Default::default(),
        };
        let settings = RenderSettings {
            background: [0.0; 3],
            ground: true,
            ellipsoids: EllipsoidStyle::Hidden,
        };
        // Tile centres of equal checker parity, away from grid lines.
        let under = Vec3::new(0.25, 0.0, 0.25);
        let free = Vec3::new(-0.75, 0.0, -0.75);
        let ellipsoids = [EllipsoidDraw {
            center: under + Vec3::new(0.0, 0.12, 0.0),
            axes: Mat3::from_diagonal(Vec3::new(0.15, 0.1, 0.15)),
        }];
        let lights = [Light {
            direction: Vec3::Y,
            color: [1.0; 3],
            intensity: 1.0,
        }];
        let input = FrameInput {
            camera,
            lights: &lights,
            meshes: &[],
            ellipsoids: &ellipsoids,
            lines: &[],
            settings: &settings,
        };
        let mut off = Offscreen::new(&ctx, w, h);
        let img = match off.render(&ctx, &mut renderer, &input) {
            Ok(img) => img,
            Err(e) => panic!("render failed: {e}"),
        };
        let dark = luma(&img, to_pixel(&camera, w, h, under));
        let lit = luma(&img, to_pixel(&camera, w, h, free));
        assert!(lit > 40.0, "ground too dark to test: {lit}");
        assert!(
            dark < 0.6 * lit,
            "no contact shading: under {dark}, free {lit}"
        );

        // Without ellipsoids the same spot is lit normally.
        let bare = FrameInput {
            ellipsoids: &[],
            ..input
        };
        let img = match off.render(&ctx, &mut renderer, &bare) {
            Ok(img) => img,
            Err(e) => panic!("render failed: {e}"),
        };
        let now = luma(&img, to_pixel(&camera, w, h, under));
        assert!((now - lit).abs() < 0.1 * lit, "under {now} vs free {lit}");
    }
}
