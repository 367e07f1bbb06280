//! The interactive window: plays a scene at a fixed 60 Hz simulation step, independent of the
//! render rate. Left-drag orbits, wheel zooms, Space pauses.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use drape::gpu::GpuContext;
use drape::present::{scene_camera, Presenter};
use drape::render::Camera;
use drape::scene::LoadedScene;
use glam::Vec3;
use winit::application::ApplicationHandler;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

/// Opens the window on a scene (the built-in default when `path` is `None`).
pub fn run(path: Option<PathBuf>) -> Result<()> {
    let scene = crate::load(path.as_deref())?;
    let has_display =
        std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some();
    if !has_display && cfg!(target_os = "linux") {
        return Err(crate::bad(
            "no display (neither DISPLAY nor WAYLAND_DISPLAY is set): use `drape render [SCENE.ron] --frames N --out DIR` to render offscreen",
        ));
    }
    let event_loop = EventLoop::new()
        .context("cannot open the window system; without a display use `drape render`")?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut app = App {
        scene,
        gfx: None,
        error: None,
        orbit: Orbit::default(),
        paused: false,
        accumulator: 0.0,
        last: Instant::now(),
        dragging: false,
        cursor: None,
    };
    app.orbit = Orbit::from_camera(&scene_camera(&app.scene.file, &app.scene.world));
    event_loop
        .run_app(&mut app)
        .context("window event loop failed")?;
    match app.error {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

struct Gfx {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    ctx: GpuContext,
    presenter: Presenter,
}

/// Orbit camera around a target, relative to the scene camera's follow offset.
#[derive(Clone, Copy, Debug, Default)]
struct Orbit {
    yaw: f32,
    pitch: f32,
    distance: f32,
    fov: f32,
}

impl Orbit {
    fn from_camera(c: &Camera) -> Self {
        let d = c.eye - c.target;
        let distance = d.length().max(0.1);
        Self {
            yaw: d.x.atan2(d.z),
            pitch: (d.y / distance).asin(),
            distance,
            fov: c.fov_y_deg,
        }
    }

    fn camera(&self, target: Vec3) -> Camera {
        let dir = Vec3::new(
            self.pitch.cos() * self.yaw.sin(),
            self.pitch.sin(),
            self.pitch.cos() * self.yaw.cos(),
        );
        Camera {
            eye: target + dir * self.distance,
            target,
            up: Vec3::Y,
            fov_y_deg: self.fov,
            near: 0.05,
            far: 100.0,
            projection: Default::default(),
        }
    }
}

struct App {
    scene: LoadedScene,
    gfx: Option<Gfx>,
    error: Option<anyhow::Error>,
    orbit: Orbit,
    paused: bool,
    accumulator: f64,
    last: Instant,
    dragging: bool,
    cursor: Option<(f64, f64)>,
}

impl App {
    fn init(&mut self, event_loop: &ActiveEventLoop) -> Result<Gfx> {
        let attrs = Window::default_attributes()
            .with_title(format!("Drape — {}", self.scene.file.name))
            .with_inner_size(winit::dpi::LogicalSize::new(
                self.scene.file.render.width,
                self.scene.file.render.height,
            ));
        let window = Arc::new(
            event_loop
                .create_window(attrs)
                .context("cannot create a window")?,
        );
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_with_display_handle_from_env(
                Box::new(event_loop.owned_display_handle()),
            ));
        let surface = instance
            .create_surface(window.clone())
            .context("cannot create a drawing surface for the window")?;
        let ctx = GpuContext::for_surface(instance, &surface)?;
        let size = window.inner_size();
        let caps = surface.get_capabilities(&ctx.adapter);
        let format = caps
            .formats
            .iter()
            .copied()
            .find(|f| f.is_srgb())
            .or_else(|| caps.formats.first().copied())
            .context("the window surface offers no formats")?;
        let mut config = surface
            .get_default_config(&ctx.adapter, size.width.max(1), size.height.max(1))
            .context("the window surface is not supported by the adapter")?;
        config.format = format;
        config.present_mode = wgpu::PresentMode::AutoVsync;
        surface.configure(&ctx.device, &config);
        let presenter = Presenter::new(&ctx.device, format, &self.scene);
        Ok(Gfx {
            window,
            surface,
            config,
            ctx,
            presenter,
        })
    }

    fn advance(&mut self) {
        let now = Instant::now();
        let dt = (now - self.last).as_secs_f64().min(0.25);
        self.last = now;
        if self.paused {
            return;
        }
        self.accumulator += dt;
        let step = self.scene.world.solver.frame_dt as f64;
        // A fixed simulation step, whatever the render rate; at most a few steps per redraw so
        // a slow frame cannot snowball.
        let mut n = 0;
        while self.accumulator >= step && n < 4 {
            self.scene.world.step();
            self.accumulator -= step;
            n += 1;
        }
        if n == 4 {
            self.accumulator = 0.0;
        }
    }

    fn redraw(&mut self) {
        self.advance();
        let target = scene_camera(&self.scene.file, &self.scene.world).target;
        let camera = self.orbit.camera(target);
        let Some(g) = self.gfx.as_mut() else { return };
        let frame = match g.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(f)
            | wgpu::CurrentSurfaceTexture::Suboptimal(f) => f,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                g.surface.configure(&g.ctx.device, &g.config);
                return;
            }
            _ => return,
        };
        let view = frame
            .texture
            .create_view(&wgpu::TextureViewDescriptor::default());
        g.presenter.draw(
            &g.ctx.device,
            &g.ctx.queue,
            &view,
            (g.config.width, g.config.height),
            &self.scene.world,
            camera,
        );
        g.ctx.queue.present(frame);
        g.window.request_redraw();
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gfx.is_some() {
            return;
        }
        match self.init(event_loop) {
            Ok(g) => {
                g.window.request_redraw();
                self.gfx = Some(g);
                self.last = Instant::now();
            }
            Err(e) => {
                self.error = Some(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                if let Some(g) = self.gfx.as_mut() {
                    g.config.width = size.width.max(1);
                    g.config.height = size.height.max(1);
                    g.surface.configure(&g.ctx.device, &g.config);
                    g.window.request_redraw();
                }
            }
            WindowEvent::RedrawRequested => self.redraw(),
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                match event.logical_key {
                    Key::Named(NamedKey::Space) => self.paused = !self.paused,
                    Key::Named(NamedKey::Escape) => event_loop.exit(),
                    _ => {}
                }
            }
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Left | MouseButton::Middle,
                ..
            } => {
                self.dragging = state == ElementState::Pressed;
            }
            WindowEvent::CursorMoved { position, .. } => {
                if let (true, Some((x, y))) = (self.dragging, self.cursor) {
                    self.orbit.yaw -= ((position.x - x) * 0.008) as f32;
                    self.orbit.pitch =
                        (self.orbit.pitch + ((position.y - y) * 0.008) as f32).clamp(-1.4, 1.4);
                }
                self.cursor = Some((position.x, position.y));
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y,
                    MouseScrollDelta::PixelDelta(p) => (p.y / 40.0) as f32,
                };
                self.orbit.distance = (self.orbit.distance * (1.0 - 0.1 * lines)).clamp(0.3, 30.0);
            }
            _ => {}
        }
    }
}
