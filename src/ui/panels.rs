//! The viewer's panels: outliner, garment inspector, painting, forces, solver, debug views,
//! timing, camera, the timeline and the 3D view itself.

use crate::scene::EllipsoidView;
use crate::sim::{Behaviour, DistanceMode, Integrator, MeshParams, ProjectionMode};
use crate::view::{heat, view_ray, Shading, ViewPreset};
use egui::{Color32, Key, PointerButton, Rect, Sense, Ui};

use super::state::{GarmentMode, Viewer};

/// The 16.7 ms a 60 Hz frame may take.
const BUDGET_MS: f64 = 1000.0 / 60.0;

const STAGE_COLORS: [Color32; 8] = [
    Color32::from_rgb(120, 120, 220),
    Color32::from_rgb(90, 190, 230),
    Color32::from_rgb(240, 150, 60),
    Color32::from_rgb(220, 80, 80),
    Color32::from_rgb(240, 200, 200),
    Color32::from_rgb(150, 200, 90),
    Color32::from_rgb(200, 200, 90),
    Color32::from_rgb(200, 120, 200),
];

/// A colour swatch and its label (the bundled fonts have no square glyph).
fn swatch(ui: &mut Ui, color: Color32, text: impl Into<egui::WidgetText>) {
    ui.horizontal(|ui| {
        let (rect, _) = ui.allocate_exact_size(egui::vec2(10.0, 10.0), Sense::hover());
        ui.painter().rect_filled(rect, 2.0, color);
        ui.label(text);
    });
}

fn rgb(c: [f32; 3]) -> Color32 {
    let g = |x: f32| (x.clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0) as u8;
    Color32::from_rgb(g(c[0]), g(c[1]), g(c[2]))
}

/// Builds the whole UI for one frame.
pub fn build(ui: &mut Ui, v: &mut Viewer, view_texture: egui::TextureId) {
    shortcuts(ui, v);
    egui::Panel::top("menu").show(ui, |ui| menu(ui, v));
    egui::Panel::bottom("timeline").show(ui, |ui| timeline(ui, v));
    egui::Panel::left("outliner")
        .resizable(true)
        .default_size(270.0)
        .show(ui, |ui| {
            egui::ScrollArea::vertical().id_salt("left").show(ui, |ui| {
                outliner(ui, v);
                inspector(ui, v);
                paint_panel(ui, v);
            });
        });
    egui::Panel::right("panels")
        .resizable(true)
        .default_size(290.0)
        .show(ui, |ui| {
            egui::ScrollArea::vertical()
                .id_salt("right")
                .show(ui, |ui| {
                    timing(ui, v);
                    face_panel(ui, v);
                    motion_panel(ui, v);
                    forces(ui, v);
                    solver(ui, v);
                    debug_views(ui, v);
                    camera(ui, v);
                });
        });
    egui::CentralPanel::no_frame().show(ui, |ui| view3d(ui, v, view_texture));
}

fn shortcuts(ui: &mut Ui, v: &mut Viewer) {
    if ui.ctx().egui_wants_keyboard_input() {
        return;
    }
    let (pressed, ctrl) = ui.input(|i| {
        let keys = [
            Key::Space,
            Key::ArrowLeft,
            Key::ArrowRight,
            Key::F,
            Key::Num1,
            Key::Num3,
            Key::Num7,
            Key::Num5,
            Key::F12,
            Key::Home,
            Key::P,
        ];
        (
            keys.map(|k| i.key_pressed(k)),
            i.modifiers.ctrl || i.modifiers.command,
        )
    });
    let [space, left, right, f, n1, n3, n7, n5, f12, home, p] = pressed;
    if space {
        v.playback.playing = !v.playback.playing;
    }
    if left || right {
        v.playback.playing = false;
        v.playback.step(if left { -1 } else { 1 });
        let f = v.playback.frame;
        v.goto(f);
    }
    if home {
        let s = v.playback.start;
        v.goto(s);
    }
    if f {
        v.frame_all();
    }
    if n1 {
        v.orbit.preset(if ctrl {
            ViewPreset::Back
        } else {
            ViewPreset::Front
        });
    }
    if n3 {
        v.orbit.preset(if ctrl {
            ViewPreset::Left
        } else {
            ViewPreset::Right
        });
    }
    if n7 {
        v.orbit.preset(if ctrl {
            ViewPreset::Bottom
        } else {
            ViewPreset::Top
        });
    }
    if n5 {
        v.orbit.orthographic = !v.orbit.orthographic;
    }
    if f12 {
        v.screenshot = Some(super::screenshot_name(v.frames_drawn));
    }
    if p {
        v.paint.enabled = !v.paint.enabled;
    }
}

