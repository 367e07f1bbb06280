#![allow(clippy::unwrap_used)]
//! Fitting the generic face to a head scan: a head the test builds (a known deformation of
//! the generic mask, remeshed finer, in millimetres, turned and moved), with its 68
//! landmarks as `.pts`, LJSON and a JSON list; the fitted mask must lie on the head and its
//! feature points on the landmarks, and the fitted face must play a track keeping its shape.

use std::path::{Path, PathBuf};
use std::process::Command;

use drape::face::fdp::FpId;
use drape::face::FaceModel;
use drape::scene::face_fit::fit_face_files;
use drape::scene::{self, FsSource};
use glam::{Quat, Vec3};

const DRAPE: &str = env!("CARGO_BIN_EXE_drape");

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn generic() -> FaceModel {
    scene::face::load_face(&FsSource, &root().join("assets/face/face.ron"))
        .unwrap()
        .model
}

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("drape-facefit-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The speaker: wider, a longer nose, a fuller chin than the generic face (face space).
fn deform(m: &FaceModel, p: Vec3) -> Vec3 {
    let nose = m.point(FpId::new(9, 3)).unwrap();
    let chin = m.point(FpId::new(2, 10)).unwrap();
    let bump = |c: Vec3, r: f32| (-(p - c).length_squared() / (r * r)).exp();
    Vec3::new(p.x * 1.08, p.y * 1.03, p.z * 1.04)
        + Vec3::Z * (0.005 * bump(nose, 0.02) + 0.003 * bump(chin, 0.025))
}

/// Face space → the scan's: millimetres, turned 20° and moved.
fn to_scan(p: Vec3) -> Vec3 {
    Quat::from_rotation_y(0.35) * p * 1000.0 + Vec3::new(120.0, 40.0, -30.0)
}

/// The head: the deformed mask, each triangle split in four (its own topology), as OBJ.
fn head_obj(m: &FaceModel) -> String {
    let mut pos: Vec<Vec3> = m.positions.iter().map(|p| deform(m, *p)).collect();
    let mut out = String::from("# a head scan made from a known face\n");
    let mut tris = Vec::new();
    let mut mids = std::collections::HashMap::new();
    for t in &m.triangles {
        let mut mid = |a: u32, b: u32| {
            *mids.entry((a.min(b), a.max(b))).or_insert_with(|| {
                pos.push((pos[a as usize] + pos[b as usize]) * 0.5);
                pos.len() as u32 - 1
            })
        };
        let [a, b, c] = *t;
        let (ab, bc, ca) = (mid(a, b), mid(b, c), mid(c, a));
        tris.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    for p in &pos {
        let q = to_scan(*p);
        out += &format!("v {} {} {}\n", q.x, q.y, q.z);
    }
    for t in &tris {
        out += &format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    out
}

/// The head's 68 landmarks in the scan's space: each at its feature point's deformed
/// vertex (two or more sharing a point spread around it), the others on mask vertices.
fn landmarks(m: &FaceModel) -> Vec<Vec3> {
    let mut out: Vec<Option<Vec3>> = vec![None; 68];
    for pm in drape::face::landmarks::IBUG68_POINTS {
        let Some(v) = m.vertex_of(pm.fp) else {
            continue;
        };
        let c = deform(m, m.positions[v as usize]);
        let n = pm.landmarks.len();
        for (k, &l) in pm.landmarks.iter().enumerate() {
            let a = std::f32::consts::TAU * k as f32 / n as f32;
            let off = if n == 1 {
                Vec3::ZERO
            } else {
                Vec3::new(a.cos(), a.sin(), 0.0) * 0.002
            };
            out[l as usize].get_or_insert(c + off);
        }
    }
    out.iter()
        .enumerate()
        .map(|(k, p)| to_scan(p.unwrap_or_else(|| deform(m, m.positions[k * 5]))))
        .collect()
}

fn pts(points: &[Vec3]) -> String {
    let mut s = String::from("version: 1\nn_points: 68\n{\n");
    for p in points {
        s += &format!("{} {} {}\n", p.x, p.y, p.z);
    }
    s + "}\n"
}

/// menpo's LJSON version 2, its points in a shuffled order, placed by the labels.
fn ljson(points: &[Vec3]) -> String {
    let order: Vec<usize> = (0..68).map(|k| (k * 29 + 7) % 68).collect();
    let list: Vec<String> = order
        .iter()
        .map(|&k| format!("[{}, {}, {}]", points[k].x, points[k].y, points[k].z))
        .collect();
    let at = |ibug: usize| order.iter().position(|&k| k == ibug).unwrap();
    let label = |name: &str, range: std::ops::Range<usize>| {
        let idx: Vec<String> = range.map(|i| at(i).to_string()).collect();
        format!("{{\"label\": \"{name}\", \"mask\": [{}]}}", idx.join(", "))
    };
    format!(
        "{{\"version\": 2, \"groups\": {{\"face_ibug_68\": {{\"landmarks\": {{\"points\": [{}], \"connectivity\": []}}, \"labels\": [{}]}}}}}}",
        list.join(", "),
        [
            label("jaw", 0..17),
            label("left_eyebrow", 17..22),
            label("right_eyebrow", 22..27),
            label("nose", 27..36),
            label("left_eye", 36..42),
            label("right_eye", 42..48),
            label("mouth", 48..68),
        ]
        .join(", ")
    )
}

fn json_list(points: &[Vec3]) -> String {
    let list: Vec<String> = points
        .iter()
        .map(|p| format!("[{}, {}, {}]", p.x, p.y, p.z))
        .collect();
    format!("[{}]", list.join(",\n"))
}

#[test]
fn the_mask_fitted_to_a_scan_lies_on_it_with_its_points_on_the_landmarks() {
    let m = generic();
    let dir = tmp("fit");
    std::fs::write(dir.join("head.obj"), head_obj(&m)).unwrap();
    let points = landmarks(&m);
    std::fs::write(dir.join("head.pts"), pts(&points)).unwrap();
    std::fs::write(dir.join("head.ljson"), ljson(&points)).unwrap();
    std::fs::write(dir.join("head.json"), json_list(&points)).unwrap();
    let face = root().join("assets/face/face.ron");
    let mut fits = Vec::new();
    for l in ["head.pts", "head.ljson", "head.json"] {
        let o = fit_face_files(&FsSource, &face, &dir.join("head.obj"), &dir.join(l)).unwrap();
        let r = &o.fit.report;
        eprintln!("{l}: {r:?}");
        assert!(r.fit.converged, "{l}: {r:?}");
        assert_eq!(
            r.reached,
            m.positions.len(),
            "{l}: every vertex on the head"
        );
        assert!(r.max_surface_m < 0.001, "{l}: {r:?}");
        assert!(r.max_point_m < 0.002, "{l}: {r:?}");
        fits.push(o);
    }
    // The three landmark files say the same.
    for f in &fits[1..] {
        for (a, b) in f.fit.positions.iter().zip(&fits[0].fit.positions) {
            assert!(a.distance(*b) < 1e-5);
        }
    }
    // The scan was put back at the mask's size and place: the fitted nose is the speaker's
    // longer one, the rest within a few millimetres of the known shape.
    let o = &fits[0];
    let s = o.fit.to_face.1;
    assert!((s - 0.001 / 1.04).abs() < 0.00006, "scale {s}");
    // Each fitted vertex near where the known deformation puts it (it may slide along the
    // surface, so not exactly there).
    let (r, sc, t) = o.fit.to_face;
    let off: Vec<f32> = m
        .positions
        .iter()
        .zip(&o.fit.positions)
        .map(|(g, f)| {
            let want = r * to_scan(deform(&m, *g)).as_dvec3() * sc + t;
            (want - f.as_dvec3()).length() as f32
        })
        .collect();
    // (The largest are feature points whose landmark the test placed for another point
    // sharing it, as 3.14 shares iBUG's 37 with 3.2: they follow their landmark.)
    let mut sorted = off.clone();
    sorted.sort_by(f32::total_cmp);
    let (p50, p90) = (sorted[sorted.len() / 2], sorted[sorted.len() * 9 / 10]);
    eprintln!("vertices from the known shape: median {p50} m, p90 {p90} m");
    assert!(p50 < 0.0015 && p90 < 0.004, "median {p50} p90 {p90}");

    // The command line writes the face; a scene plays a track on it and keeps its shape.
    let out = dir.join("fitted");
    let r = Command::new(DRAPE)
        .current_dir(root())
        .args(["fit-face", "--scan"])
        .arg(dir.join("head.obj"))
        .arg("--landmarks")
        .arg(dir.join("head.ljson"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(stdout.contains("landmark fit converged"), "{stdout}");
    let fitted = scene::face::load_face(&FsSource, &out.join("face.ron")).unwrap();
    assert!(fitted.fitted);
    for (a, b) in fitted.model.positions.iter().zip(&o.fit.positions) {
        assert!(a.distance(*b) < 1e-5);
    }
    let text = std::fs::read_to_string(root().join("assets/scenes/face.ron")).unwrap();
    let scenes = root().join("assets/scenes");
    let text = text
        .replace("\"../", &format!("\"{}/../", scenes.display()))
        .replacen(
            &format!("file: \"{}/../face/face.ron\"", scenes.display()),
            &format!("file: \"{}\"", out.join("face.ron").display()),
            1,
        );
    assert!(text.contains("fitted/face.ron"), "{text}");
    std::fs::write(dir.join("scene.ron"), &text).unwrap();
    let mut sc = scene::load_scene(&FsSource, &dir.join("scene.ron")).unwrap();
    let f = sc.world.face.as_ref().unwrap();
    let worst = f
        .sim
        .pos
        .iter()
        .zip(&o.fit.positions)
        .map(|(a, b)| Vec3::from(*a).distance(*b))
        .fold(0.0f32, f32::max);
    assert!(worst < 0.0005, "the neutral is the fitted head: {worst} m");
    let lip = m.vertex_of(FpId::new(2, 3)).unwrap() as usize;
    let start = f.sim.pos[lip];
    let mut moved = 0.0f32;
    for _ in 0..180 {
        sc.world.step();
        let f = sc.world.face.as_ref().unwrap();
        moved = moved.max(f.sim.pos[lip].distance(start));
        assert!(f.sim.pos.iter().all(|p| p.is_finite()));
    }
    assert!(moved > 0.002, "the lower lip speaks: {moved}");

    // The same from a scene field: the generic face, fitted to the scan as it loads.
    let generic_face = format!("file: \"{}/../face/face.ron\"", scenes.display());
    let text = std::fs::read_to_string(root().join("assets/scenes/face.ron"))
        .unwrap()
        .replace("\"../", &format!("\"{}/../", scenes.display()));
    let with_scan = text.replacen(
        &generic_face,
        &format!(
            "{generic_face}, scan: Some(ScanDesc(obj: \"head.obj\", landmarks: \"head.pts\"))"
        ),
        1,
    );
    assert_ne!(with_scan, text);
    std::fs::write(dir.join("scan_scene.ron"), &with_scan).unwrap();
    let sc = scene::load_scene(&FsSource, &dir.join("scan_scene.ron")).unwrap();
    let lf = sc.face.as_ref().unwrap();
    assert!(lf.fitted);
    for (a, b) in lf.model.positions.iter().zip(&o.fit.positions) {
        assert!(a.distance(*b) < 1e-5);
    }
    assert!(
        sc.files.contains(&dir.join("head.pts")),
        "reloads when the landmarks change"
    );
    let r = Command::new(DRAPE)
        .arg("check")
        .arg(dir.join("scan_scene.ron"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&r.stdout);
    assert!(
        stdout.contains("a speaker's own head (fitted to a scan)"),
        "{stdout}"
    );
    // A missing scan is named at its line in the scene.
    std::fs::write(
        dir.join("missing.ron"),
        with_scan.replacen("\"head.obj\"", "\"nobody.obj\"", 1),
    )
    .unwrap();
    let e = scene::load_scene(&FsSource, &dir.join("missing.ron")).unwrap_err();
    assert_eq!(e.path, dir.join("missing.ron"));
    assert!(e.message.contains("nobody.obj"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_scan_landmarks_are_refused_where_they_break() {
    let m = generic();
    let dir = tmp("bad");
    std::fs::write(dir.join("head.obj"), head_obj(&m)).unwrap();
    let points = landmarks(&m);
    let face = root().join("assets/face/face.ron");
    let fit = |name: &str, text: &str| {
        std::fs::write(dir.join(name), text).unwrap();
        fit_face_files(&FsSource, &face, &dir.join("head.obj"), &dir.join(name)).unwrap_err()
    };
    // 2D points cannot place a head.
    let flat: String = pts(&points)
        .lines()
        .map(|l| {
            let v: Vec<&str> = l.split(' ').collect();
            if v.len() == 3 {
                format!("{} {}\n", v[0], v[1])
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    let e = fit("flat.pts", &flat);
    assert!(
        e.message.contains("expected a scan's landmarks in 3D"),
        "{e}"
    );
    // A list of 67.
    let e = fit("short.json", &json_list(&points[..67]));
    assert_eq!((e.line, e.col), (Some(1), Some(1)));
    assert!(e.message.contains("a list of 67 points"), "{e}");
    // LJSON whose mouth label is one short, and one naming a point it lacks.
    let l = ljson(&points);
    let cut = l.replacen("\"mask\": [", "\"mask\": [999, ", 1);
    let e = fit("bad.ljson", &cut);
    assert!(
        e.message.contains("label `jaw` has 18 points: expected 17"),
        "{e}"
    );
    assert_eq!(e.line, Some(1));
    let e = fit("broken.ljson", &l[..l.len() - 3]);
    assert_eq!(e.line, Some(1));
    assert!(e.message.contains("expected a menpo LJSON file"), "{e}");
    // A scan with huge triangles (each spanning metres in every direction) cannot be
    // indexed: refused, naming the scan.
    let mut huge = head_obj(&m);
    let n = huge.lines().filter(|l| l.starts_with("v ")).count();
    for k in 0..40 {
        let d = 5000.0 + k as f32;
        huge += &format!("v {d} {d} {d}\nv -{d} {d} -{d}\nv {d} -{d} -{d}\n");
        let b = n + 3 * k + 1;
        huge += &format!("f {} {} {}\n", b, b + 1, b + 2);
    }
    std::fs::write(dir.join("huge.obj"), huge).unwrap();
    std::fs::write(dir.join("ok.pts"), pts(&points)).unwrap();
    let e =
        fit_face_files(&FsSource, &face, &dir.join("huge.obj"), &dir.join("ok.pts")).unwrap_err();
    assert_eq!(e.path, dir.join("huge.obj"));
    assert!(e.message.contains("too large to index"), "{e}");
    // Landmarks far from the scan (another head's).
    let far: Vec<Vec3> = points.iter().map(|p| *p * 1.5).collect();
    let e = fit("far.pts", &pts(&far));
    assert!(e.message.contains("found the scan within 20 mm"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_scans_texture_is_carried_onto_the_masks_uvs() {
    carries_the_texture("png");
}

#[test]
fn a_scans_jpeg_texture_is_carried_too() {
    carries_the_texture("jpg");
}

/// Fits a textured scan whose material names `head.EXT` and checks the baked texture.
fn carries_the_texture(ext: &str) {
    let m = generic();
    let dir = tmp(&format!("texture_{ext}"));
    // The head with UVs (a planar projection of the scan's x and y) and a texture whose
    // colour says where it is: red the u, green the v.
    let obj = head_obj(&m);
    let verts: Vec<Vec3> = obj
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            let v: Vec<f32> = l.split(' ').map(|x| x.parse().unwrap()).collect();
            Vec3::new(v[0], v[1], v[2])
        })
        .collect();
    let (lo, hi) = verts.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(l, h), p| (l.min(*p), h.max(*p)),
    );
    let uv = |p: Vec3| ((p.x - lo.x) / (hi.x - lo.x), (p.y - lo.y) / (hi.y - lo.y));
    let mut text = String::from("mtllib head.mtl\n");
    for l in obj.lines() {
        if let Some(f) = l.strip_prefix("f ") {
            let ids: Vec<&str> = f.split(' ').collect();
            text += &format!(
                "f {}/{} {}/{} {}/{}\n",
                ids[0], ids[0], ids[1], ids[1], ids[2], ids[2]
            );
        } else {
            text += l;
            text += "\n";
        }
    }
    for p in &verts {
        let (u, v) = uv(*p);
        text += &format!("vt {u} {v}\n");
    }
    std::fs::write(dir.join("head.obj"), text).unwrap();
    std::fs::write(
        dir.join("head.mtl"),
        format!("newmtl skin\nmap_Kd -s 1 1 1 head.{ext}\n"),
    )
    .unwrap();
    let img = image::RgbImage::from_fn(256, 256, |x, y| image::Rgb([x as u8, 255 - y as u8, 128]));
    img.save(dir.join(format!("head.{ext}"))).unwrap();
    std::fs::write(dir.join("head.pts"), pts(&landmarks(&m))).unwrap();
    let face = root().join("assets/face/face.ron");
    let o = fit_face_files(
        &FsSource,
        &face,
        &dir.join("head.obj"),
        &dir.join("head.pts"),
    )
    .unwrap();
    let baked = o.texture.as_ref().unwrap();
    // At each mask triangle's middle the baked texel is the scan's colour where that
    // point of the fitted mask lies.
    let (r, s, t) = o.fit.to_face;
    let (w, h) = (baked.width() as f32, baked.height() as f32);
    let mut checked = 0;
    let mut worst = 0.0f32;
    for tri in &m.triangles {
        let muv = tri
            .iter()
            .map(|&i| o.mask.uvs[i as usize])
            .sum::<glam::Vec2>()
            / 3.0;
        let p = tri
            .iter()
            .map(|&i| o.fit.positions[i as usize])
            .sum::<Vec3>()
            / 3.0;
        // The face's textures have v down, as the renderer samples them.
        let (x, y) = ((muv.x * w) as u32, (muv.y * h) as u32);
        if x >= baked.width() || y >= baked.height() {
            continue;
        }
        let scan_p = (r.inverse() * ((p.as_dvec3() - t) / s)).as_vec3();
        let (u, v) = uv(scan_p);
        let px = baked.get_pixel(x, y).0;
        let d = (px[0] as f32 - u * 255.0)
            .abs()
            .max((px[1] as f32 - v * 255.0).abs());
        worst = worst.max(d);
        checked += 1;
    }
    assert!(checked > 800, "{checked}");
    assert!(worst < 12.0, "colour off by {worst} of 255");
    // Written beside the mask and named by the face.
    let out = dir.join("fitted");
    let files = drape::scene::face_fit::write_face_fit(&out, &o, false).unwrap();
    assert!(files.contains(&out.join("skin.png")));
    let loaded = scene::face::load_face(&FsSource, &out.join("face.ron")).unwrap();
    assert_eq!(
        loaded.texture.as_ref().unwrap().dimensions(),
        baked.dimensions()
    );
    // A second write without --force keeps what is there.
    assert!(drape::scene::face_fit::write_face_fit(&out, &o, false).is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}
