//! `drape soak`'s library: windows, per-mesh statistics, JSON layout, determinism,
//! non-finite counting and the histogram percentile.

#![allow(clippy::unwrap_used)]

mod common;

use drape::scene::LoadedScene;
use drape::soak::{self, MeshSoak, SoakOptions, SoakStats, WindowReport, HIST_BIN};

fn load(name: &str) -> LoadedScene {
    common::load_scene(name)
}

fn names(s: &LoadedScene) -> Vec<String> {
    let mut n: Vec<String> = s.world.meshes.iter().map(|m| m.name.clone()).collect();
    if s.world.face.is_some() {
        n.push(soak::FACE_NAME.to_string());
    }
    n
}

fn check_finite(what: &str, m: &MeshSoak) {
    for (k, v) in [
        ("max_stretch", m.max_stretch),
        ("p99_stretch", m.p99_stretch),
        ("max_penetration_m", m.max_penetration_m),
        ("max_kinetic_j", m.max_kinetic_j),
        ("ms_per_frame", m.ms_per_frame),
    ] {
        assert!(v.is_finite() && v >= 0.0, "{what}: {k} = {v}");
    }
    assert!(
        m.max_stretch >= m.p99_stretch && m.p99_stretch >= 0.5,
        "{what}: max {} p99 {}",
        m.max_stretch,
        m.p99_stretch
    );
}

#[test]
fn soak_1200_frames_reports_two_windows_and_every_mesh() {
    let mut s = load("default.ron");
    let expected = names(&s);
    for shipped in ["skin", "pants", "blouse"] {
        assert!(expected.iter().any(|n| n == shipped), "no {shipped}");
    }
    let mut windows: Vec<WindowReport> = Vec::new();
    let opts = SoakOptions {
        frames: 1200,
        window: 600,
    };
    let report = soak::soak(&mut s.world, "default", &opts, |w| windows.push(w.clone()));
    assert_eq!(report.frames, 1200);
    assert_eq!(report.scene, "default");
    assert_eq!(s.world.frame, 1200);
    assert!(s.world.diagnostics, "diagnostics restored");
    assert!(report.ms_per_frame.is_finite() && report.ms_per_frame > 0.0);
    assert_eq!(windows.len(), 2);
    assert_eq!((windows[0].first_frame, windows[0].last_frame), (1, 600));
    assert_eq!((windows[1].first_frame, windows[1].last_frame), (601, 1200));
    let got: Vec<String> = report.meshes.iter().map(|(n, _)| n.clone()).collect();
    assert_eq!(got, expected);
    for (name, m) in &report.meshes {
        check_finite(name, m);
        assert_eq!(m.nonfinite, 0, "{name}");
        assert!(m.ms_per_frame > 0.0, "{name}");
        // The run is the union of its windows.
        let wmax = windows
            .iter()
            .map(|w| w.mesh(name).unwrap().max_stretch)
            .fold(0.0, f64::max);
        assert_eq!(m.max_stretch, wmax, "{name}");
        let wke = windows
            .iter()
            .map(|w| w.mesh(name).unwrap().max_kinetic_j)
            .fold(0.0, f64::max);
        assert_eq!(m.max_kinetic_j, wke, "{name}");
    }
    for w in &windows {
        for (name, m) in &w.meshes {
            check_finite(name, m);
        }
        let text = soak::format_window(w);
        for n in &expected {
            assert!(text.contains(n.as_str()), "{text}");
        }
    }
    // Cloth moves: some kinetic energy, some stretch.
    let pants = report.mesh("pants").unwrap();
    assert!(pants.max_kinetic_j > 0.0);
    assert!(pants.max_stretch > 1.0);
}

#[test]
fn partial_last_window_is_reported() {
    let mut s = load("default.ron");
    let mut windows = Vec::new();
    let opts = SoakOptions {
        frames: 250,
        window: 100,
    };
    let report = soak::soak(&mut s.world, "d", &opts, |w| {
        windows.push((w.first_frame, w.last_frame))
    });
    assert_eq!(report.frames, 250);
    assert_eq!(windows, vec![(1, 100), (101, 200), (201, 250)]);
}

#[test]
fn json_has_exactly_the_documented_keys_in_scene_order() {
    let mut s = load("default.ron");
    let expected = names(&s);
    let opts = SoakOptions {
        frames: 60,
        window: 600,
    };
    let report = soak::soak(&mut s.world, "Walk", &opts, |_| {});
    let text = serde_json::to_string(&report).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let top = v.as_object().unwrap();
    let mut keys: Vec<&str> = top.keys().map(String::as_str).collect();
    keys.sort_unstable();
    assert_eq!(
        keys,
        ["frames", "meshes", "ms_per_frame", "scene", "simulations"]
    );
    assert_eq!(top["scene"], "Walk");
    assert_eq!(top["simulations"], 1);
    assert_eq!(top["frames"], 60);
    assert!(top["ms_per_frame"].as_f64().unwrap() > 0.0);
    let meshes = top["meshes"].as_object().unwrap();
    assert_eq!(meshes.len(), expected.len());
    for name in &expected {
        let m = meshes[name.as_str()].as_object().unwrap();
        let mut keys: Vec<&str> = m.keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            [
                "max_fold_deg",
                "max_kinetic_j",
                "max_layer_penetration_m",
                "max_penetration_m",
                "max_stretch",
                "max_turned",
                "ms_per_frame",
                "nonfinite",
                "p99_stretch"
            ]
        );
        assert!(m["nonfinite"].is_u64());
        for (k, x) in m {
            assert!(x.as_f64().unwrap().is_finite(), "{name}.{k}");
        }
    }
    // Scene order in the text itself (the parsed map may sort its keys).
    let at: Vec<usize> = expected
        .iter()
        .map(|n| text.find(&format!("\"{n}\":{{")).unwrap())
        .collect();
    assert!(at.windows(2).all(|w| w[0] < w[1]), "{text}");
}