fn menu(ui: &mut Ui, v: &mut Viewer) {
    ui.horizontal_wrapped(|ui| {
        let name = &v.doc.scene.file.name;
        if v.doc.builtin {
            ui.strong(format!("{name} (built-in)"));
        } else {
            ui.strong(name.clone());
            ui.label(v.doc.path().display().to_string());
        }
        ui.separator();
        ui.label("open:");
        let edit = ui.add(
            egui::TextEdit::singleline(&mut v.open_path)
                .hint_text("scene.ron, or drop one on the window")
                .desired_width(200.0),
        );
        let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(Key::Enter));
        if (ui.button("Open").clicked() || enter) && !v.open_path.is_empty() {
            let p = std::path::PathBuf::from(v.open_path.clone());
            v.open(&p);
        }
        if ui
            .button("Fit body")
            .on_hover_text("Fit the skeleton and its ellipsoids to the body mesh named here (OBJ or glTF), as `drape fit` does, into NAME-fit/ beside it, and open the scene it writes")
            .clicked()
            && !v.open_path.is_empty()
        {
            let p = std::path::PathBuf::from(v.open_path.clone());
            v.fit_body(&p);
        }
        if v.joint_edit.is_some() {
            let mut on = v.joint_editing();
            if ui
                .toggle_value(&mut on, "Edit joints")
                .on_hover_text("Show the fitted body at rest with its joints. Drag a joint with the left button to move it (in the plane facing you; orbit to move it in depth), then Refit")
                .changed()
            {
                v.set_joint_editing(on);
            }
            let moved = v.joint_edit.as_ref().is_some_and(|e| e.moved());
            if on {
                if ui
                    .add_enabled(moved, egui::Button::new("Refit"))
                    .on_hover_text("Fit the ellipsoids again to the joints where they are now, and write the skeleton, the skin's map and joints.json into the fit's folder (the scene and the walk stay as they are)")
                    .clicked()
                {
                    v.refit_joints();
                }
                if ui
                    .add_enabled(moved, egui::Button::new("Revert"))
                    .on_hover_text("Put the joints back where the scene's skeleton has them")
                    .clicked()
                {
                    if let Some(e) = &mut v.joint_edit {
                        e.joints = e.fitted;
                    }
                }
            }
        }
        ui.separator();
        if v.doc.builtin {
            ui.label("export to:");
            ui.add(egui::TextEdit::singleline(&mut v.export_dir).desired_width(110.0));
            if ui
                .button("Save as")
                .on_hover_text("The built-in scene has no file: write it and its assets into this folder, with the current parameters")
                .clicked()
            {
                v.save();
            }
        } else if ui
            .button("Save")
            .on_hover_text("Write the current parameters and painted maps back to the scene file (the previous version is kept as .bak)")
            .clicked()
        {
            v.save();
        }
        if ui.button("Screenshot (F12)").clicked() {
            v.screenshot = Some(super::screenshot_name(v.frames_drawn));
        }
        ui.separator();
        match &v.recording {
            Some(r) => {
                let done = r.recorder.written();
                ui.label(format!(
                    "recording {done}/{} frames",
                    r.end.saturating_sub(v.playback.start)
                ));
                if ui.button("Stop").clicked() {
                    v.finish_recording();
                }
            }
            None => {
                ui.add(egui::TextEdit::singleline(&mut v.record_dir).desired_width(110.0));
                if ui
                    .button("Record")
                    .on_hover_text("Write the playback range as PNG frames, a contact sheet and stats.csv, as `drape render` does")
                    .clicked()
                {
                    v.start_recording();
                }
                ui.separator();
                ui.add(egui::TextEdit::singleline(&mut v.anim_dir).desired_width(110.0));
                use crate::export::ExportFormat;
                egui::ComboBox::from_id_salt("export_format")
                    .width(56.0)
                    .selected_text(match v.anim_format {
                        ExportFormat::Pc2 => "PC2",
                        ExportFormat::Obj => "OBJ",
                        ExportFormat::Gltf => "glTF",
                    })
                    .show_ui(ui, |ui| {
                        ui.selectable_value(&mut v.anim_format, ExportFormat::Pc2, "PC2");
                        ui.selectable_value(&mut v.anim_format, ExportFormat::Obj, "OBJ");
                        ui.selectable_value(&mut v.anim_format, ExportFormat::Gltf, "glTF");
                    });
                if ui
                    .button("Export")
                    .on_hover_text("Write the playback range's meshes for Blender, Maya or 3ds Max, as `drape export` does: PC2 point caches with their OBJ, an OBJ sequence, or glTF morph targets")
                    .clicked()
                {
                    v.export_animation();
                }
            }
        }
    });
    let errors: Vec<String> = v
        .doc
        .error
        .iter()
        .map(|e| format!("{e}  (showing the last good scene)"))
        .chain(v.open_error.clone())
        .collect();
    for e in errors {
        ui.colored_label(Color32::from_rgb(255, 110, 100), e);
    }
    if let Some(s) = &v.status {
        if s.at.elapsed().as_secs_f32() < 8.0 {
            let c = if s.error {
                Color32::from_rgb(255, 110, 100)
            } else {
                Color32::from_rgb(150, 210, 150)
            };
            ui.colored_label(c, &s.text);
        }
    }
}

