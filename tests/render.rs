//! Offscreen rendering through the same path as the window: a reference image of the default
//! scene, and the `drape render` frame dump. Needs a GPU adapter (a software one will do:
//! `apt-get install -y mesa-vulkan-drivers libvulkan1`); without one these tests fail.

#![allow(clippy::unwrap_used)]

use std::path::Path;
use std::process::Command;

use drape::gpu::GpuContext;
use drape::present::{scene_camera, Presenter};
use drape::render::{image_compare, Offscreen};

/// Pixels whose largest channel differs by more than this count as different.
const PIXEL_THRESHOLD: u8 = 24;
/// At most this fraction of pixels may differ (rasterisers differ in edge coverage).
const MAX_BAD_FRACTION: f64 = 0.01;
/// Mean absolute channel difference allowed, 0..255.
const MAX_MEAN: f64 = 1.5;

fn gpu() -> GpuContext {
    match GpuContext::headless() {
        Ok(c) => c,
        Err(e) => panic!("no GPU adapter for the render tests: {e}"),
    }
}

#[test]
fn default_scene_matches_reference_image() {
    let ctx = gpu();
    let mut scene = drape::scene::load_builtin().unwrap_or_else(|e| panic!("{e}"));
    for _ in 0..30 {
        scene.world.step();
    }
    let mut presenter = Presenter::new(&ctx.device, Offscreen::format(), &scene);
    let mut target = Offscreen::new(&ctx, 480, 270);
    let camera = scene_camera(&scene.file, &scene.world);
    let actual = presenter
        .draw_offscreen(&ctx, &mut target, &scene.world, camera)
        .unwrap_or_else(|e| panic!("{e}"));

    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/reference");
    let reference_path = dir.join("default_frame30.png");
    let actual_path = dir.join("default_frame30.actual.png");
    let diff_path = dir.join("default_frame30.diff.png");
    if std::env::var_os("DRAPE_BLESS").is_some() {
        actual.save(&reference_path).unwrap();
        return;
    }
    let Ok(reference) = image::open(&reference_path).map(|i| i.to_rgba8()) else {
        actual.save(&actual_path).unwrap();
        panic!(
            "no reference image {}: wrote {}; look at it and rerun with DRAPE_BLESS=1 to accept it",
            reference_path.display(),
            actual_path.display()
        );
    };
    let diff = image_compare::compare(&actual, &reference, PIXEL_THRESHOLD)
        .unwrap_or_else(|e| panic!("{e:?}"));
    if diff.bad_fraction > MAX_BAD_FRACTION || diff.mean_abs > MAX_MEAN {
        actual.save(&actual_path).unwrap();
        image_compare::difference_image(&actual, &reference)
            .save(&diff_path)
            .unwrap();
        panic!(
            "render differs from {}: {:.3}% of pixels off by more than {PIXEL_THRESHOLD}, mean {:.2} (limits {:.1}%, {MAX_MEAN}); wrote {} and {} on {}",
            reference_path.display(),
            diff.bad_fraction * 100.0,
            diff.mean_abs,
            MAX_BAD_FRACTION * 100.0,
            actual_path.display(),
            diff_path.display(),
            ctx.describe()
        );
    }
}

#[test]
fn render_command_writes_frames_sheet_and_stats() {
    let out = std::env::temp_dir().join(format!("drape-render-{}", std::process::id()));
    let status = Command::new(env!("CARGO_BIN_EXE_drape"))
        .args(["render", "--frames", "6", "--size", "160x90", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    for f in 1..=6 {
        let img = image::open(out.join(format!("frame_{f:04}.png"))).unwrap();
        assert_eq!((img.width(), img.height()), (160, 90));
    }
    assert!(out.join("contact_sheet.png").exists());
    let csv = std::fs::read_to_string(out.join("stats.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(drape::dump::STATS_HEADER));
    assert_eq!(drape::dump::STATS_HEADER, "frame,t,pose_ms,geometric_ms,springs_ms,projection_ms,face_ms,render_ms,particles,max_penetration_m,max_stretch_ratio,nonfinite,max_layer_penetration_m,face_max_fold_deg,face_turned");
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 6);
    for (k, r) in rows.iter().enumerate() {
        let cols: Vec<&str> = r.split(',').collect();
        assert_eq!(cols.len(), 15, "{r}");
        // The default scene has no face: nothing folds.
        assert_eq!((cols[13], cols[14]), ("0.000", "0"), "{r}");
        assert_eq!(cols[0], (k + 1).to_string());
        assert_eq!(cols[8], "2824");
        assert_eq!(cols[11], "0");
        // The blouse and trousers stay outside the layers beneath them.
        let layer: f64 = cols[12].parse().unwrap();
        assert!((0.0..=0.002).contains(&layer), "{r}");
    }
}
