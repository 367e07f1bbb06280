//! wgpu renderer for Drape: lit skin/cloth meshes, a ground plane with contact
//! shading from the collision ellipsoids, ellipsoid overlays and debug lines.
//!
//! The renderer never owns a surface: [`Renderer::render`] draws into whatever
//! `&wgpu::TextureView` it is given, so the window and [`Offscreen`] rendering
//! share one code path. All colours are linear RGB; targets are expected to be
//! sRGB so the hardware applies the transfer function on write.
//!
//! Conventions: Y-up, metres, right-handed, ground plane at y = 0.

pub mod image_compare;
pub mod offscreen;
mod pipelines;
mod primitives;
mod uniforms;

pub use offscreen::Offscreen;

use pipelines::{Pipelines, DEPTH_FORMAT};
/// How many ellipsoids the ground's contact shading takes: the first of `FrameInput::ellipsoids`.
pub use uniforms::MAX_SHADING_ELLIPSOIDS;
use uniforms::{EllipsoidInstance, FrameUniform, MaterialUniform};
use wgpu::util::DeviceExt;

/// One vertex of the overlay line list.
#[repr(C)]
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
pub struct LineVertex {
    /// World-space position (metres).
    pub position: [f32; 3],
    /// Linear RGBA; alpha blends the line over the scene.
    pub color: [f32; 4],
}

/// Static description of one mesh, given once.
pub struct MeshStatic<'a> {
    /// Debug label (used for GPU resource labels).
    pub name: &'a str,
    /// Triangle list, counter-clockwise front faces.
    pub indices: &'a [u32],
    /// Number of vertices every [`MeshFrame`] of this mesh provides.
    pub vertex_count: u32,
    /// Base colour, linear RGB.
    pub color: [f32; 3],
    /// Cloth: no culling, and back faces are lit with the flipped normal.
    pub double_sided: bool,
    /// 0 = glossy, 1 = fully matte (no specular highlight).
    pub roughness: f32,
    /// Texture coordinates, one per vertex (needed with `texture`).
    pub uvs: Option<&'a [glam::Vec2]>,
    /// An sRGB colour texture multiplying the base colour.
    pub texture: Option<&'a image::RgbaImage>,
}

/// Per-frame data of one mesh (same order as the MeshStatic list).
pub struct MeshFrame<'a> {
    /// Vertex positions (world space); extra entries beyond `vertex_count` are ignored.
    pub positions: &'a [glam::Vec3A],
    /// Per-vertex normals (renormalised in the shader).
    pub normals: &'a [glam::Vec3A],
    /// Hidden meshes are neither uploaded nor drawn.
    pub visible: bool,
    /// Optional per-vertex colour replacing the material colour (debug heat-maps).
    pub vertex_colors: Option<&'a [[f32; 3]]>,
    /// Rigid transforms of the copies to draw, all of the same vertices (the members of a
    /// crowd that share a simulation); empty draws it once, as it is.
    pub instances: &'a [glam::Affine3A],
}

/// An ellipsoid in world space: `center`, and `axes` whose columns are the
/// rotated semi-axes (rotation * radius), so a unit sphere point u maps to
/// center + axes * u.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EllipsoidDraw {
    /// Centre in world space.
    pub center: glam::Vec3,
    /// Columns: the three semi-axes (rotation * radius).
    pub axes: glam::Mat3,
}

/// How a camera maps view space to the image.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Projection {
    /// Perspective with the camera's vertical field of view.
    #[default]
    Perspective,
    /// Parallel projection showing `half_height` metres above and below the view centre.
    Orthographic {
        /// Half the visible height, metres.
        half_height: f32,
    },
}

/// A camera: eye, target, up, and a perspective or orthographic projection.
#[derive(Clone, Copy, Debug)]
pub struct Camera {
    /// Eye position.
    pub eye: glam::Vec3,
    /// Point looked at.
    pub target: glam::Vec3,
    /// Up hint (usually +Y).
    pub up: glam::Vec3,
    /// Vertical field of view in degrees.
    pub fov_y_deg: f32,
    /// Near clip distance (> 0).
    pub near: f32,
    /// Far clip distance (> near).
    pub far: f32,
    /// Perspective or orthographic.
    pub projection: Projection,
}