fn timeline(ui: &mut Ui, v: &mut Viewer) {
    ui.horizontal(|ui| {
        if ui
            .button(if v.playback.playing { "Pause" } else { "Play" })
            .on_hover_text("Space")
            .clicked()
        {
            v.playback.playing = !v.playback.playing;
        }
        for (label, d) in [("|<", i64::MIN), ("<", -1), (">", 1)] {
            if ui.button(label).clicked() {
                v.playback.playing = false;
                if d == i64::MIN {
                    let s = v.playback.start;
                    v.goto(s);
                } else {
                    v.playback.step(d);
                    let f = v.playback.frame;
                    v.goto(f);
                }
            }
        }
        let mut frame = v.playback.frame;
        let (start, end) = (v.playback.start, v.playback.end);
        ui.spacing_mut().slider_width = (ui.available_width() - 600.0).max(120.0);
        if ui
            .add(egui::Slider::new(&mut frame, start..=end).text("frame"))
            .changed()
        {
            v.playback.playing = false;
            v.goto(frame);
        }
        ui.label(format!("{:.2} s", v.doc.scene.world.time));
        ui.checkbox(&mut v.playback.looping, "loop");
        ui.add(
            egui::DragValue::new(&mut v.playback.speed)
                .speed(0.01)
                .range(0.05..=4.0)
                .prefix("speed ×"),
        );
        let (mut s, mut e) = (v.playback.start, v.playback.end);
        ui.label("range");
        let a = ui.add(egui::DragValue::new(&mut s).range(0..=e.saturating_sub(1)));
        let b = ui.add(egui::DragValue::new(&mut e).range(s + 1..=36_000));
        if a.changed() || b.changed() {
            v.playback.set_range(s, e);
        }
        ui.label(format!(
            "cached {} frames ({:.0} MB)",
            v.cache.len(),
            v.cache.bytes() as f64 / 1e6
        ));
    });
}

fn outliner(ui: &mut Ui, v: &mut Viewer) {
    egui::CollapsingHeader::new("Outliner")
        .default_open(true)
        .show(ui, |ui| {
            let w = &v.doc.scene.world;
            ui.checkbox(
                &mut v.skeleton,
                format!("skeleton ({} joints)", w.body.skeleton.len()),
            );
            ui.horizontal(|ui| {
                let mut shown = v.ellipsoids != EllipsoidView::Hidden;
                if ui
                    .checkbox(
                        &mut shown,
                        format!("ellipsoids ({})", w.body.ellipsoids.len()),
                    )
                    .changed()
                {
                    v.ellipsoids = if shown {
                        EllipsoidView::Wireframe
                    } else {
                        EllipsoidView::Hidden
                    };
                }
                ui.radio_value(&mut v.ellipsoids, EllipsoidView::Wireframe, "wire");
                ui.radio_value(&mut v.ellipsoids, EllipsoidView::Transparent, "glass");
            });
            let names: Vec<(String, usize, bool)> = w
                .meshes
                .iter()
                .zip(&v.doc.scene.file.character.meshes)
                .map(|(m, d)| {
                    (
                        m.name.clone(),
                        m.len(),
                        d.kind == crate::scene::MeshKind::Skin,
                    )
                })
                .collect();
            for (k, (name, n, skin)) in names.into_iter().enumerate() {
                ui.horizontal(|ui| {
                    if let Some(vis) = v.visible.get_mut(k) {
                        ui.checkbox(vis, "");
                    }
                    let kind = if skin { "skin" } else { "garment" };
                    if ui
                        .selectable_label(v.selected == k, format!("{name}  ({kind}, {n})"))
                        .clicked()
                    {
                        v.selected = k;
                        v.paint.stroke = None;
                    }
                });
            }
        });
}

fn slider(ui: &mut Ui, value: &mut f32, range: std::ops::RangeInclusive<f32>, text: &str) {
    ui.add(egui::Slider::new(value, range).logarithmic(true).text(text));
}

