//! The viewer's UI cost per frame, headless: building every panel of the default scene's
//! layout, egui's layout and tessellation, while the scene plays. The budget is 1 ms of CPU
//! a frame (issue 3); `cargo bench --bench ui` prints whether it holds.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use drape::ui::{self, Viewer};
use drape::view::Document;

/// The frame budget for the UI, seconds.
const BUDGET_S: f64 = 1e-3;

fn raw_input(t: f64) -> egui::RawInput {
    egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(1280.0, 720.0),
        )),
        time: Some(t),
        ..Default::default()
    }
}

fn ui_frame(c: &mut Criterion) {
    let Ok(doc) = Document::builtin() else {
        eprintln!("ui: cannot load the built-in scene");
        return;
    };
    let mut viewer = Viewer::new(doc);
    let ctx = egui::Context::default();
    ui::install_fonts(&ctx);
    ctx.set_visuals(egui::Visuals::dark());
    let texture = egui::TextureId::User(0);
    let mut t = 0.0;
    let frame = |viewer: &mut Viewer, t: &mut f64| {
        *t += 1.0 / 60.0;
        viewer.tick(1.0 / 60.0);
        let mut out = ctx.run_ui(raw_input(*t), |ui| ui::build(ui, viewer, texture));
        let prims = ctx.tessellate(std::mem::take(&mut out.shapes), out.pixels_per_point);
        out.textures_delta.clear();
        black_box(prims.len())
    };
    // Warm up: font atlas, layout caches, the first simulated frames.
    for _ in 0..120 {
        frame(&mut viewer, &mut t);
    }
    // The UI alone, excluding the simulation step `tick` takes: measured separately so the
    // figure is the panel's own cost.
    let mut ui_only = Duration::ZERO;
    let n = 600;
    for _ in 0..n {
        viewer.tick(1.0 / 60.0);
        t += 1.0 / 60.0;
        let start = Instant::now();
        let mut out = ctx.run_ui(raw_input(t), |ui| ui::build(ui, &mut viewer, texture));
        let prims = ctx.tessellate(std::mem::take(&mut out.shapes), out.pixels_per_point);
        out.textures_delta.clear();
        black_box(prims.len());
        ui_only += start.elapsed();
    }
    let per_frame = ui_only.as_secs_f64() / f64::from(n);
    let mut group = c.benchmark_group("ui");
    group
        .measurement_time(Duration::from_secs(4))
        .warm_up_time(Duration::from_secs(1))
        .sample_size(30);
    group.bench_function("default_scene", |b| b.iter(|| frame(&mut viewer, &mut t)));
    group.finish();
    println!(
        "\nui: panels + layout + tessellation {:.3} ms a frame (budget {:.1} ms): {}",
        per_frame * 1e3,
        BUDGET_S * 1e3,
        if per_frame <= BUDGET_S {
            "within budget"
        } else {
            "OVER BUDGET"
        }
    );
}

criterion_group!(benches, ui_frame);
criterion_main!(benches);
