//! Glue between a loaded scene and the renderer: what to draw for the current frame, and the
//! scene's camera. Shared by the window, `drape render` and the offscreen tests, so all three
//! draw the same thing.

use glam::Vec3;

use crate::render::{
    self, Camera, EllipsoidDraw, EllipsoidStyle, FrameInput, Light, LineVertex, MeshFrame,
    MeshStatic, RenderSettings, Renderer,
};
use crate::scene::{EllipsoidView, LoadedScene, SceneFile};
use crate::sim::World;
use crate::view::heat::{self, Shading};

/// Particle colours by behaviour: sticky, free, geometric.
pub const BEHAVIOUR_COLORS: [[f32; 4]; 3] = [
    [1.0, 0.55, 0.1, 1.0],
    [0.2, 0.85, 0.35, 1.0],
    [0.55, 0.55, 0.6, 1.0],
];

/// Per-frame draw state for one scene; owns the renderer and reusable scratch buffers.
pub struct Presenter {
    /// The renderer.
    pub renderer: Renderer,
    ellipsoids: Vec<EllipsoidDraw>,
    lines: Vec<LineVertex>,
    particle_colors: Vec<[f32; 4]>,
    /// Mesh visibility (starts from the scene file).
    pub visible: Vec<bool>,
    /// Render settings (starts from the scene file).
    pub settings: RenderSettings,
    /// Draw springs.
    pub show_springs: bool,
    /// Draw particles.
    pub show_particles: bool,
    lights: Vec<Light>,
    /// Debug colouring of the meshes.
    pub shading: Shading,
    /// Draw the skeleton's bones as lines.
    pub show_skeleton: bool,
    /// A paint brush outline to draw: centre and radius, metres.
    pub brush: Option<(Vec3, f32)>,
    colors: Vec<Vec<[f32; 3]>>,
    /// Vertex normals of each mesh for drawing, from its current positions: the simulation
    /// keeps normals only where it needs them (wind, layers beneath others).
    normals: Vec<Vec<glam::Vec3A>>,
    scratch: Vec<f32>,
    face: FaceDraw,
    /// Draw the face (when the scene has one).
    pub face_visible: bool,
    /// Draw the face's feature points and muscles.
    pub face_overlays: bool,
    /// A crowd's other simulations' draw normals: per simulation, per mesh.
    crowd_normals: Vec<Vec<Vec<glam::Vec3A>>>,
    /// Per simulation of a crowd (the world itself first), where its copies stand in the
    /// world's frame this frame.
    instances: Vec<Vec<glam::Affine3A>>,
    /// A crowd's members by distance to the eye: (distance², simulation, placement).
    members: Vec<(f32, u32, u32)>,
}

/// The face's meshes in face space, and scratch for their world-space copies.
struct FaceDraw {
    /// (triangles as indices, rest positions, rest normals, rides on the jaw, colour, roughness)
    parts: Vec<FacePart>,
    mask_indices: Vec<u32>,
    mask_color: [f32; 3],
    mask_uvs: Vec<glam::Vec2>,
    texture: Option<image::RgbaImage>,
    pos: Vec<Vec<glam::Vec3A>>,
    nrm: Vec<Vec<glam::Vec3A>>,
    /// The mask's normals in face space (the face step leaves normals to drawing).
    mask_normals: Vec<glam::Vec3A>,
    /// The eyeballs' centres in face space (left, right): the eye parts turn about them.
    eye_centres: [glam::Vec3A; 2],
}

struct FacePart {
    name: String,
    indices: Vec<u32>,
    rest: Vec<glam::Vec3A>,
    normals: Vec<glam::Vec3A>,
    on_jaw: bool,
    /// Turns with an eyeball (0 left, 1 right): the eye and its iris.
    eye: Option<usize>,
    color: [f32; 3],
    roughness: f32,
    double_sided: bool,
}

