//! OBJ loading speed: `drape::scene::obj::parse_obj` on generated grid meshes of about 10k,
//! 100k and 1M vertices, and a 13k-vertex "body" grid with body-like groups. The text is
//! generated once, in memory, outside the timed loop; throughput is in vertices.
//! `cargo bench --bench load` runs every row, `cargo bench --bench load -- load/obj_100k` one.

use std::fmt::Write as _;
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use drape::scene::obj::parse_obj;

/// An OBJ text of a `cols` × `rows` vertex grid wrapped around a vertical cylinder (radius
/// 0.15 m, 1.7 m tall, like a body part), with `vt` and `vn` per vertex, two triangles per
/// cell as `f a/a/a b/b/b c/c/c`, and the cells split by rows into the named `g` groups.
fn grid_obj(cols: usize, rows: usize, groups: &[&str]) -> String {
    let n = cols * rows;
    // About 30 + 20 + 25 bytes of vertex data and 2 × 45 bytes of faces per vertex.
    let mut s = String::with_capacity(n * 170 + 256);
    let _ = writeln!(s, "# generated grid, {cols} x {rows} vertices");
    let radius = 0.15f64;
    let height = 1.7f64;
    let theta = |c: usize| c as f64 / (cols - 1) as f64 * std::f64::consts::PI * 1.5;
    for r in 0..rows {
        let y = r as f64 / (rows - 1) as f64 * height;
        for c in 0..cols {
            let t = theta(c);
            // A little bulge so the coordinates are not all on one circle.
            let rr = radius * (1.0 + 0.08 * (y * 7.0).sin());
            let _ = writeln!(s, "v {:.6} {:.6} {:.6}", rr * t.cos(), y, rr * t.sin());
        }
    }
    for r in 0..rows {
        for c in 0..cols {
            let _ = writeln!(
                s,
                "vt {:.6} {:.6}",
                c as f64 / (cols - 1) as f64,
                r as f64 / (rows - 1) as f64
            );
        }
    }
    for _ in 0..rows {
        for c in 0..cols {
            let t = theta(c);
            let _ = writeln!(s, "vn {:.6} {:.6} {:.6}", t.cos(), 0.0, t.sin());
        }
    }
    let cells = rows - 1;
    let per_group = cells.div_ceil(groups.len().max(1));
    for r in 0..cells {
        if groups.is_empty() {
            // No groups: one implicit default group.
        } else if r % per_group == 0 {
            let _ = writeln!(s, "g {}", groups[r / per_group]);
        }
        for c in 0..cols - 1 {
            // 1-based indices of the cell's corners.
            let a = r * cols + c + 1;
            let b = a + 1;
            let d = a + cols;
            let e = d + 1;
            let _ = writeln!(s, "f {a}/{a}/{a} {b}/{b}/{b} {e}/{e}/{e}");
            let _ = writeln!(s, "f {a}/{a}/{a} {e}/{e}/{e} {d}/{d}/{d}");
        }
    }
    s
}

/// (row id, columns, rows, groups, samples, measurement seconds)
type Row = (
    &'static str,
    usize,
    usize,
    &'static [&'static str],
    usize,
    u64,
);

const ROWS: &[Row] = &[
    ("obj_10k", 100, 100, &["front", "back"], 20, 4),
    ("obj_100k", 317, 316, &["front", "back"], 10, 10),
    ("obj_1m", 1000, 1000, &["front", "back"], 10, 20),
    (
        "body_13k",
        115,
        115,
        &["head", "torso", "arm_l", "arm_r", "leg_l", "leg_r"],
        10,
        2,
    ),
];

fn load(c: &mut Criterion) {
    let path = Path::new("bench.obj");
    let mut group = c.benchmark_group("load");
    group.warm_up_time(Duration::from_secs(1));
    for &(id, cols, rows, groups, samples, secs) in ROWS {
        let text = grid_obj(cols, rows, groups);
        let vertices = cols * rows;
        // Check once that the text loads, so the timed loop measures a successful parse.
        match parse_obj(path, &text) {
            Ok(m) if m.positions.len() == vertices => {}
            Ok(m) => {
                eprintln!(
                    "load/{id}: expected {vertices} vertices, parsed {}",
                    m.positions.len()
                );
                continue;
            }
            Err(e) => {
                eprintln!("load/{id}: the generated OBJ does not load: {e}");
                continue;
            }
        }
        group
            .sample_size(samples)
            .measurement_time(Duration::from_secs(secs))
            .throughput(Throughput::Elements(vertices as u64));
        group.bench_function(id, |b| {
            b.iter(|| parse_obj(black_box(path), black_box(&text)))
        });
    }
    group.finish();
}

/// Real motion capture: parsing the CMU clip (31 joints, 2,752 frames at 120 fps) and
/// retargeting it onto the default character (foot locking and the loop cross-fade
/// included), the work a scene that names a BVH adds to its load.
fn motion(c: &mut Criterion) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let bvh_path = root.join("assets/motions/cmu_01_01.bvh");
    let (Ok(text), Ok(scene)) = (
        std::fs::read_to_string(&bvh_path),
        drape::scene::load_scene(
            &drape::scene::FsSource,
            &root.join("assets/scenes/default.ron"),
        ),
    ) else {
        eprintln!("load/bvh: cannot read the shipped CMU clip or the default scene");
        return;
    };
    let Ok((source, _)) = drape::scene::bvh::parse_bvh(&bvh_path, &text) else {
        eprintln!("load/bvh: the shipped CMU clip does not parse");
        return;
    };
    let body = scene.world.body.clone();
    let opts = drape::rig::retarget::RetargetOptions::default();
    let mut group = c.benchmark_group("load");
    group
        .sample_size(20)
        .measurement_time(Duration::from_secs(3))
        .throughput(Throughput::Elements(source.frames() as u64));
    group.bench_function("bvh_cmu_01_01", |b| {
        b.iter(|| drape::scene::bvh::parse_bvh(black_box(&bvh_path), black_box(&text)))
    });
    group.bench_function("retarget_cmu_01_01", |b| {
        b.iter(|| drape::rig::retarget::retarget(black_box(&source), black_box(&body), &opts))
    });
    group.finish();
}

criterion_group!(benches, load, motion);
criterion_main!(benches);