fn inspector(ui: &mut Ui, v: &mut Viewer) {
    let k = v.selected;
    let Some(m) = v.doc.scene.world.meshes.get(k) else {
        return;
    };
    let title = format!("Inspector: {}", m.name);
    let [st, fr, ge] = m.behaviour_counts();
    let substeps = v.doc.scene.world.mesh_substeps.get(k).copied().unwrap_or(1);
    let springs = m.springs.len();
    let buried = m.buried;
    let mut p: MeshParams = m.params.clone();
    let mut mode = v.modes[k];
    egui::CollapsingHeader::new(title)
        .id_salt("inspector")
        .default_open(true)
        .show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.label("behaviour");
                ui.radio_value(&mut mode, GarmentMode::Sticky, "sticky");
                ui.radio_value(&mut mode, GarmentMode::Free, "free");
                ui.radio_value(&mut mode, GarmentMode::Mixed, "mixed");
            });
            ui.label(format!(
                "{st} sticky, {fr} free, {ge} geometric ({buried} buried); {springs} springs; {substeps} substeps"
            ));
            slider(ui, &mut p.stiffness, 0.1..=200.0, "spring stiffness (N/m)");
            slider(ui, &mut p.damping, 0.001..=5.0, "spring damping (N·s/m)");
            ui.horizontal(|ui| {
                ui.checkbox(&mut p.bend, "bend springs");
                ui.add_enabled(
                    p.bend,
                    egui::DragValue::new(&mut p.bend_stiffness)
                        .speed(0.05)
                        .range(0.0..=100.0)
                        .suffix(" N/m"),
                );
            });
            slider(ui, &mut p.particle_mass, 0.0005..=0.5, "particle mass (kg)");
            slider(
                ui,
                &mut p.distance_stiffness,
                0.01..=200.0,
                "distance force (N/m)",
            );
            slider(
                ui,
                &mut p.distance_damping,
                0.001..=10.0,
                "distance damping (N·s/m)",
            );
            ui.add(
                egui::Slider::new(&mut p.rest_offset, -0.05..=0.05)
                    .text("rest-distance offset (m)"),
            );
            ui.add(
                egui::Slider::new(&mut p.collision_offset, 0.0..=0.06)
                    .text("collision offset (m)"),
            );
            ui.add(
                egui::Slider::new(&mut p.layer_gap, 0.0..=0.02).text("gap to layers beneath (m)"),
            );
            ui.add(egui::Slider::new(&mut p.follow, 0.0..=1.0).text("follow (free)"));
            ui.horizontal(|ui| {
                ui.label("project against");
                ui.radio_value(&mut p.projection, None, "solver's");
                ui.radio_value(&mut p.projection, Some(ProjectionMode::ParentOnly), "parent");
                ui.radio_value(&mut p.projection, Some(ProjectionMode::All), "all");
            });
        });
    let changed_params = p != v.doc.scene.world.meshes[k].params;
    if mode != v.modes[k] {
        v.modes[k] = mode;
        v.apply_mode(k);
    }
    if changed_params {
        let world = &mut v.doc.scene.world;
        let requested = world.meshes[k].requested.clone();
        world.reconfigure_mesh(k, &p, &requested);
        v.invalidate();
    }
}

fn paint_panel(ui: &mut Ui, v: &mut Viewer) {
    egui::CollapsingHeader::new("Paint behaviour")
        .default_open(false)
        .show(ui, |ui| {
            ui.checkbox(
                &mut v.paint.enabled,
                "paint with left drag (P); orbit with middle drag",
            );
            let b = &mut v.paint.brush;
            ui.horizontal(|ui| {
                ui.radio_value(&mut b.behaviour, Behaviour::Sticky, "sticky");
                ui.radio_value(&mut b.behaviour, Behaviour::Free, "free");
                ui.radio_value(&mut b.behaviour, Behaviour::Geometric, "geometric");
            });
            ui.add(egui::Slider::new(&mut b.radius, 0.005..=0.3).text("radius (m)"));
            ui.add(egui::Slider::new(&mut b.falloff, 0.0..=1.0).text("falloff"));
            ui.add(egui::Slider::new(&mut b.strength, 0.05..=1.0).text("strength"));
            let k = v.selected;
            let painted = v.doc.painted(k);
            ui.label(if painted {
                "this mesh has unsaved paint (Save writes it into the scene)"
            } else {
                "painting the mesh selected in the outliner"
            });
            if ui.button("Show behaviours").clicked() {
                v.shading = Shading::Behaviour;
            }
        });
}

