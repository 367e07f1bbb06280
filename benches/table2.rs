//! The paper's table 2: simulation time per 60 Hz frame of the face mask, without speech
//! (the face holds its neutral expression: springs and projection only) and with speech
//! (the sample track drives every step). Each row's budget is 1/100 of the paper's notebook
//! (PC2) figure. `cargo bench --bench table2`.

use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion};
use drape::face::{FaceSim, Track};
use drape::scene::face::{load_face, parse_track};
use drape::scene::FsSource;

/// (id, paper vertices, paper PC2 seconds)
const ROWS: &[(&str, usize, f64)] = &[("mask", 526, 0.002), ("mask_speech", 526, 0.004)];

fn table2(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let Ok(face) = load_face(&FsSource, &root.join("assets/face/face.ron")) else {
        eprintln!("table2: cannot load assets/face/face.ron");
        return;
    };
    let track_path = root.join("assets/face/hello.track.csv");
    let Some(speech) = std::fs::read_to_string(&track_path)
        .ok()
        .and_then(|t| parse_track(&track_path, &t, 60.0).ok())
    else {
        eprintln!("table2: cannot load {}", track_path.display());
        return;
    };
    let neutral = face.model.neutral();
    let still = Track {
        fps: 60.0,
        points: neutral.iter().map(|(id, _)| *id).collect(),
        frames: vec![neutral.iter().map(|(_, p)| *p).collect()],
        head: Vec::new(),
    };
    let mut group = c.benchmark_group("table2");
    group
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_secs(1))
        .sample_size(30);
    let mut report = Vec::new();
    for &(id, paper_vertices, paper_s) in ROWS {
        let track = if id == "mask" {
            still.clone()
        } else {
            speech.clone()
        };
        let mut sim = FaceSim::new(&face.model, face.params.clone(), track);
        let len = sim.track.len();
        let mut frames = 0u64;
        let start = std::time::Instant::now();
        group.bench_function(id, |b| {
            b.iter(|| {
                // Loop the track without the set-up cost of rewinding.
                if sim.frame + 1 >= len && len > 1 {
                    sim.frame = 0;
                }
                frames += 1;
                sim.step();
                black_box(sim.jaw_angle)
            })
        });
        let per_frame = start.elapsed().as_secs_f64() / frames.max(1) as f64;
        report.push((id, paper_vertices, sim.len(), paper_s, per_frame));
    }
    group.finish();
    println!(
        "\ntable2: face simulation time per frame (mean over all iterations, including warm-up)"
    );
    println!(
        "{:<12} {:>6} {:>6} {:>10} {:>10} {:>10}",
        "row", "paper", "ours", "paper PC2", "budget", "measured"
    );
    for (id, pv, n, paper, t) in report {
        let budget = paper / 100.0;
        println!(
            "{id:<12} {pv:>6} {n:>6} {:>8.0}µs {:>8.0}µs {:>8.1}µs {}",
            paper * 1e6,
            budget * 1e6,
            t * 1e6,
            if t <= budget {
                "within budget"
            } else {
                "OVER BUDGET"
            }
        );
    }
}

criterion_group!(benches, table2);
criterion_main!(benches);