impl FaceDraw {
    fn new(scene: &LoadedScene) -> Self {
        let Some(f) = (scene.world.face.as_ref()).zip(scene.face.as_ref()) else {
            return Self {
                parts: Vec::new(),
                mask_indices: Vec::new(),
                mask_color: [0.0; 3],
                mask_uvs: Vec::new(),
                texture: None,
                pos: Vec::new(),
                nrm: Vec::new(),
                mask_normals: Vec::new(),
                eye_centres: [glam::Vec3A::ZERO; 2],
            };
        };
        let (attached, loaded) = f;
        let mut parts = Vec::new();
        for look in &loaded.looks {
            let Some(m) = loaded.parts.extract_group(&look.group) else {
                continue;
            };
            let rest: Vec<glam::Vec3A> = m.positions.iter().map(|&p| p.into()).collect();
            let mut normals = vec![glam::Vec3A::Y; rest.len()];
            crate::geometry::compute_normals(&rest, &m.triangles, &mut normals);
            parts.push(FacePart {
                name: look.group.clone(),
                indices: m.triangles.as_flattened().to_vec(),
                rest,
                normals,
                on_jaw: look.on_jaw,
                eye: match look.group.as_str() {
                    "eye_l" | "iris_l" => Some(0),
                    "eye_r" | "iris_r" => Some(1),
                    _ => None,
                },
                color: [look.color.0, look.color.1, look.color.2],
                roughness: look.roughness,
                double_sided: look.double_sided,
            });
        }
        let n = 1 + parts.len();
        // Each eyeball's centre: the middle of its eye part.
        let mut eye_centres = [glam::Vec3A::ZERO; 2];
        for (side, name) in ["eye_l", "eye_r"].iter().enumerate() {
            if let Some(p) = parts.iter().find(|p| p.name == *name && !p.rest.is_empty()) {
                let (lo, hi) = p.rest.iter().fold(
                    (
                        glam::Vec3A::splat(f32::INFINITY),
                        glam::Vec3A::splat(f32::NEG_INFINITY),
                    ),
                    |(l, h), q| (l.min(*q), h.max(*q)),
                );
                eye_centres[side] = (lo + hi) * 0.5;
            }
        }
        Self {
            mask_indices: attached.sim.triangles.as_flattened().to_vec(),
            mask_color: if loaded.texture.is_some() {
                [1.0, 1.0, 1.0]
            } else {
                [0.62, 0.42, 0.32]
            },
            mask_uvs: attached.sim.uvs.clone(),
            texture: loaded.texture.clone(),
            pos: vec![Vec::new(); n],
            nrm: vec![Vec::new(); n],
            mask_normals: Vec::new(),
            eye_centres,
            parts,
        }
    }

    fn statics(&self) -> Vec<MeshStatic<'_>> {
        if self.mask_indices.is_empty() {
            return Vec::new();
        }
        let mut v = vec![MeshStatic {
            name: "face",
            indices: &self.mask_indices,
            vertex_count: (self.mask_indices.iter().max().map_or(0, |m| m + 1)),
            color: self.mask_color,
            double_sided: true,
            roughness: 0.6,
            uvs: Some(&self.mask_uvs),
            texture: self.texture.as_ref(),
        }];
        v.extend(self.parts.iter().map(|p| MeshStatic {
            name: &p.name,
            indices: &p.indices,
            vertex_count: p.rest.len() as u32,
            color: p.color,
            double_sided: p.double_sided,
            roughness: p.roughness,
            uvs: None,
            texture: None,
        }));
        v
    }

    /// World-space positions and normals of the mask and parts for the current frame.
    fn update(&mut self, world: &World) {
        let Some(f) = &world.face else {
            return;
        };
        if self.pos.is_empty() {
            return;
        }
        let to_world = f.to_world(&world.skinning);
        let jaw = to_world * f.sim.jaw_transform();
        let place = |pos: &mut Vec<glam::Vec3A>,
                     nrm: &mut Vec<glam::Vec3A>,
                     m: glam::Affine3A,
                     p: &[glam::Vec3A],
                     n: &[glam::Vec3A]| {
            pos.clear();
            pos.extend(p.iter().map(|&q| m.transform_point3a(q)));
            nrm.clear();
            nrm.extend(n.iter().map(|&q| m.transform_vector3a(q)));
        };
        self.mask_normals.resize(f.sim.pos.len(), glam::Vec3A::Z);
        crate::geometry::compute_normals(&f.sim.pos, &f.sim.triangles, &mut self.mask_normals);
        place(
            &mut self.pos[0],
            &mut self.nrm[0],
            to_world,
            &f.sim.pos,
            &self.mask_normals,
        );
        let turns = f.sim.eye_turns();
        for (k, part) in self.parts.iter().enumerate() {
            let m = match part.eye {
                Some(side) => {
                    let c = glam::Vec3::from(self.eye_centres[side]);
                    let r = turns[side];
                    to_world * glam::Affine3A::from_rotation_translation(r, c - r * c)
                }
                None if part.on_jaw => jaw,
                None => to_world,
            };
            place(
                &mut self.pos[k + 1],
                &mut self.nrm[k + 1],
                m,
                &part.rest,
                &part.normals,
            );
        }
    }
}