impl Camera {
    /// World -> clip matrix with wgpu's 0..1 depth range (right-handed view).
    pub fn view_proj(&self, aspect: f32) -> glam::Mat4 {
        // Clamp inputs that would make glam produce NaNs (or assert in debug builds).
        let aspect = if aspect.is_finite() && aspect > 1e-6 {
            aspect
        } else {
            1.0
        };
        let fov = self.fov_y_deg.clamp(1.0, 179.0).to_radians();
        let near = self.near.max(1e-4);
        let far = self.far.max(near * 1.001);
        let proj = match self.projection {
            Projection::Perspective => {
                glam::camera::rh::proj::directx::perspective(fov, aspect, near, far)
            }
            Projection::Orthographic { half_height } => {
                let h = if half_height.is_finite() {
                    half_height.max(1e-3)
                } else {
                    1.0
                };
                let w = h * aspect;
                glam::camera::rh::proj::directx::orthographic(-w, w, -h, h, near, far)
            }
        };
        // A coincident eye/target or an up vector along the view direction would
        // give a NaN view matrix (blank frame); fall back to sane choices.
        let dir = (self.target - self.eye)
            .try_normalize()
            .unwrap_or(glam::Vec3::NEG_Z);
        let up = [self.up, glam::Vec3::Y, glam::Vec3::Z]
            .into_iter()
            .find(|u| u.cross(dir).length_squared() > 1e-8 * u.length_squared().max(1e-12))
            .unwrap_or(glam::Vec3::X);
        let view = glam::camera::rh::view::look_to_mat4(self.eye, dir, up);
        proj * view
    }
}

/// Directional light; `direction` points FROM the scene TOWARDS the light.
#[derive(Clone, Copy, Debug)]
pub struct Light {
    /// Towards the light (need not be normalised).
    pub direction: glam::Vec3,
    /// Linear RGB.
    pub color: [f32; 3],
    /// Multiplies `color`.
    pub intensity: f32,
}

/// How the collision ellipsoids are drawn.
#[derive(Clone, Copy, Debug)]
pub enum EllipsoidStyle {
    /// Not drawn (they still shade the ground).
    Hidden,
    /// Three principal great circles each; occluded parts drawn faintly.
    Wireframe,
    /// Alpha-blended shells drawn after the opaque scene.
    Transparent,
}

/// Per-view options.
#[derive(Clone, Debug)]
pub struct RenderSettings {
    /// Clear colour, linear RGB; the ground fades into it at the horizon.
    pub background: [f32; 3],
    /// Draw the ground plane (with contact shading).
    pub ground: bool,
    /// Ellipsoid overlay style.
    pub ellipsoids: EllipsoidStyle,
}

/// Everything that changes per frame.
pub struct FrameInput<'a> {
    /// The view.
    pub camera: Camera,
    /// Up to 4 used; the first one also casts the ground shadow.
    pub lights: &'a [Light],
    /// Same order as the [`MeshStatic`] list given to [`Renderer::new`].
    pub meshes: &'a [MeshFrame<'a>],
    /// Always given: used for ground contact shading even when not drawn (first 32).
    pub ellipsoids: &'a [EllipsoidDraw],
    /// Overlay lines (springs, particle crosses), drawn on top with depth test.
    pub lines: &'a [LineVertex],
    /// View options.
    pub settings: &'a RenderSettings,
}

/// Colour of the wireframe ellipsoids (linear RGBA): cyan, distinct from skin and cloth.
const WIRE_COLOR: [f32; 4] = [0.05, 0.75, 1.0, 0.95];
/// Segments per great circle of the ellipsoid wireframe.
const WIRE_SEGMENTS: usize = 48;

/// A GPU buffer that is reused every frame and only reallocated when too small.
struct GrowBuffer {
    buffer: wgpu::Buffer,
    capacity: u64,
    usage: wgpu::BufferUsages,
    label: &'static str,
}

