//! Pipeline and bind group layout creation (done once in `Renderer::new`).

use std::borrow::Cow;
use std::num::NonZeroU64;

use super::uniforms::{EllipsoidInstance, FrameUniform, MaterialUniform};
use super::LineVertex;

/// Depth buffer format of every pass.
pub(crate) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// WGSL has no includes, so every module gets `common.wgsl` (the frame uniform
/// and shared helpers) prepended at compile time.
macro_rules! shader_source {
    ($file:literal) => {
        concat!(
            include_str!("../../shaders/common.wgsl"),
            "\n",
            include_str!(concat!("../../shaders/", $file))
        )
    };
}

/// All pipelines plus the layouts needed to build bind groups for them.
pub(crate) struct Pipelines {
    pub frame_layout: wgpu::BindGroupLayout,
    pub material_layout: wgpu::BindGroupLayout,
    pub mesh_single: wgpu::RenderPipeline,
    pub mesh_double: wgpu::RenderPipeline,
    pub ground: wgpu::RenderPipeline,
    pub lines: wgpu::RenderPipeline,
    pub lines_hidden: wgpu::RenderPipeline,
    pub ellipsoids: wgpu::RenderPipeline,
}

fn uniform_layout(
    device: &wgpu::Device,
    label: &str,
    visibility: wgpu::ShaderStages,
    size: usize,
) -> wgpu::BindGroupLayout {
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some(label),
        entries: &[wgpu::BindGroupLayoutEntry {
            binding: 0,
            visibility,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: NonZeroU64::new(size as u64),
            },
            count: None,
        }],
    })
}

fn module(device: &wgpu::Device, label: &str, source: &'static str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(source)),
    })
}

/// The parts that differ between the pipelines; everything else is shared.
struct PipelineSpec<'a> {
    label: &'a str,
    module: &'a wgpu::ShaderModule,
    fs_entry: &'a str,
    layout: &'a wgpu::PipelineLayout,
    buffers: &'a [Option<wgpu::VertexBufferLayout<'a>>],
    topology: wgpu::PrimitiveTopology,
    cull: Option<wgpu::Face>,
    depth_write: bool,
    depth_compare: wgpu::CompareFunction,
    blend: Option<wgpu::BlendState>,
}