impl Presenter {
    /// Creates the renderer for a scene's meshes.
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat, scene: &LoadedScene) -> Self {
        let world = &scene.world;
        // Triangles of groups the face replaces are left out of their mesh.
        let covered: Vec<Option<Vec<u32>>> = world
            .meshes
            .iter()
            .zip(&scene.trimeshes)
            .map(|(m, tri)| {
                let face = scene.file.face.as_ref().filter(|f| f.visible)?;
                let hidden: Vec<u32> = face
                    .replaces
                    .iter()
                    .filter(|(mesh, _)| *mesh == m.name)
                    .filter_map(|(_, g)| tri.groups.iter().find(|(n, _)| n == g))
                    .flat_map(|(_, t)| t.iter().copied())
                    .collect();
                (!hidden.is_empty()).then(|| {
                    let mut keep = vec![true; m.triangles.len()];
                    for t in hidden {
                        if let Some(k) = keep.get_mut(t as usize) {
                            *k = false;
                        }
                    }
                    m.triangles
                        .iter()
                        .zip(keep)
                        .filter(|(_, k)| *k)
                        .flat_map(|(t, _)| *t)
                        .collect()
                })
            })
            .collect();
        let statics: Vec<MeshStatic<'_>> = world
            .meshes
            .iter()
            .zip(&scene.file.character.meshes)
            .zip(&covered)
            .map(|((m, d), cov)| MeshStatic {
                name: &m.name,
                indices: cov.as_deref().unwrap_or(bytemuck_indices(&m.triangles)),
                vertex_count: m.len() as u32,
                color: [d.material.color.0, d.material.color.1, d.material.color.2],
                double_sided: d.material.double_sided,
                roughness: d.material.roughness,
                uvs: None,
                texture: None,
            })
            .collect();
        let face = FaceDraw::new(scene);
        // A crowd's other simulations draw the same meshes.
        let crowd_statics: Vec<MeshStatic<'_>> = world
            .crowd
            .iter()
            .flat_map(|w| w.meshes.iter().zip(&statics))
            .map(|(_, s)| MeshStatic {
                name: s.name,
                indices: s.indices,
                vertex_count: s.vertex_count,
                color: s.color,
                double_sided: s.double_sided,
                roughness: s.roughness,
                uvs: None,
                texture: None,
            })
            .collect();
        let mut statics = statics;
        statics.extend(face.statics());
        statics.extend(crowd_statics);
        let renderer = Renderer::new(device, format, scene.file.render.msaa, &statics);
        Self {
            renderer,
            ellipsoids: Vec::with_capacity(world.ellipsoids.len()),
            lines: Vec::new(),
            particle_colors: Vec::new(),
            visible: scene
                .file
                .character
                .meshes
                .iter()
                .map(|m| m.visible)
                .collect(),
            settings: render_settings(&scene.file),
            show_springs: scene.file.render.springs,
            show_particles: scene.file.render.particles,
            lights: lights(&scene.file),
            shading: Shading::Material,
            show_skeleton: false,
            brush: None,
            colors: vec![Vec::new(); world.meshes.len()],
            normals: vec![Vec::new(); world.meshes.len()],
            scratch: Vec::new(),
            face_visible: scene.file.face.as_ref().is_some_and(|f| f.visible),
            face_overlays: false,
            face,
            crowd_normals: world
                .crowd
                .iter()
                .map(|w| vec![Vec::new(); w.meshes.len()])
                .collect(),
            instances: Vec::new(),
            members: Vec::new(),
        }
    }

    /// Records and submits the current frame of `world` into `view`.
    pub fn draw(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        view: &wgpu::TextureView,
        size: (u32, u32),
        world: &World,
        camera: Camera,
    ) {
        self.ellipsoids.clear();
        place_instances(world, &mut self.instances);
        if world.crowd.is_empty() && world.placements.is_empty() {
            self.ellipsoids
                .extend(world.ellipsoids.iter().map(|e| EllipsoidDraw {
                    center: e.center.into(),
                    axes: e.axes(),
                }));
        } else {
            let overlay = !matches!(self.settings.ellipsoids, EllipsoidStyle::Hidden);
            crowd_ellipsoids(
                world,
                (&self.instances, overlay),
                camera.eye,
                (&mut self.members, &mut self.ellipsoids),
            );
        }
        self.lines.clear();
        for (k, m) in world.meshes.iter().enumerate() {
            if !self.visible.get(k).copied().unwrap_or(true) {
                continue;
            }
            if self.show_springs {
                render::push_spring_lines(
                    &m.pos,
                    &m.springs[..m.structural_springs],
                    [0.9, 0.9, 0.3, 0.6],
                    &mut self.lines,
                );
            }
            if self.show_particles {
                self.particle_colors.clear();
                self.particle_colors
                    .extend(m.behaviour.iter().map(|b| BEHAVIOUR_COLORS[*b as usize]));
                render::push_particle_crosses(
                    &m.pos,
                    &self.particle_colors,
                    0.006,
                    &mut self.lines,
                );
            }
        }
        if self.show_skeleton {
            let joints = world.joint_world();
            for (j, &p) in world.body.skeleton.parents.iter().enumerate() {
                if let (Some(a), Some(b)) = (joints.get(j), joints.get(p as usize)) {
                    let color = [0.95, 0.95, 1.0, 0.9];
                    self.lines.push(LineVertex {
                        position: a.translation.into(),
                        color,
                    });
                    self.lines.push(LineVertex {
                        position: b.translation.into(),
                        color,
                    });
                }
            }
        }
        if let Some((centre, radius)) = self.brush {
            push_circle(&mut self.lines, centre, radius, camera.eye - camera.target);
        }
        self.colors.resize_with(world.meshes.len(), Vec::new);
        for (m, out) in world.meshes.iter().zip(self.colors.iter_mut()) {
            heat::colors(self.shading, m, &world.frames, &mut self.scratch, out);
        }
        self.face.update(world);
        if self.face_overlays {
            if let Some(f) = &world.face {
                let m = f.to_world(&world.skinning);
                // The skull and jaw ellipsoids join the ellipsoid overlay.
                for e in f.sim.skull.iter().chain(&f.sim.jaw) {
                    let axes = glam::Mat3::from_quat(e.rotation)
                        * glam::Mat3::from_diagonal(e.radii.into());
                    self.ellipsoids.push(EllipsoidDraw {
                        center: m.transform_point3a(e.center).into(),
                        axes: glam::Mat3::from(m.matrix3) * axes,
                    });
                }
                let pts: Vec<glam::Vec3A> = f
                    .sim
                    .points
                    .iter()
                    .map(|(_, v)| m.transform_point3a(f.sim.pos[*v as usize]))
                    .collect();
                let colors = vec![[1.0, 0.2, 0.2, 1.0]; pts.len()];
                render::push_particle_crosses(&pts, &colors, 0.003, &mut self.lines);
                let muscle_springs = &f.sim.springs[f.sim.edge_springs..];
                let world_pos: Vec<glam::Vec3A> =
                    f.sim.pos.iter().map(|&p| m.transform_point3a(p)).collect();
                render::push_spring_lines(
                    &world_pos,
                    muscle_springs,
                    [0.3, 0.5, 1.0, 0.7],
                    &mut self.lines,
                );
            }
        }
        self.normals.resize_with(world.meshes.len(), Vec::new);
        for (k, (m, n)) in world.meshes.iter().zip(&mut self.normals).enumerate() {
            n.resize(m.len(), glam::Vec3A::Y);
            crate::geometry::compute_normals(world.shown(k), &m.triangles, n);
        }
        for (w, normals) in world.crowd.iter().zip(&mut self.crowd_normals) {
            normals.resize_with(w.meshes.len(), Vec::new);
            for (k, (m, n)) in w.meshes.iter().zip(normals.iter_mut()).enumerate() {
                n.resize(m.len(), glam::Vec3A::Y);
                crate::geometry::compute_normals(w.shown(k), &m.triangles, n);
            }
        }
        let main_instances = self.instances[0].as_slice();
        let mut frames: Vec<MeshFrame<'_>> = world
            .meshes
            .iter()
            .zip(self.colors.iter().zip(&self.normals))
            .enumerate()
            .map(|(k, (m, (c, n)))| MeshFrame {
                positions: world.shown(k),
                normals: n,
                visible: self.visible.get(k).copied().unwrap_or(true),
                vertex_colors: (c.len() == m.len()).then_some(c.as_slice()),
                instances: main_instances,
            })
            .collect();
        for (p, n) in self.face.pos.iter().zip(&self.face.nrm) {
            frames.push(MeshFrame {
                positions: p,
                normals: n,
                visible: self.face_visible && !p.is_empty(),
                vertex_colors: None,
                instances: &[],
            });
        }
        for ((w, normals), instances) in world
            .crowd
            .iter()
            .zip(&self.crowd_normals)
            .zip(&self.instances[1..])
        {
            for (k, n) in normals.iter().enumerate() {
                frames.push(MeshFrame {
                    positions: w.shown(k),
                    normals: n,
                    visible: self.visible.get(k).copied().unwrap_or(true),
                    vertex_colors: None,
                    instances,
                });
            }
        }
        let input = FrameInput {
            camera,
            lights: &self.lights,
            meshes: &frames,
            ellipsoids: &self.ellipsoids,
            lines: &self.lines,
            settings: &self.settings,
        };
        self.renderer
            .render(device, queue, view, size.0, size.1, &input);
    }

    /// The frame input for offscreen rendering (same content as [`Presenter::draw`]).
    pub fn draw_offscreen(
        &mut self,
        ctx: &crate::gpu::GpuContext,
        target: &mut render::Offscreen,
        world: &World,
        camera: Camera,
    ) -> Result<image::RgbaImage, crate::gpu::GpuError> {
        let (w, h) = target.size();
        self.draw(
            &ctx.device,
            &ctx.queue,
            target.view(),
            (w, h),
            world,
            camera,
        );
        target.read(ctx)
    }
}