#[test]
fn two_soaks_give_identical_numbers() {
    let run = || {
        let mut s = load("default.ron");
        let opts = SoakOptions {
            frames: 300,
            window: 100,
        };
        soak::soak(&mut s.world, "d", &opts, |_| {})
    };
    let (a, b) = (run(), run());
    assert_eq!(a.meshes.len(), b.meshes.len());
    for ((na, ma), (nb, mb)) in a.meshes.iter().zip(&b.meshes) {
        assert_eq!(na, nb);
        assert_eq!(ma.max_stretch, mb.max_stretch, "{na}");
        assert_eq!(ma.p99_stretch, mb.p99_stretch, "{na}");
        assert_eq!(ma.max_penetration_m, mb.max_penetration_m, "{na}");
        assert_eq!(ma.max_kinetic_j, mb.max_kinetic_j, "{na}");
        assert_eq!(ma.nonfinite, mb.nonfinite, "{na}");
    }
}

#[test]
fn injected_nan_is_counted_for_its_mesh_only() {
    let mut s = load("default.ron");
    let mut stats = SoakStats::new(&s.world, 0);
    let mut windows = 0;
    for _ in 0..5 {
        s.world.step();
        stats.record(&s.world, 0.0, &mut |_| windows += 1);
    }
    let k = 1;
    let bad = s.world.meshes[k].name.clone();
    let i = s.world.meshes[k].dynamic[10] as usize;
    s.world.meshes[k].pos[i] = glam::Vec3A::splat(f32::NAN);
    let st = s.world.step();
    // The bad value reaches the particle's spring neighbours before the repair.
    let reset = s.world.mesh_nonfinite[k];
    assert!(reset >= 1);
    assert_eq!(st.nonfinite, reset);
    stats.record(&s.world, 0.0, &mut |_| windows += 1);
    for _ in 0..5 {
        s.world.step();
        stats.record(&s.world, 0.0, &mut |_| windows += 1);
    }
    assert_eq!(stats.frames(), 11);
    let report = stats.finish("d", &mut |_| windows += 1);
    assert_eq!(windows, 1, "window 0: one window for the whole run");
    for (name, m) in &report.meshes {
        if *name == bad {
            assert_eq!(m.nonfinite, reset as u64, "{name}");
        } else {
            assert_eq!(m.nonfinite, 0, "{name}");
        }
        assert!(m.max_stretch.is_finite(), "{name}");
    }
}

/// The exact percentile of a sorted list as the histogram defines it: the sample of rank
/// ceil(0.99 n), counting from 1.
fn p99_of(mut v: Vec<f32>) -> f64 {
    v.sort_by(f32::total_cmp);
    let rank = ((0.99 * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1] as f64
}

#[test]
fn p99_matches_a_sorted_percentile_within_the_bin_width() {
    let mut s = load("default.ron");
    // Let the cloth move first so the stretches spread out.
    for _ in 0..120 {
        s.world.step();
    }
    let mut stats = SoakStats::new(&s.world, 0);
    s.world.step();
    stats.record(&s.world, 0.0, &mut |_| {});
    let report = stats.finish("d", &mut |_| {});
    for m in &s.world.meshes {
        // Springs between two geometric particles stretch as the skinning does and are not
        // counted.
        let ratios: Vec<f32> = (0..m.structural_springs)
            .filter(|&k| {
                let [a, b] = m.springs[k];
                m.spring_rest[k] > 0.0 && m.inv_mass[a as usize] + m.inv_mass[b as usize] > 0.0
            })
            .map(|k| {
                let [a, b] = m.springs[k];
                m.pos[a as usize].distance(m.pos[b as usize]) / m.spring_rest[k]
            })
            .collect();
        let max = ratios.iter().copied().fold(0.0f32, f32::max) as f64;
        let exact = p99_of(ratios);
        let got = report.mesh(&m.name).unwrap();
        // The soak multiplies by reciprocal rest lengths: equal to a rounding of the quotient.
        assert!(
            (got.max_stretch - max).abs() <= 1e-6 * max,
            "{}: {} vs {max}",
            m.name,
            got.max_stretch
        );
        assert!(
            // The bin is found in f32: a ratio within rounding of an edge may fall either side.
            got.p99_stretch >= exact - 1e-6 && got.p99_stretch - exact <= HIST_BIN + 1e-6,
            "{}: p99 {} against exact {exact}",
            m.name,
            got.p99_stretch
        );
    }
}

#[test]
fn the_face_is_a_mesh_of_its_own() {
    let mut s = load("face.ron");
    assert!(s.world.face.is_some());
    let opts = SoakOptions {
        frames: 120,
        window: 60,
    };
    let mut windows = 0;
    let report = soak::soak(&mut s.world, "face", &opts, |_| windows += 1);
    assert_eq!(windows, 2);
    let (last, face) = report.meshes.last().unwrap();
    assert_eq!(last, soak::FACE_NAME);
    check_finite("face", face);
    assert_eq!(face.nonfinite, 0);
    assert!(face.ms_per_frame > 0.0);
    assert!(face.max_kinetic_j > 0.0, "the face speaks");
    let text = soak::format_report(&report);
    assert!(text.contains("face"), "{text}");
}