fn face_panel(ui: &mut Ui, v: &mut Viewer) {
    let Some(f) = v.doc.scene.world.face.as_ref() else {
        return;
    };
    let fit = f.sim.fit;
    let frames = f.sim.track.len();
    let frame = f.sim.frame;
    let jaw = f.sim.jaw_angle.to_degrees();
    let ms = f.ms;
    egui::CollapsingHeader::new("Face")
        .default_open(false)
        .show(ui, |ui| {
            ui.label(format!(
                "track frame {frame} of {frames} · jaw {jaw:.1}° · {ms:.3} ms a frame"
            ));
            ui.label(format!(
                "fit: {} steps, {} iterations, residual {:.1e} m/s{}",
                fit.steps,
                fit.iterations,
                fit.residual,
                if fit.converged {
                    ""
                } else {
                    " (not converged)"
                }
            ));
            let mut visible = v.doc.scene.file.face.as_ref().is_some_and(|d| d.visible);
            ui.horizontal(|ui| {
                if ui.checkbox(&mut visible, "show").changed() {
                    if let Some(d) = v.doc.scene.file.face.as_mut() {
                        d.visible = visible;
                    }
                }
                ui.checkbox(&mut v.face_overlays, "points and muscles");
                ui.checkbox(&mut v.face_labels, "labels");
            });
            ui.horizontal(|ui| {
                ui.add(egui::TextEdit::singleline(&mut v.speech_text).desired_width(190.0));
                if ui.button("Speak").clicked() {
                    v.speak();
                }
            });
            ui.horizontal(|ui| {
                ui.add(
                    egui::TextEdit::singleline(&mut v.track_path)
                        .hint_text("track.csv")
                        .desired_width(190.0),
                );
                if ui.button("Load track").clicked() {
                    v.load_track();
                }
            });
            ui.horizontal(|ui| {
                ui.label("fps of a folder of .pts frames");
                ui.add(egui::DragValue::new(&mut v.track_fps).range(1.0..=1000.0));
            });
        });
}

fn motion_panel(ui: &mut Ui, v: &mut Viewer) {
    let clip = &v.doc.scene.world.clip;
    let summary = format!(
        "{} · {:.2} s at {} keys/s{}",
        v.doc.scene.file.motion.clip,
        clip.duration(),
        clip.fps,
        if clip.looping { ", looping" } else { "" }
    );
    let report = v.doc.scene.motion.clone();
    egui::CollapsingHeader::new("Motion")
        .default_open(false)
        .show(ui, |ui| {
            ui.label(summary);
            if let Some(m) = &report {
                ui.label(format!(
                    "{}: {} joints, {} frames at {:.1} fps",
                    m.format, m.source_joints, m.source_frames, m.source_fps
                ));
                ui.label(format!(
                    "unit {} · up {} · travel ×{:.4} · turned {:.0}° · feet planted {} + {} frames",
                    m.unit, m.up, m.leg_scale, m.yaw_deg, m.planted_frames[0], m.planted_frames[1]
                ));
                egui::CollapsingHeader::new(format!(
                    "joint map ({} mapped, {} dropped)",
                    m.mapped.len(),
                    m.dropped.len()
                ))
                .id_salt("joint map")
                .show(ui, |ui| {
                    egui::Grid::new("joint map grid")
                        .striped(true)
                        .show(ui, |ui| {
                            for (s, t) in &m.mapped {
                                ui.label(s);
                                ui.label(t);
                                ui.end_row();
                            }
                        });
                    if !m.undriven.is_empty() {
                        ui.label(format!("not driven: {}", m.undriven.join(", ")));
                    }
                    if !m.dropped.is_empty() {
                        ui.label(format!("dropped: {}", m.dropped.join(", ")));
                    }
                });
            }
            ui.horizontal(|ui| {
                ui.add(
                    egui::TextEdit::singleline(&mut v.motion_path)
                        .hint_text("clip.bvh, .gltf, .glb")
                        .desired_width(190.0),
                );
                if ui.button("Play").clicked() {
                    // Typed paths are relative to where drape was started, not to the scene.
                    let typed = std::path::PathBuf::from(&v.motion_path);
                    let path = if typed.is_absolute() {
                        typed
                    } else {
                        std::env::current_dir().map_or(typed.clone(), |d| d.join(&typed))
                    };
                    v.play_motion(&path);
                }
            });
            ui.label("or drop a BVH or glTF file on the window");
        });
}

fn forces(ui: &mut Ui, v: &mut Viewer) {
    let mut f = v.doc.scene.world.forces.clone();
    egui::CollapsingHeader::new("Forces")
        .default_open(false)
        .show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.label("gravity (m/s²)");
                ui.add(
                    egui::DragValue::new(&mut f.gravity.y)
                        .speed(0.05)
                        .range(-30.0..=30.0),
                );
            });
            let w = &mut f.wind;
            let mut azimuth = w.direction.z.atan2(w.direction.x).to_degrees();
            if ui
                .add(egui::Slider::new(&mut azimuth, -180.0..=180.0).text("wind direction (°)"))
                .changed()
            {
                let a = azimuth.to_radians();
                w.direction = glam::Vec3::new(a.cos(), w.direction.y, a.sin());
            }
            ui.add(egui::Slider::new(&mut w.speed, 0.0..=20.0).text("wind speed (m/s)"));
            ui.add(egui::Slider::new(&mut w.gust_amplitude, 0.0..=1.0).text("gust strength"));
            ui.add(egui::Slider::new(&mut w.gust_frequency, 0.0..=5.0).text("gust frequency (Hz)"));
        });
    if f != v.doc.scene.world.forces {
        v.doc.scene.world.set_forces(&f);
        v.invalidate();
    }
}