/// A circle of `radius` about `centre`, facing `towards` (drawn on top of the scene).
fn push_circle(lines: &mut Vec<LineVertex>, centre: Vec3, radius: f32, towards: Vec3) {
    let n = towards.try_normalize().unwrap_or(Vec3::Z);
    let (u, v) = n.any_orthonormal_pair();
    // Lifted towards the viewer by its radius so the surface it lies on does not hide half
    // of it.
    let centre = centre + n * radius;
    const SEGMENTS: usize = 40;
    let color = [1.0, 1.0, 1.0, 0.95];
    let at = |k: usize| {
        let a = k as f32 / SEGMENTS as f32 * std::f32::consts::TAU;
        centre + (u * a.cos() + v * a.sin()) * radius
    };
    for k in 0..SEGMENTS {
        for p in [at(k), at(k + 1)] {
            lines.push(LineVertex {
                position: p.into(),
                color,
            });
        }
    }
}

fn bytemuck_indices(tris: &[[u32; 3]]) -> &[u32] {
    tris.as_flattened()
}

/// Render settings from a scene file.
pub fn render_settings(file: &SceneFile) -> RenderSettings {
    let r = &file.render;
    RenderSettings {
        background: [r.background.0, r.background.1, r.background.2],
        ground: r.ground,
        ellipsoids: match r.ellipsoids {
            EllipsoidView::Hidden => EllipsoidStyle::Hidden,
            EllipsoidView::Wireframe => EllipsoidStyle::Wireframe,
            EllipsoidView::Transparent => EllipsoidStyle::Transparent,
        },
    }
}

