//! The animator's viewer: a winit window with egui panels around a 3D view. The 3D view is
//! rendered by the same [`Presenter`] as `drape render` into a texture that egui shows;
//! the simulation advances in fixed 60 Hz frames through the frame cache.

#[cfg(feature = "audio")]
mod audio;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result};
use drape::gpu::GpuContext;
use drape::present::Presenter;
use drape::render::{EllipsoidStyle, Offscreen};
use drape::scene::EllipsoidView;
use drape::view::Document;
use winit::application::ApplicationHandler;
use winit::event::WindowEvent;
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::window::{Window, WindowId};

use drape::ui::{self, install_fonts, Viewer};

/// How the viewer was started.
#[derive(Clone, Debug, Default)]
pub struct ViewOptions {
    /// Scene to open; the built-in default when `None`.
    pub scene: Option<PathBuf>,
    /// Exit after drawing this many frames.
    pub exit_after_frames: Option<u64>,
    /// Save the window's last image here before exiting.
    pub screenshot: Option<PathBuf>,
    /// A motion file to play instead of the scene's clip.
    pub motion: Option<PathBuf>,
    /// Start in the joint editor.
    pub edit_joints: bool,
}

/// Opens the window.
pub fn run(opts: ViewOptions) -> Result<()> {
    let doc = match &opts.scene {
        Some(p) => Document::open_with(p, opts.motion.as_deref())?,
        None => Document::builtin_with(opts.motion.as_deref())?,
    };
    if opts.edit_joints && drape::view::JointEdit::for_scene(&doc.scene).is_none() {
        return Err(crate::bad(format!(
            "--edit-joints: {} was not written by `drape fit` (expected joints.json and skeleton.ron beside it): fit the body first",
            doc.path().display()
        )));
    }
    let has_display =
        std::env::var_os("DISPLAY").is_some() || std::env::var_os("WAYLAND_DISPLAY").is_some();
    if !has_display && cfg!(target_os = "linux") {
        // The machine lacks a display; the input was fine, so this is exit 1, not 2.
        return Err(anyhow::anyhow!(
            "no display (neither DISPLAY nor WAYLAND_DISPLAY is set): use `drape render [SCENE.ron] --frames N --out DIR` to render offscreen, or run under Xvfb",
        ));
    }
    let event_loop = EventLoop::new()
        .context("cannot open the window system; without a display use `drape render`")?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut viewer = Viewer::new(doc);
    if opts.edit_joints {
        viewer.set_joint_editing(true);
    }
    let mut app = App {
        viewer,
        gfx: None,
        error: None,
        last: Instant::now(),
        opts,
        screenshot_written: false,
        ui_total_ms: 0.0,
        #[cfg(feature = "audio")]
        audio: None,
        sound_told: None,
    };
    event_loop
        .run_app(&mut app)
        .context("window event loop failed")?;
    if let Some(e) = app.error {
        return Err(e);
    }
    let frames = app.viewer.frames_drawn.max(1);
    let t = &app.viewer.timings;
    eprintln!(
        "drape: drew {} frames at {:.1} fps; UI {:.3} ms CPU a frame on average (last {:.3}); simulation {:.3} ms, upload {:.3} ms, draw {:.2} ms",
        app.viewer.frames_drawn,
        t.fps,
        app.ui_total_ms / frames as f64,
        t.ui,
        t.pose + t.geometric + t.springs + t.projection,
        t.upload,
        t.draw
    );
    if app.opts.screenshot.is_some()
        && app.opts.exit_after_frames.is_some()
        && !app.screenshot_written
    {
        anyhow::bail!("the window closed before the screenshot was taken");
    }
    Ok(())
}

struct Gfx {
    window: Arc<Window>,
    surface: wgpu::Surface<'static>,
    config: wgpu::SurfaceConfiguration,
    ctx: GpuContext,
    egui: egui_winit::State,
    egui_renderer: egui_wgpu::Renderer,
    presenter: Presenter,
    view: Offscreen,
    view_texture: egui::TextureId,
    /// Target of the recording in progress, kept between its frames.
    record_target: Option<Offscreen>,
}