impl Pipelines {
    pub(crate) fn new(
        device: &wgpu::Device,
        format: wgpu::TextureFormat,
        sample_count: u32,
    ) -> Self {
        let frame_layout = uniform_layout(
            device,
            "drape frame layout",
            wgpu::ShaderStages::VERTEX_FRAGMENT,
            size_of::<FrameUniform>(),
        );
        let material_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("drape material layout"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: NonZeroU64::new(size_of::<MaterialUniform>() as u64),
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let frame_only = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("drape frame-only pipeline layout"),
            bind_group_layouts: &[Some(&frame_layout)],
            immediate_size: 0,
        });
        let with_material = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("drape mesh pipeline layout"),
            bind_group_layouts: &[Some(&frame_layout), Some(&material_layout)],
            immediate_size: 0,
        });

        let mesh_module = module(device, "drape mesh.wgsl", shader_source!("mesh.wgsl"));
        let ground_module = module(device, "drape ground.wgsl", shader_source!("ground.wgsl"));
        let lines_module = module(device, "drape lines.wgsl", shader_source!("lines.wgsl"));
        let ell_module = module(
            device,
            "drape ellipsoid.wgsl",
            shader_source!("ellipsoid.wgsl"),
        );

        let pos_attr = wgpu::vertex_attr_array![0 => Float32x4];
        let nrm_attr = wgpu::vertex_attr_array![1 => Float32x4];
        let col_attr = wgpu::vertex_attr_array![2 => Float32x3];
        let uv_attr = wgpu::vertex_attr_array![3 => Float32x2];
        let model_attr = wgpu::vertex_attr_array![
            4 => Float32x4, 5 => Float32x4, 6 => Float32x4, 7 => Float32x4
        ];
        let mesh_buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: 16,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &pos_attr,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: 16,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &nrm_attr,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: 12,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &col_attr,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: 8,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &uv_attr,
            }),
            // Per instance: where a copy of the mesh stands (a column-major rigid transform).
            Some(wgpu::VertexBufferLayout {
                array_stride: 64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &model_attr,
            }),
        ];
        let line_attr = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x4];
        let line_buffers = [Some(wgpu::VertexBufferLayout {
            array_stride: size_of::<LineVertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &line_attr,
        })];
        let unit_attr = wgpu::vertex_attr_array![0 => Float32x3];
        let inst_attr = wgpu::vertex_attr_array![
            1 => Float32x3, 2 => Float32x3, 3 => Float32x3, 4 => Float32x3,
            5 => Float32x3, 6 => Float32x3, 7 => Float32x3
        ];
        let ell_buffers = [
            Some(wgpu::VertexBufferLayout {
                array_stride: 12,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &unit_attr,
            }),
            Some(wgpu::VertexBufferLayout {
                array_stride: size_of::<EllipsoidInstance>() as u64,
                step_mode: wgpu::VertexStepMode::Instance,
                attributes: &inst_attr,
            }),
        ];

        let build = |s: PipelineSpec<'_>| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(s.label),
                layout: Some(s.layout),
                vertex: wgpu::VertexState {
                    module: s.module,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: s.buffers,
                },
                primitive: wgpu::PrimitiveState {
                    topology: s.topology,
                    front_face: wgpu::FrontFace::Ccw,
                    cull_mode: s.cull,
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(s.depth_write),
                    depth_compare: Some(s.depth_compare),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: wgpu::MultisampleState {
                    count: sample_count,
                    ..Default::default()
                },
                fragment: Some(wgpu::FragmentState {
                    module: s.module,
                    entry_point: Some(s.fs_entry),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format,
                        blend: s.blend,
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            })
        };

        let opaque = |label, cull| PipelineSpec {
            label,
            module: &mesh_module,
            fs_entry: "fs_main",
            layout: &with_material,
            buffers: &mesh_buffers,
            topology: wgpu::PrimitiveTopology::TriangleList,
            cull,
            depth_write: true,
            depth_compare: wgpu::CompareFunction::Less,
            blend: None,
        };
        let mesh_single = build(opaque("drape mesh (culled)", Some(wgpu::Face::Back)));
        let mesh_double = build(opaque("drape mesh (double sided)", None));
        let ground = build(PipelineSpec {
            label: "drape ground",
            module: &ground_module,
            fs_entry: "fs_main",
            layout: &frame_only,
            buffers: &[],
            topology: wgpu::PrimitiveTopology::TriangleList,
            cull: None,
            depth_write: true,
            depth_compare: wgpu::CompareFunction::Less,
            blend: None,
        });
        let line_spec = |label, fs_entry, depth_compare| PipelineSpec {
            label,
            module: &lines_module,
            fs_entry,
            layout: &frame_only,
            buffers: &line_buffers,
            topology: wgpu::PrimitiveTopology::LineList,
            cull: None,
            depth_write: false,
            depth_compare,
            blend: Some(wgpu::BlendState::ALPHA_BLENDING),
        };
        let lines = build(line_spec(
            "drape lines",
            "fs_main",
            wgpu::CompareFunction::LessEqual,
        ));
        let lines_hidden = build(line_spec(
            "drape lines (occluded)",
            "fs_hidden",
            wgpu::CompareFunction::Greater,
        ));
        let ellipsoids = build(PipelineSpec {
            label: "drape transparent ellipsoids",
            module: &ell_module,
            fs_entry: "fs_main",
            layout: &frame_only,
            buffers: &ell_buffers,
            topology: wgpu::PrimitiveTopology::TriangleList,
            cull: Some(wgpu::Face::Back),
            depth_write: false,
            depth_compare: wgpu::CompareFunction::Less,
            blend: Some(wgpu::BlendState::ALPHA_BLENDING),
        });

        Self {
            frame_layout,
            material_layout,
            mesh_single,
            mesh_double,
            ground,
            lines,
            lines_hidden,
            ellipsoids,
        }
    }
}