impl GrowBuffer {
    fn new(device: &wgpu::Device, label: &'static str, usage: wgpu::BufferUsages) -> Self {
        let usage = usage | wgpu::BufferUsages::COPY_DST;
        let capacity = 4096;
        let buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: capacity,
            usage,
            mapped_at_creation: false,
        });
        Self {
            buffer,
            capacity,
            usage,
            label,
        }
    }

    /// Uploads `bytes` (length a multiple of 4), growing to the next power of two when needed.
    fn write(&mut self, device: &wgpu::Device, queue: &wgpu::Queue, bytes: &[u8]) {
        let len = bytes.len() as u64;
        if len > self.capacity {
            self.capacity = len.next_power_of_two();
            self.buffer = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size: self.capacity,
                usage: self.usage,
                mapped_at_creation: false,
            });
        }
        if len > 0 {
            queue.write_buffer(&self.buffer, 0, bytes);
        }
    }
}

/// GPU resources of one mesh.
struct GpuMesh {
    index_buffer: wgpu::Buffer,
    index_count: u32,
    vertex_count: u32,
    positions: wgpu::Buffer,
    normals: wgpu::Buffer,
    colors: wgpu::Buffer,
    material_buffer: wgpu::Buffer,
    material: MaterialUniform,
    bind_group: wgpu::BindGroup,
    double_sided: bool,
    uvs: wgpu::Buffer,
    texture: wgpu::Texture,
    /// Texels still to upload (the renderer is built without a queue).
    pending_texels: Option<image::RgbaImage>,
}

/// Depth and (optional) MSAA colour targets for one output size.
struct Targets {
    width: u32,
    height: u32,
    depth: wgpu::TextureView,
    msaa: Option<wgpu::TextureView>,
}

/// Draws Drape scenes into caller-provided texture views.
pub struct Renderer {
    format: wgpu::TextureFormat,
    sample_count: u32,
    pipelines: Pipelines,
    frame_buffer: wgpu::Buffer,
    frame_bind_group: wgpu::BindGroup,
    meshes: Vec<GpuMesh>,
    sphere_vertices: wgpu::Buffer,
    sphere_indices: wgpu::Buffer,
    sphere_index_count: u32,
    line_buffer: GrowBuffer,
    instance_buffer: GrowBuffer,
    /// Every mesh's instance transforms, one after another.
    mesh_instances: GrowBuffer,
    mesh_instance_staging: Vec<[f32; 16]>,
    /// Per mesh, its first instance in `mesh_instances` and how many.
    mesh_instance_range: Vec<(u32, u32)>,
    targets: Option<Targets>,
    // Reused CPU staging so steady-state frames do not allocate.
    vec4_staging: Vec<[f32; 4]>,
    line_staging: Vec<LineVertex>,
    instance_staging: Vec<EllipsoidInstance>,
    circle: Vec<[f32; 2]>,
    /// CPU milliseconds of the last frame's uploads (vertices, lines, instances).
    pub last_upload_ms: f64,
    /// CPU milliseconds of the last frame's pass encoding and submission.
    pub last_draw_ms: f64,
}

/// Bytes of a `[f32; 4]`-per-vertex buffer for `n` vertices (never zero: wgpu
/// rejects binding empty buffers).
fn vec4_bytes(n: u32) -> u64 {
    (n.max(1) as u64) * 16
}