fn solver(ui: &mut Ui, v: &mut Viewer) {
    let mut s = v.doc.scene.world.solver.clone();
    egui::CollapsingHeader::new("Solver")
        .default_open(false)
        .show(ui, |ui| {
            ui.add(egui::Slider::new(&mut s.substeps, 1..=64).text("min substeps"));
            ui.add(egui::Slider::new(&mut s.max_substeps, 1..=256).text("max substeps"));
            ui.add(
                egui::Slider::new(&mut s.constraint_iterations, 0..=64).text("strain-limit passes"),
            );
            // A saved scene must load again: the file format requires substeps ≤ max_substeps.
            s.max_substeps = s.max_substeps.max(s.substeps);
            ui.horizontal(|ui| {
                ui.label("integrator");
                ui.radio_value(
                    &mut s.integrator,
                    Integrator::ExplicitEuler,
                    "explicit Euler",
                );
                ui.radio_value(
                    &mut s.integrator,
                    Integrator::SemiImplicitEuler,
                    "semi-implicit",
                );
            });
            ui.horizontal(|ui| {
                ui.label("project against");
                ui.radio_value(&mut s.projection, ProjectionMode::ParentOnly, "parent");
                ui.radio_value(&mut s.projection, ProjectionMode::All, "all");
            });
            ui.horizontal(|ui| {
                ui.label("distance");
                ui.radio_value(&mut s.distance, DistanceMode::Fast, "fast");
                ui.radio_value(&mut s.distance, DistanceMode::Exact, "exact");
            });
            ui.label("the paper's three steps:");
            ui.horizontal(|ui| {
                ui.checkbox(&mut s.geometric_step, "1 geometric");
                ui.checkbox(&mut s.spring_step, "2 springs");
                ui.checkbox(&mut s.projection_step, "3 projection");
            });
            let unstable = v.doc.scene.world.unstable_meshes();
            if !unstable.is_empty() {
                ui.colored_label(
                    Color32::from_rgb(255, 170, 80),
                    format!("needs more than max substeps: {}", unstable.join(", ")),
                );
            }
        });
    if s.substeps > s.max_substeps {
        s.max_substeps = s.substeps;
    }
    if s != v.doc.scene.world.solver {
        v.doc.scene.world.set_solver(&s);
        v.invalidate();
    }
}

fn debug_views(ui: &mut Ui, v: &mut Viewer) {
    egui::CollapsingHeader::new("Debug views")
        .default_open(true)
        .show(ui, |ui| {
            ui.horizontal(|ui| {
                ui.radio_value(&mut v.shading, Shading::Material, "material");
                ui.radio_value(&mut v.shading, Shading::Behaviour, "behaviour");
                ui.radio_value(&mut v.shading, Shading::Distance, "distance");
                ui.radio_value(&mut v.shading, Shading::Stretch, "stretch");
            });
            match v.shading {
                Shading::Material => {}
                Shading::Behaviour => {
                    ui.horizontal(|ui| {
                        for (name, c) in ["sticky", "free", "geometric"]
                            .iter()
                            .zip(heat::BEHAVIOUR_RGB)
                        {
                            swatch(ui, rgb(c), *name);
                        }
                    });
                }
                Shading::Distance => {
                    ui.horizontal(|ui| {
                        swatch(ui, rgb(heat::distance_color(-0.005)), "inside");
                        for d in [0.0, 0.0167, 0.033, 0.05] {
                            swatch(
                                ui,
                                rgb(heat::distance_color(d)),
                                format!("{:.0} cm", d * 100.0),
                            );
                        }
                    });
                }
                Shading::Stretch => {
                    ui.horizontal(|ui| {
                        for (s, t) in [(-0.1, "-10%"), (0.0, "rest"), (0.05, "+5%"), (0.1, "+10%")]
                        {
                            swatch(ui, rgb(heat::strain_color(s)), t);
                        }
                    });
                }
            }
            ui.horizontal(|ui| {
                ui.checkbox(&mut v.springs, "springs");
                ui.checkbox(&mut v.particles, "particles");
            });
        });
}