/// Lights from a scene file.
pub fn lights(file: &SceneFile) -> Vec<Light> {
    file.lights
        .iter()
        .take(4)
        .map(|l| Light {
            direction: l.direction.normalize_or(Vec3::Y),
            color: [l.color.0, l.color.1, l.color.2],
            intensity: l.intensity,
        })
        .collect()
}

/// How far the character's root has travelled since the rest pose: the offset a following
/// camera adds. Over the ground all of it; vertically only what goes past a dead zone (15 cm
/// up, 50 cm down), so a walk's bob and a squat keep a steady camera while a jump or a climb
/// stays in frame.
pub fn follow_shift(world: &World) -> Vec3 {
    const UP_M: f32 = 0.15;
    const DOWN_M: f32 = 0.5;
    let r = world.root_position();
    let r0 = world
        .body
        .skeleton
        .rest_world
        .first()
        .map_or(Vec3::ZERO, |m| m.translation.into());
    let dy = r.y - r0.y;
    let y = if dy > UP_M {
        dy - UP_M
    } else if dy < -DOWN_M {
        dy + DOWN_M
    } else {
        0.0
    };
    Vec3::new(r.x - r0.x, y, r.z - r0.z)
}

/// What turns a point in scene coordinates into the world's (which follow the character in
/// whole metres, see `World::origin`): a camera fixed in the scene adds it.
pub fn origin_shift(world: &World) -> Vec3 {
    -world.origin.as_vec3()
}