impl Renderer {
    /// Creates pipelines for `target_format` with `sample_count` (1 or 4;
    /// anything above 1 means 4) MSAA and the static buffers of `meshes`.
    pub fn new(
        device: &wgpu::Device,
        target_format: wgpu::TextureFormat,
        sample_count: u32,
        meshes: &[MeshStatic<'_>],
    ) -> Renderer {
        let sample_count = if sample_count > 1 { 4 } else { 1 };
        let pipelines = Pipelines::new(device, target_format, sample_count);
        let frame_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("drape frame uniform"),
            size: size_of::<FrameUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let frame_bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("drape frame bind group"),
            layout: &pipelines.frame_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: frame_buffer.as_entire_binding(),
            }],
        });
        let gpu_meshes = meshes
            .iter()
            .map(|m| Self::create_mesh(device, &pipelines, m))
            .collect();

        let (sphere_pos, sphere_idx) = primitives::unit_sphere(16, 28);
        let sphere_vertices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("drape unit sphere vertices"),
            contents: bytemuck::cast_slice(&sphere_pos),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let sphere_indices = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("drape unit sphere indices"),
            contents: bytemuck::cast_slice(&sphere_idx),
            usage: wgpu::BufferUsages::INDEX,
        });

        Renderer {
            format: target_format,
            sample_count,
            pipelines,
            frame_buffer,
            frame_bind_group,
            meshes: gpu_meshes,
            sphere_vertices,
            sphere_indices,
            sphere_index_count: sphere_idx.len() as u32,
            line_buffer: GrowBuffer::new(device, "drape lines", wgpu::BufferUsages::VERTEX),
            instance_buffer: GrowBuffer::new(
                device,
                "drape ellipsoid instances",
                wgpu::BufferUsages::VERTEX,
            ),
            mesh_instances: GrowBuffer::new(
                device,
                "drape mesh instances",
                wgpu::BufferUsages::VERTEX,
            ),
            mesh_instance_staging: Vec::new(),
            mesh_instance_range: Vec::new(),
            targets: None,
            vec4_staging: Vec::new(),
            line_staging: Vec::new(),
            instance_staging: Vec::new(),
            circle: primitives::circle_table(WIRE_SEGMENTS),
            last_upload_ms: 0.0,
            last_draw_ms: 0.0,
        }
    }

    fn create_mesh(device: &wgpu::Device, pipelines: &Pipelines, m: &MeshStatic<'_>) -> GpuMesh {
        // Pad empty index lists so buffer creation stays valid; nothing is drawn for them.
        let indices: &[u32] = if m.indices.is_empty() {
            &[0, 0, 0]
        } else {
            m.indices
        };
        let index_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(m.name),
            contents: bytemuck::cast_slice(indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        let vertex_buffer = |size: u64| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(m.name),
                size,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        };
        let positions = vertex_buffer(vec4_bytes(m.vertex_count));
        let normals = vertex_buffer(vec4_bytes(m.vertex_count));
        let colors = vertex_buffer(m.vertex_count.max(1) as u64 * 12);
        let textured =
            m.texture.is_some() && m.uvs.is_some_and(|u| u.len() >= m.vertex_count as usize);
        let material = MaterialUniform {
            color: [m.color[0], m.color[1], m.color[2], m.roughness],
            flags: [0, u32::from(m.double_sided), u32::from(textured), 0],
        };
        let mut uv_data = vec![[0.0f32; 2]; m.vertex_count.max(1) as usize];
        if let Some(u) = m.uvs {
            for (d, s) in uv_data.iter_mut().zip(u) {
                *d = s.to_array();
            }
        }
        let uvs = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(m.name),
            contents: bytemuck::cast_slice(&uv_data),
            usage: wgpu::BufferUsages::VERTEX,
        });
        // Untextured meshes sample a white texel.
        let texels = match (textured, m.texture) {
            (true, Some(img)) => img.clone(),
            _ => image::RgbaImage::from_pixel(1, 1, image::Rgba([255, 255, 255, 255])),
        };
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some(m.name),
            size: wgpu::Extent3d {
                width: texels.width().max(1),
                height: texels.height().max(1),
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: wgpu::TextureFormat::Rgba8UnormSrgb,
            usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
            view_formats: &[],
        });
        let texture_view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some(m.name),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let material_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(m.name),
            contents: bytemuck::bytes_of(&material),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(m.name),
            layout: &pipelines.material_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: material_buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: wgpu::BindingResource::TextureView(&texture_view),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: wgpu::BindingResource::Sampler(&sampler),
                },
            ],
        });
        GpuMesh {
            index_buffer,
            index_count: m.indices.len() as u32,
            vertex_count: m.vertex_count,
            positions,
            normals,
            colors,
            material_buffer,
            material,
            bind_group,
            double_sided: m.double_sided,
            uvs,
            texture,
            pending_texels: Some(texels),
        }
    }

    /// Target format the pipelines were built for.
    pub fn target_format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// MSAA sample count actually used (1 or 4).
    pub fn sample_count(&self) -> u32 {
        self.sample_count
    }

    fn ensure_targets(&mut self, device: &wgpu::Device, width: u32, height: u32) {
        if let Some(t) = &self.targets {
            if t.width == width && t.height == height {
                return;
            }
        }
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let make = |label, format| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some(label),
                    size,
                    mip_level_count: 1,
                    sample_count: self.sample_count,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                    view_formats: &[],
                })
                .create_view(&Default::default())
        };
        let depth = make("drape depth", DEPTH_FORMAT);
        let msaa = (self.sample_count > 1).then(|| make("drape msaa colour", self.format));
        self.targets = Some(Targets {
            width,
            height,
            depth,
            msaa,
        });
    }

    /// Uploads this frame's data and records + submits the draw into `view`
    /// (size width x height, format = target_format). Returns nothing; GPU
    /// errors surface through wgpu's error handling.
    ///
    /// Meshes are matched to the [`MeshStatic`] list by position; per-vertex
    /// slices longer than `vertex_count` are truncated. A zero-sized target is
    /// skipped (minimised window).
    pub fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        view: &wgpu::TextureView,
        width: u32,
        height: u32,
        input: &FrameInput<'_>,
    ) {
        if width == 0 || height == 0 {
            return;
        }
        self.ensure_targets(device, width, height);

        let t0 = std::time::Instant::now();
        let frame = FrameUniform::from_input(input, width as f32 / height as f32);
        queue.write_buffer(&self.frame_buffer, 0, bytemuck::bytes_of(&frame));
        for gpu in &mut self.meshes {
            if let Some(t) = gpu.pending_texels.take() {
                queue.write_texture(
                    wgpu::TexelCopyTextureInfo {
                        texture: &gpu.texture,
                        mip_level: 0,
                        origin: wgpu::Origin3d::ZERO,
                        aspect: wgpu::TextureAspect::All,
                    },
                    t.as_raw(),
                    wgpu::TexelCopyBufferLayout {
                        offset: 0,
                        bytes_per_row: Some(4 * t.width()),
                        rows_per_image: Some(t.height()),
                    },
                    wgpu::Extent3d {
                        width: t.width(),
                        height: t.height(),
                        depth_or_array_layers: 1,
                    },
                );
            }
        }
        self.upload_meshes(queue, input.meshes);
        self.upload_mesh_instances(device, queue, input.meshes);
        let (wire_count, line_count) = self.upload_lines(device, queue, input);
        let instance_count = self.upload_instances(device, queue, input);
        let t1 = std::time::Instant::now();
        self.last_upload_ms = (t1 - t0).as_secs_f64() * 1e3;

        let Some(targets) = &self.targets else {
            return;
        };
        let (color_view, resolve) = match &targets.msaa {
            Some(msaa) => (msaa, Some(view)),
            None => (view, None),
        };
        let bg = input.settings.background;
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("drape frame"),
        });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("drape scene"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: color_view,
                    depth_slice: None,
                    resolve_target: resolve,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color {
                            r: f64::from(bg[0]),
                            g: f64::from(bg[1]),
                            b: f64::from(bg[2]),
                            a: 1.0,
                        }),
                        // The multisampled image is only needed until it is resolved.
                        store: if resolve.is_some() {
                            wgpu::StoreOp::Discard
                        } else {
                            wgpu::StoreOp::Store
                        },
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &targets.depth,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.frame_bind_group, &[]);

            // Opaque meshes first so the expensive ground shader is depth-rejected behind them.
            for ((gpu, frame), &(first, count)) in self
                .meshes
                .iter()
                .zip(input.meshes)
                .zip(&self.mesh_instance_range)
            {
                if !frame.visible || gpu.index_count == 0 || count == 0 {
                    continue;
                }
                pass.set_pipeline(if gpu.double_sided {
                    &self.pipelines.mesh_double
                } else {
                    &self.pipelines.mesh_single
                });
                pass.set_bind_group(1, &gpu.bind_group, &[]);
                pass.set_vertex_buffer(0, gpu.positions.slice(..));
                pass.set_vertex_buffer(1, gpu.normals.slice(..));
                pass.set_vertex_buffer(2, gpu.colors.slice(..));
                pass.set_vertex_buffer(3, gpu.uvs.slice(..));
                let bytes = u64::from(first) * 64..u64::from(first + count) * 64;
                pass.set_vertex_buffer(4, self.mesh_instances.buffer.slice(bytes));
                pass.set_index_buffer(gpu.index_buffer.slice(..), wgpu::IndexFormat::Uint32);
                pass.draw_indexed(0..gpu.index_count, 0, 0..count);
            }
            if input.settings.ground {
                pass.set_pipeline(&self.pipelines.ground);
                pass.draw(0..6, 0..1);
            }
            if instance_count > 0 {
                pass.set_pipeline(&self.pipelines.ellipsoids);
                pass.set_vertex_buffer(0, self.sphere_vertices.slice(..));
                pass.set_vertex_buffer(1, self.instance_buffer.buffer.slice(..));
                pass.set_index_buffer(self.sphere_indices.slice(..), wgpu::IndexFormat::Uint16);
                pass.draw_indexed(0..self.sphere_index_count, 0, 0..instance_count);
            }
            if line_count > 0 {
                pass.set_vertex_buffer(0, self.line_buffer.buffer.slice(..));
                if wire_count > 0 {
                    pass.set_pipeline(&self.pipelines.lines_hidden);
                    pass.draw(0..wire_count, 0..1);
                }
                pass.set_pipeline(&self.pipelines.lines);
                pass.draw(0..line_count, 0..1);
            }
        }
        queue.submit(std::iter::once(encoder.finish()));
        self.last_draw_ms = t1.elapsed().as_secs_f64() * 1e3;
    }

    /// Every mesh's instance transforms into one buffer (a mesh without any drawn once, as
    /// it is).
    fn upload_mesh_instances(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        frames: &[MeshFrame<'_>],
    ) {
        self.mesh_instance_staging.clear();
        self.mesh_instance_range.clear();
        for frame in frames {
            let first = self.mesh_instance_staging.len() as u32;
            if frame.instances.is_empty() {
                self.mesh_instance_staging
                    .push(glam::Mat4::IDENTITY.to_cols_array());
            } else {
                self.mesh_instance_staging.extend(
                    frame
                        .instances
                        .iter()
                        .map(|a| glam::Mat4::from(*a).to_cols_array()),
                );
            }
            let count = self.mesh_instance_staging.len() as u32 - first;
            self.mesh_instance_range.push((first, count));
        }
        self.mesh_instances.write(
            device,
            queue,
            bytemuck::cast_slice(&self.mesh_instance_staging),
        );
    }

    fn upload_meshes(&mut self, queue: &wgpu::Queue, frames: &[MeshFrame<'_>]) {
        for (gpu, frame) in self.meshes.iter_mut().zip(frames) {
            if !frame.visible {
                continue;
            }
            let n = gpu.vertex_count as usize;
            for (src, dst) in [
                (frame.positions, &gpu.positions),
                (frame.normals, &gpu.normals),
            ] {
                let src = &src[..src.len().min(n)];
                self.vec4_staging.clear();
                self.vec4_staging
                    .extend(src.iter().map(|v| [v.x, v.y, v.z, 1.0]));
                if !self.vec4_staging.is_empty() {
                    queue.write_buffer(dst, 0, bytemuck::cast_slice(&self.vec4_staging));
                }
            }
            let use_vc = match frame.vertex_colors {
                Some(c) if !c.is_empty() => {
                    queue.write_buffer(&gpu.colors, 0, bytemuck::cast_slice(&c[..c.len().min(n)]));
                    1
                }
                _ => 0,
            };
            // The material only changes when the heat-map toggles; skip the upload otherwise.
            if gpu.material.flags[0] != use_vc {
                gpu.material.flags[0] = use_vc;
                queue.write_buffer(&gpu.material_buffer, 0, bytemuck::bytes_of(&gpu.material));
            }
        }
    }

    /// Returns (wireframe vertex count, total line vertex count); the wireframe
    /// comes first so it can also be drawn with the occluded-line pipeline.
    fn upload_lines(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        input: &FrameInput<'_>,
    ) -> (u32, u32) {
        self.line_staging.clear();
        if matches!(input.settings.ellipsoids, EllipsoidStyle::Wireframe) {
            for e in input.ellipsoids {
                primitives::push_ellipsoid_wire(
                    e,
                    &self.circle,
                    WIRE_COLOR,
                    &mut self.line_staging,
                );
            }
        }
        let wire = self.line_staging.len() as u32;
        self.line_staging.extend_from_slice(input.lines);
        self.line_buffer
            .write(device, queue, bytemuck::cast_slice(&self.line_staging));
        (wire, self.line_staging.len() as u32)
    }

    fn upload_instances(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        input: &FrameInput<'_>,
    ) -> u32 {
        self.instance_staging.clear();
        if matches!(input.settings.ellipsoids, EllipsoidStyle::Transparent) {
            self.instance_staging
                .extend(input.ellipsoids.iter().filter_map(EllipsoidInstance::new));
        }
        self.instance_buffer
            .write(device, queue, bytemuck::cast_slice(&self.instance_staging));
        self.instance_staging.len() as u32
    }
}

/// Overlay helpers that append to a caller-owned Vec (no allocation when capacity suffices).
///
/// One line per spring; springs referencing missing particles are skipped.
pub fn push_spring_lines(
    positions: &[glam::Vec3A],
    springs: &[[u32; 2]],
    color: [f32; 4],
    out: &mut Vec<LineVertex>,
) {
    out.reserve(springs.len() * 2);
    for &[a, b] in springs {
        let (Some(pa), Some(pb)) = (positions.get(a as usize), positions.get(b as usize)) else {
            continue;
        };
        out.push(LineVertex {
            position: glam::Vec3::from(*pa).to_array(),
            color,
        });
        out.push(LineVertex {
            position: glam::Vec3::from(*pb).to_array(),
            color,
        });
    }
}

/// Appends an axis-aligned 3D cross (three segments of length `2 * half_size`)
/// per particle. `colors[i]` colours particle i; when `colors` is shorter its
/// last entry is reused (so one colour can serve all), and white when empty.
pub fn push_particle_crosses(
    positions: &[glam::Vec3A],
    colors: &[[f32; 4]],
    half_size: f32,
    out: &mut Vec<LineVertex>,
) {
    out.reserve(positions.len() * 6);
    let fallback = colors.last().copied().unwrap_or([1.0; 4]);
    for (i, p) in positions.iter().enumerate() {
        let color = colors.get(i).copied().unwrap_or(fallback);
        let p = glam::Vec3::from(*p);
        for axis in [glam::Vec3::X, glam::Vec3::Y, glam::Vec3::Z] {
            let d = axis * half_size;
            out.push(LineVertex {
                position: (p - d).to_array(),
                color,
            });
            out.push(LineVertex {
                position: (p + d).to_array(),
                color,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spring_lines_skip_bad_indices() {
        let pos = [glam::Vec3A::ZERO, glam::Vec3A::X];
        let mut out = Vec::new();
        push_spring_lines(&pos, &[[0, 1], [1, 7]], [1.0; 4], &mut out);
        assert_eq!(out.len(), 2);
        assert_eq!(out[1].position, [1.0, 0.0, 0.0]);
    }

    #[test]
    fn crosses_reuse_last_colour() {
        let pos = [glam::Vec3A::ZERO, glam::Vec3A::Y];
        let mut out = Vec::new();
        push_particle_crosses(&pos, &[[0.5, 0.5, 0.5, 1.0]], 0.01, &mut out);
        assert_eq!(out.len(), 12);
        assert_eq!(out[11].color, [0.5, 0.5, 0.5, 1.0]);
        assert!((out[0].position[0] + 0.01).abs() < 1e-7);
    }

    #[test]
    fn view_proj_maps_target_to_centre() {
        let cam = Camera {
            eye: glam::Vec3::new(0.0, 1.0, 4.0),
            target: glam::Vec3::new(0.0, 1.0, 0.0),
            up: glam::Vec3::Y,
            fov_y_deg: 40.0,
            near: 0.1,
            far: 100.0,
            projection: Default::default(),
        };
        let clip = cam.view_proj(16.0 / 9.0) * glam::Vec4::new(0.0, 1.0, 0.0, 1.0);
        let ndc = clip.truncate() / clip.w;
        assert!(ndc.x.abs() < 1e-5 && ndc.y.abs() < 1e-5);
        assert!(ndc.z > 0.0 && ndc.z < 1.0);
    }

    #[test]
    fn view_proj_survives_degenerate_cameras() {
        let base = Camera {
            eye: glam::Vec3::new(0.0, 3.0, 0.0),
            target: glam::Vec3::ZERO,
            up: glam::Vec3::Y,
            fov_y_deg: 40.0,
            near: 0.1,
            far: 100.0,
            projection: Default::default(),
        };
        let same = Camera {
            target: base.eye,
            ..base
        };
        for cam in [base, same] {
            assert!(cam.view_proj(1.5).is_finite());
        }
    }
}