struct App {
    viewer: Viewer,
    gfx: Option<Gfx>,
    error: Option<anyhow::Error>,
    last: Instant,
    opts: ViewOptions,
    screenshot_written: bool,
    /// Sum of the UI's CPU milliseconds over every frame drawn.
    ui_total_ms: f64,
    /// The face's sound on the output device.
    #[cfg(feature = "audio")]
    audio: Option<audio::AudioOut>,
    /// The sound last reported on (opened or refused), so each is told once.
    sound_told: Option<Arc<drape::face::audio::Audio>>,
}

impl App {
    /// Keeps the face's sound playing with the frame shown: opened when the scene gains
    /// one, dropped when it loses it, silent while time stands, at other speeds than real
    /// time, while recording and past the end of the face's track.
    fn sync_audio(&mut self) {
        let v = &mut self.viewer;
        let sound = v.doc.scene.face.as_ref().and_then(|f| f.audio.clone());
        let Some(sound) = sound else {
            #[cfg(feature = "audio")]
            {
                self.audio = None;
            }
            self.sound_told = None;
            return;
        };
        let new = !self
            .sound_told
            .as_ref()
            .is_some_and(|s| Arc::ptr_eq(s, &sound));
        if new {
            self.sound_told = Some(sound.clone());
            #[cfg(feature = "audio")]
            match audio::AudioOut::open(sound.clone()) {
                Ok(out) => {
                    v.say(
                        format!(
                            "speech: {:.1} s of sound on {}",
                            sound.duration(),
                            out.device
                        ),
                        false,
                    );
                    self.audio = Some(out);
                }
                Err(e) => {
                    self.audio = None;
                    v.say(e, true);
                }
            }
            #[cfg(not(feature = "audio"))]
            v.say(
                "this build has no sound (built without the `audio` feature): the face plays silently",
                true,
            );
        }
        #[cfg(feature = "audio")]
        if let (Some(out), Some(face)) = (&self.audio, v.doc.scene.world.face.as_ref()) {
            let track = &face.sim.track;
            let frame = face.sim.frame;
            let running = v.playback.playing
                && v.playback.speed == 1.0
                && v.recording.is_none()
                && frame + 1 < track.len();
            out.sync(frame as f64 / f64::from(track.fps.max(1.0)), running);
        }
    }
}

/// CPU time of the calling thread, milliseconds.
#[cfg(unix)]
fn thread_cpu_ms() -> f64 {
    let t = rustix::time::clock_gettime(rustix::time::ClockId::ThreadCPUTime);
    t.tv_sec as f64 * 1e3 + t.tv_nsec as f64 * 1e-6
}

/// Wall time where thread CPU time is not available, milliseconds.
#[cfg(not(unix))]
fn thread_cpu_ms() -> f64 {
    use std::sync::OnceLock;
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_secs_f64() * 1e3
}