/// The scene's camera for the world's current pose: when `follow` is set, eye and target keep
/// their offset to the character's root as it walks.
pub fn scene_camera(file: &SceneFile, world: &World) -> Camera {
    let c = &file.camera;
    let shift = if c.follow {
        follow_shift(world)
    } else {
        origin_shift(world)
    };
    Camera {
        eye: c.eye + shift,
        target: c.target + shift,
        up: Vec3::Y,
        fov_y_deg: c.fov_deg,
        near: 0.05,
        far: 100.0,
        projection: Default::default(),
    }
}

/// Where each simulation's copies stand in `world`'s frame (per simulation, the world
/// first, into `out`): its placements, carried by its own origin and brought into the
/// world's (each recentres under its character).
fn place_instances(world: &World, out: &mut Vec<Vec<glam::Affine3A>>) {
    out.resize_with(1 + world.crowd.len(), Vec::new);
    let back = glam::Affine3A::from_translation(-world.origin.as_vec3());
    for (out, w) in out
        .iter_mut()
        .zip(std::iter::once(world).chain(&world.crowd))
    {
        let own = glam::Affine3A::from_translation(w.origin.as_vec3());
        out.clear();
        out.extend(w.placements.iter().map(|p| back * *p * own));
    }
}

/// The feet of the crowd's members nearest `eye` (`instances`: per simulation, where its
/// copies stand), as many as the ground's contact shading takes, so the crowd stands on the
/// floor where it is seen closest (the ground shades with the first
/// [`render::MAX_SHADING_ELLIPSOIDS`] of the list), added to `out`; then, with `overlay`,
/// the rest of every member's ellipsoids at its place. `members` is scratch.
fn crowd_ellipsoids(
    world: &World,
    (instances, overlay): (&[Vec<glam::Affine3A>], bool),
    eye: glam::Vec3,
    (members, out): (&mut Vec<(f32, u32, u32)>, &mut Vec<EllipsoidDraw>),
) {
    // (distance² to the eye, simulation, placement) of every member.
    members.clear();
    for (s, places) in instances.iter().enumerate() {
        for (k, p) in places.iter().enumerate() {
            let d = Vec3::from(p.translation).distance_squared(eye);
            members.push((d, s as u32, k as u32));
        }
    }
    let near = members.len().min(render::MAX_SHADING_ELLIPSOIDS / 2);
    if near > 0 && near < members.len() {
        members.select_nth_unstable_by(near - 1, |a, b| a.0.total_cmp(&b.0));
    }
    let sim = |s: u32| {
        if s == 0 {
            world
        } else {
            &world.crowd[s as usize - 1]
        }
    };
    let draw = |e: &crate::geometry::Ellipsoid, at: &glam::Affine3A| EllipsoidDraw {
        center: at.transform_point3a(e.center).into(),
        axes: glam::Mat3::from(at.matrix3) * e.axes(),
    };
    // A character's feet: its two lowest parts (`usize::MAX` for none), by their lowest
    // points (the centre less the length of the axes' vertical parts).
    let feet = |w: &World| {
        let mut best = [(f32::INFINITY, usize::MAX); 2];
        for (j, e) in w.ellipsoids.iter().enumerate() {
            let low = e.center.y - lowest_below_centre(&e.axes());
            if low < best[0].0 {
                best = [(low, j), best[0]];
            } else if low < best[1].0 {
                best[1] = (low, j);
            }
        }
        best.map(|(_, j)| j)
    };
    for &(_, s, k) in &members[..near] {
        let (w, at) = (sim(s), &instances[s as usize][k as usize]);
        for j in feet(w) {
            if let Some(e) = w.ellipsoids.get(j) {
                out.push(draw(e, at));
            }
        }
    }
    if !overlay {
        return;
    }
    for (i, &(_, s, k)) in members.iter().enumerate() {
        let (w, at) = (sim(s), &instances[s as usize][k as usize]);
        let skip = if i < near { feet(w) } else { [usize::MAX; 2] };
        for (j, e) in w.ellipsoids.iter().enumerate() {
            if !skip.contains(&j) {
                out.push(draw(e, at));
            }
        }
    }
}