fn camera(ui: &mut Ui, v: &mut Viewer) {
    egui::CollapsingHeader::new("Camera")
        .default_open(false)
        .show(ui, |ui| {
            ui.horizontal(|ui| {
                for (name, p) in [
                    ("front (1)", ViewPreset::Front),
                    ("side (3)", ViewPreset::Right),
                    ("top (7)", ViewPreset::Top),
                ] {
                    if ui.button(name).clicked() {
                        v.orbit.preset(p);
                    }
                }
                if ui.button("frame (F)").clicked() {
                    v.frame_all();
                }
            });
            ui.horizontal(|ui| {
                ui.checkbox(&mut v.orbit.orthographic, "orthographic (5)");
                let mut follow = v.follow;
                if ui.checkbox(&mut follow, "follow character").changed() {
                    // Keep the view where it is when toggling.
                    let off = v.follow_offset();
                    v.follow = follow;
                    v.orbit.pivot += off - v.follow_offset();
                }
            });
            ui.add(egui::Slider::new(&mut v.orbit.fov_deg, 10.0..=90.0).text("field of view (°)"));
            ui.label("middle drag orbit · shift+middle pan · wheel zoom · left drag orbits when not painting");
        });
}

fn timing(ui: &mut Ui, v: &mut Viewer) {
    egui::CollapsingHeader::new("Timing")
        .default_open(true)
        .show(ui, |ui| {
            let t = &v.shown_timings;
            let stages = [
                ("pose", t.pose),
                ("geometric", t.geometric),
                ("springs", t.springs),
                ("projection", t.projection),
                ("face", t.face),
                ("upload", t.upload),
                ("draw", t.draw),
                ("UI", t.ui),
            ];
            let total: f64 = stages.iter().map(|s| s.1).sum();
            ui.label(format!(
                "{:.0} fps · CPU {:.2} ms of the {:.1} ms budget",
                t.fps, total, BUDGET_MS
            ));
            // One bar for the frame, split by stage, against the 60 Hz budget.
            let width = ui.available_width().max(50.0);
            let (rect, _) = ui.allocate_exact_size(egui::vec2(width, 14.0), Sense::hover());
            let painter = ui.painter();
            painter.rect_filled(rect, 2.0, Color32::from_gray(45));
            let scale = rect.width() as f64 / BUDGET_MS.max(total);
            let mut x = rect.left();
            for ((_, ms), c) in stages.iter().zip(STAGE_COLORS) {
                let w = (*ms * scale) as f32;
                painter.rect_filled(
                    Rect::from_min_size(egui::pos2(x, rect.top()), egui::vec2(w, rect.height())),
                    0.0,
                    c,
                );
                x += w;
            }
            let bx = rect.left() + (BUDGET_MS * scale) as f32;
            painter.vline(bx, rect.y_range(), egui::Stroke::new(2.0, Color32::WHITE));
            egui::Grid::new("stages").num_columns(2).show(ui, |ui| {
                for ((name, ms), c) in stages.iter().zip(STAGE_COLORS) {
                    swatch(ui, c, *name);
                    ui.label(format!("{ms:.3} ms"));
                    ui.end_row();
                }
            });
            ui.label("per mesh (all three steps), like the paper's table 1:");
            egui::Grid::new("meshes").num_columns(3).show(ui, |ui| {
                for (m, ms) in v.doc.scene.world.meshes.iter().zip(&t.meshes) {
                    ui.label(&m.name);
                    ui.label(format!("{} particles", m.len()));
                    ui.label(format!("{:.3} ms", ms));
                    ui.end_row();
                }
                if let Some(f) = &v.doc.scene.world.face {
                    ui.label("face");
                    ui.label(format!("{} particles", f.sim.len()));
                    ui.label(format!("{:.3} ms", t.face));
                    ui.end_row();
                }
            });
            // Always shown, so the panels below do not jump as it changes.
            ui.label(format!(
                "frames simulated for the last redraw: {}",
                v.last_simulated
            ));
        });
}