impl App {
    fn init(&mut self, event_loop: &ActiveEventLoop) -> Result<Gfx> {
        let render = &self.viewer.doc.scene.file.render;
        let attrs = Window::default_attributes()
            .with_title(format!("Drape — {}", self.viewer.doc.scene.file.name))
            .with_inner_size(winit::dpi::LogicalSize::new(
                render.width.max(960),
                render.height.max(600),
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

        let egui_ctx = egui::Context::default();
        install_fonts(&egui_ctx);
        egui_ctx.set_visuals(egui::Visuals::dark());
        let egui = egui_winit::State::new(
            egui_ctx,
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            Some(ctx.device.limits().max_texture_dimension_2d as usize),
        );
        let mut egui_renderer =
            egui_wgpu::Renderer::new(&ctx.device, format, egui_wgpu::RendererOptions::default());
        let presenter = Presenter::new(&ctx.device, Offscreen::format(), &self.viewer.doc.scene);
        let view = Offscreen::new(&ctx, 16, 16);
        let view_texture = egui_renderer.register_native_texture(
            &ctx.device,
            view.view(),
            wgpu::FilterMode::Linear,
        );
        self.viewer.scene_changed = false;
        Ok(Gfx {
            window,
            surface,
            config,
            ctx,
            egui,
            egui_renderer,
            presenter,
            view,
            view_texture,
            record_target: None,
        })
    }

    fn redraw(&mut self, event_loop: &ActiveEventLoop) {
        let now = Instant::now();
        let dt = (now - self.last).as_secs_f64().min(0.25);
        self.last = now;
        let v = &mut self.viewer;
        v.timings.frame_interval(dt);
        v.tick(dt);
        self.sync_audio();
        let v = &mut self.viewer;
        let Some(g) = self.gfx.as_mut() else { return };

        // The UI, timed as the panel reports it: building, layout and tessellation, in CPU
        // time of this thread (a software rasteriser shares the cores, so wall time would
        // charge its work to the UI).
        let t_ui = thread_cpu_ms();
        let raw = g.egui.take_egui_input(&g.window);
        let ectx = g.egui.egui_ctx().clone();
        let texture = g.view_texture;
        let out = ectx.run_ui(raw, |ui| ui::build(ui, v, texture));
        let egui::FullOutput {
            platform_output,
            mut textures_delta,
            shapes,
            pixels_per_point,
            ..
        } = out;
        g.egui.handle_platform_output(&g.window, platform_output);
        let prims = ectx.tessellate(shapes, pixels_per_point);
        let ui_ms = thread_cpu_ms() - t_ui;
        self.ui_total_ms += ui_ms;

        if v.scene_changed {
            g.presenter = Presenter::new(&g.ctx.device, Offscreen::format(), &v.doc.scene);
            g.window
                .set_title(&format!("Drape — {}", v.doc.scene.file.name));
            v.scene_changed = false;
        }
        // Recording: one more frame of the range per redraw, rendered at the view's size.
        if v.recording.is_some() {
            record_step(g, v);
        }

        // The 3D view, into its own texture at the size the layout gave it.
        if g.view.size() != v.view_px {
            g.view = Offscreen::new(&g.ctx, v.view_px.0, v.view_px.1);
            g.egui_renderer.update_egui_texture_from_wgpu_texture(
                &g.ctx.device,
                g.view.view(),
                wgpu::FilterMode::Linear,
                g.view_texture,
            );
        }
        sync_presenter(&mut g.presenter, v);
        let camera = v.camera();
        g.presenter.draw(
            &g.ctx.device,
            &g.ctx.queue,
            g.view.view(),
            g.view.size(),
            &v.doc.scene.world,
            camera,
        );
        let upload_ms = g.presenter.renderer.last_upload_ms;
        let mut draw_ms = g.presenter.renderer.last_draw_ms;

        // egui over the window.
        let t_draw = Instant::now();
        for (id, deltas) in &textures_delta.set {
            for delta in deltas {
                g.egui_renderer
                    .update_texture(&g.ctx.device, &g.ctx.queue, *id, delta);
            }
        }
        let screen = egui_wgpu::ScreenDescriptor {
            size_in_pixels: [g.config.width, g.config.height],
            pixels_per_point,
        };
        let frame = match g.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(f)
            | wgpu::CurrentSurfaceTexture::Suboptimal(f) => Some(f),
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                g.surface.configure(&g.ctx.device, &g.config);
                None
            }
            _ => None,
        };
        if let Some(frame) = frame {
            let target = frame
                .texture
                .create_view(&wgpu::TextureViewDescriptor::default());
            paint_egui(g, &prims, &screen, &target);
            g.ctx.queue.present(frame);
            v.frames_drawn += 1;
        }
        // A screenshot renders the same UI again into a texture that can be read back.
        let exit_now = self
            .opts
            .exit_after_frames
            .is_some_and(|n| v.frames_drawn >= n);
        if exit_now {
            if let Some(p) = self.opts.screenshot.clone() {
                v.screenshot = Some(p);
            }
        }
        if let Some(path) = v.screenshot.take() {
            let mut shot =
                Offscreen::with_format(&g.ctx, g.config.width, g.config.height, g.config.format);
            let view = shot.view().clone();
            paint_egui(g, &prims, &screen, &view);
            let saved = shot
                .read(&g.ctx)
                .map_err(anyhow::Error::from)
                .and_then(|img| {
                    img.save(&path)
                        .with_context(|| format!("{}: cannot write PNG", path.display()))
                });
            match saved {
                Ok(()) => {
                    self.screenshot_written = true;
                    v.say(format!("screenshot saved to {}", path.display()), false);
                }
                Err(e) => {
                    v.say(format!("{e:#}"), true);
                    if exit_now {
                        self.error = Some(e);
                    }
                }
            }
            let _ = &mut shot;
        }
        for id in &textures_delta.free {
            g.egui_renderer.free_texture(id);
        }
        // Applied above; egui checks in debug builds that none is dropped unapplied.
        textures_delta.clear();
        draw_ms += t_draw.elapsed().as_secs_f64() * 1e3;
        v.timings.render(upload_ms, draw_ms, ui_ms);
        if exit_now {
            event_loop.exit();
            return;
        }
        g.window.request_redraw();
    }
}