/// How far below its centre an ellipsoid of semi-axes `axes` (columns) reaches.
fn lowest_below_centre(axes: &glam::Mat3) -> f32 {
    axes.row(1).length()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_crowd_shades_the_ground_with_the_feet_of_the_members_nearest_the_eye() {
        let mut s = crate::scene::load_scene(
            &crate::scene::FsSource,
            &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/crowd.ron"),
        )
        .expect("the shipped crowd loads");
        let w = &mut s.world;
        w.step();
        let mut instances = Vec::new();
        place_instances(w, &mut instances);
        let eye = Vec3::new(-3.2, 1.1, 3.2);
        let (mut members, mut out) = (Vec::new(), Vec::new());
        crowd_ellipsoids(w, (&instances, false), eye, (&mut members, &mut out));
        assert_eq!(
            out.len(),
            render::MAX_SHADING_ELLIPSOIDS,
            "the nearest feet alone"
        );
        let feet = out.clone();
        out.clear();
        crowd_ellipsoids(w, (&instances, true), eye, (&mut members, &mut out));
        let parts = w.ellipsoids.len();
        assert_eq!(out.len(), 100 * parts, "every member's every part, once");
        assert_eq!(out[..feet.len()], feet[..]);
        // The first 32 are 16 members' feet: on the floor, and no farther from the eye
        // than any member's place.
        let places: Vec<Vec3> = instances
            .iter()
            .flatten()
            .map(|p: &glam::Affine3A| Vec3::from(p.translation))
            .collect();
        let mut by_distance: Vec<f32> = places.iter().map(|p| p.distance(eye)).collect();
        by_distance.sort_by(f32::total_cmp);
        for e in &out[..render::MAX_SHADING_ELLIPSOIDS] {
            // The lowest parts: a foot, or a standing leg's shin while the other foot swings.
            let bottom = e.center.y - lowest_below_centre(&e.axes);
            assert!(bottom < 0.2, "not near the floor: {e:?}");
            let place = places
                .iter()
                .min_by(|a, b| {
                    let flat =
                        |p: &&Vec3| Vec3::new(p.x - e.center.x, 0.0, p.z - e.center.z).length();
                    flat(a).total_cmp(&flat(b))
                })
                .copied()
                .unwrap_or_default();
            assert!(
                place.distance(eye) <= by_distance[15] + 1e-4,
                "{place} is not among the nearest"
            );
        }
        // Past them, the rest of the crowd for the overlay, feet and all.
        assert!(out[render::MAX_SHADING_ELLIPSOIDS..]
            .iter()
            .any(|e| e.center.y > 1.2));
    }
}