/// The joint editor's part of the view: the joints over the body at rest, grabbed and
/// dragged with the left button. Returns whether a joint is held (the drag is not an orbit).
fn edit_joints(ui: &Ui, v: &mut Viewer, response: &egui::Response, rect: Rect) -> bool {
    if !v.joint_editing() {
        return false;
    }
    let cam = v.camera();
    let (w, h) = (rect.width(), rect.height());
    let pointer = response
        .interact_pointer_pos()
        .or(response.hover_pos())
        .map(|p| p - rect.min);
    let Some(e) = v.joint_edit.as_mut() else {
        return false;
    };
    if response.drag_started_by(PointerButton::Primary) {
        e.grabbed =
            pointer.and_then(|p| e.nearest(&cam, p.x, p.y, w, h, crate::view::joints::GRAB_RADIUS));
    }
    if let (Some(k), Some(p)) = (e.grabbed, pointer) {
        if response.dragged_by(PointerButton::Primary) {
            e.drag_to(k, &cam, p.x, p.y, w, h);
        }
    }
    let held = e.grabbed.is_some();
    if response.drag_stopped() {
        e.grabbed = None;
    }
    let hover = match e.grabbed {
        Some(k) => Some(k),
        None => {
            pointer.and_then(|p| e.nearest(&cam, p.x, p.y, w, h, crate::view::joints::GRAB_RADIUS))
        }
    };
    let painter = ui.painter();
    let at = |p: glam::Vec3| {
        crate::view::project_point(&cam, p, w, h).map(|(x, y)| rect.min + egui::vec2(x, y))
    };
    for (k, (_, parent)) in crate::rig::fit::JOINTS.iter().enumerate() {
        let Some(parent) = parent.and_then(crate::rig::fit::joint_index) else {
            continue;
        };
        if let (Some(a), Some(b)) = (at(e.joints[k]), at(e.joints[parent])) {
            painter.line_segment([a, b], egui::Stroke::new(1.5, Color32::from_gray(235)));
        }
    }
    for (k, (name, _)) in crate::rig::fit::JOINTS.iter().enumerate() {
        let Some(c) = at(e.joints[k]) else {
            continue;
        };
        let moved = e.joints[k] != e.fitted[k];
        let fill = if moved {
            Color32::from_rgb(255, 170, 60)
        } else {
            Color32::from_rgb(90, 200, 255)
        };
        let r = if hover == Some(k) { 7.0 } else { 5.0 };
        painter.circle_filled(c, r, fill);
        painter.circle_stroke(c, r, egui::Stroke::new(1.0, Color32::BLACK));
        if hover == Some(k) {
            painter.text(
                c + egui::vec2(9.0, -9.0),
                egui::Align2::LEFT_BOTTOM,
                *name,
                egui::FontId::proportional(13.0),
                Color32::from_rgb(255, 235, 160),
            );
        }
    }
    held
}

fn view3d(ui: &mut Ui, v: &mut Viewer, texture: egui::TextureId) {
    let rect = ui.max_rect();
    let ppp = ui.ctx().pixels_per_point();
    v.view_px = (
        ((rect.width() * ppp).round() as u32).max(1),
        ((rect.height() * ppp).round() as u32).max(1),
    );
    v.view_origin = (rect.min.x * ppp, rect.min.y * ppp);
    let response = ui.allocate_rect(rect, Sense::click_and_drag());
    ui.painter().image(
        texture,
        rect,
        Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
        Color32::WHITE,
    );
    let shift = ui.input(|i| i.modifiers.shift);
    let delta = response.drag_delta();
    let painting = v.paint.enabled;
    let grabbing = edit_joints(ui, v, &response, rect);
    let navigate = response.dragged_by(PointerButton::Middle)
        || (!painting && !grabbing && response.dragged_by(PointerButton::Primary));
    if navigate && delta != egui::Vec2::ZERO {
        if shift {
            v.orbit.pan(delta.x, delta.y, rect.height());
        } else {
            v.orbit.orbit(delta.x, delta.y);
        }
    }
    if response.hovered() {
        let scroll = ui.input(|i| i.smooth_scroll_delta.y);
        if scroll != 0.0 {
            v.orbit.zoom(scroll / 60.0);
        }
    }
    v.paint.hover = None;
    if painting {
        if let Some(pos) = response.hover_pos().or(response.interact_pointer_pos()) {
            let cam = v.camera();
            let local = pos - rect.min;
            if let Some((o, d)) = view_ray(&cam, local.x, local.y, rect.width(), rect.height()) {
                let dab = response.dragged_by(PointerButton::Primary)
                    || response.clicked_by(PointerButton::Primary);
                v.paint_at(o, d, dab);
            }
        }
        if !response.dragged_by(PointerButton::Primary) {
            v.paint.stroke = None;
        }
    }
    // Feature point labels over the face.
    if v.face_labels {
        if let Some(f) = v.doc.scene.world.face.as_ref() {
            let cam = v.camera();
            let m = f.to_world(&v.doc.scene.world.skinning);
            let painter = ui.painter();
            for (id, vert) in &f.sim.points {
                let p = m.transform_point3a(f.sim.pos[*vert as usize]);
                if let Some((x, y)) =
                    crate::view::project_point(&cam, p.into(), rect.width(), rect.height())
                {
                    painter.text(
                        rect.min + egui::vec2(x + 3.0, y - 3.0),
                        egui::Align2::LEFT_BOTTOM,
                        id.to_string(),
                        egui::FontId::proportional(10.0),
                        Color32::from_rgb(255, 220, 120),
                    );
                }
            }
        }
    }
    // A hint in the corner of the view.
    let frame = v.playback.frame;
    let mode = if v.orbit.orthographic {
        "ortho"
    } else {
        "persp"
    };
    let paint = if painting {
        " · PAINT"
    } else if v.joint_editing() {
        " · JOINTS (at rest)"
    } else {
        ""
    };
    ui.painter().text(
        rect.left_top() + egui::vec2(8.0, 6.0),
        egui::Align2::LEFT_TOP,
        format!("frame {frame} · {mode}{paint}"),
        egui::FontId::proportional(13.0),
        Color32::from_gray(230),
    );
}