/// Draws the tessellated UI into `target`, clearing it first.
fn paint_egui(
    g: &mut Gfx,
    prims: &[egui::ClippedPrimitive],
    screen: &egui_wgpu::ScreenDescriptor,
    target: &wgpu::TextureView,
) {
    let mut encoder = g
        .ctx
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("drape ui"),
        });
    let extra =
        g.egui_renderer
            .update_buffers(&g.ctx.device, &g.ctx.queue, &mut encoder, prims, screen);
    {
        let pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("drape ui"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(wgpu::Color {
                        r: 0.02,
                        g: 0.02,
                        b: 0.02,
                        a: 1.0,
                    }),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        let mut pass = pass.forget_lifetime();
        g.egui_renderer.render(&mut pass, prims, screen);
    }
    g.ctx
        .queue
        .submit(extra.into_iter().chain(std::iter::once(encoder.finish())));
}

/// The viewer's view settings onto the presenter.
fn sync_presenter(p: &mut Presenter, v: &Viewer) {
    p.visible.clone_from(&v.visible);
    p.settings.ellipsoids = match v.ellipsoids {
        EllipsoidView::Hidden => EllipsoidStyle::Hidden,
        EllipsoidView::Wireframe => EllipsoidStyle::Wireframe,
        EllipsoidView::Transparent => EllipsoidStyle::Transparent,
    };
    p.show_springs = v.springs;
    p.show_particles = v.particles;
    p.show_skeleton = v.skeleton;
    p.shading = v.shading;
    p.face_visible = v.doc.scene.file.face.as_ref().is_some_and(|f| f.visible);
    p.face_overlays = v.face_overlays;
    p.brush = if v.paint.enabled {
        v.paint.hover.map(|h| (h, v.paint.brush.radius))
    } else {
        None
    };
}

/// One frame of a recording: simulate the next frame, render the 3D view offscreen, write it.
fn record_step(g: &mut Gfx, v: &mut Viewer) {
    let Some(rec) = v.recording.as_mut() else {
        return;
    };
    let world = &mut v.doc.scene.world;
    if world.frame >= rec.end {
        v.finish_recording();
        return;
    }
    let size = rec.size;
    let stats = world.step();
    v.cache.store(world);
    v.playback.set_frame(world.frame);
    sync_presenter(&mut g.presenter, v);
    let camera = v.camera();
    let target = match g.record_target.take() {
        Some(t) if t.size() == size => t,
        _ => Offscreen::new(&g.ctx, size.0, size.1),
    };
    let target = g.record_target.insert(target);
    let t0 = Instant::now();
    let result = g
        .presenter
        .draw_offscreen(&g.ctx, target, &v.doc.scene.world, camera);
    let render_ms = t0.elapsed().as_secs_f64() * 1e3;
    let written = match result {
        Ok(img) => v.recording.as_mut().map(|r| {
            r.recorder
                .add(img, &stats, render_ms)
                .map_err(|e| e.to_string())
        }),
        Err(e) => Some(Err(e.to_string())),
    };
    if let Some(Err(e)) = written {
        v.recording = None;
        v.say(format!("recording failed: {e}"), true);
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
        if let Some(g) = self.gfx.as_mut() {
            let response = g.egui.on_window_event(&g.window, &event);
            if response.repaint {
                g.window.request_redraw();
            }
        }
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
            WindowEvent::DroppedFile(path) => self.viewer.open(&path),
            WindowEvent::RedrawRequested => self.redraw(event_loop),
            _ => {}
        }
    }
}
