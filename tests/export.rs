//! `drape export`: what is written is what was simulated, frame by frame, in each format
//! (PC2 read back by its header, OBJ sequences read back by Drape's own parser, glTF checked
//! by the `gltf` crate's validation and its morph targets summed back).

#![allow(clippy::unwrap_used, clippy::needless_range_loop)]

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use drape::export::{ExportFormat, Exporter};
use drape::scene::{self, LoadedScene};
use glam::Vec3;

const DRAPE: &str = env!("CARGO_BIN_EXE_drape");

fn tmp(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("drape-export-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn default_scene() -> LoadedScene {
    scene::load_builtin().unwrap()
}

/// Every mesh's world positions as drawn (the skin pressed under the garments) after each
/// of frames 1..=n.
fn simulated(n: u32) -> Vec<Vec<Vec<Vec3>>> {
    let mut s = default_scene();
    let mut out = Vec::new();
    for _ in 0..n {
        s.world.step();
        let shift = s.world.origin.as_vec3();
        out.push(
            (0..s.world.meshes.len())
                .map(|k| {
                    let shown = s.world.shown(k).iter();
                    shown.map(|p| Vec3::from(*p) + shift).collect()
                })
                .collect(),
        );
    }
    out
}

fn export(dir: &Path, format: ExportFormat, frames: u32, first: u64) -> Vec<PathBuf> {
    let mut s = default_scene();
    let mut e = Exporter::new(&s, dir, format, frames, first).unwrap();
    for f in 1..first + frames as u64 {
        s.world.step();
        if f >= first {
            e.record(&s, &s.world).unwrap();
        }
    }
    e.finish().unwrap()
}

fn read_pc2(path: &Path) -> (u32, f32, f32, Vec<Vec<Vec3>>) {
    let b = std::fs::read(path).unwrap();
    assert_eq!(&b[..12], b"POINTCACHE2\0");
    let i32_at = |o: usize| i32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let f32_at = |o: usize| f32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    assert_eq!(i32_at(12), 1, "version");
    let (points, start, rate, samples) = (i32_at(16) as usize, f32_at(20), f32_at(24), i32_at(28));
    assert_eq!(b.len(), 32 + samples as usize * points * 12);
    let frames = (0..samples as usize)
        .map(|s| {
            (0..points)
                .map(|p| {
                    let o = 32 + (s * points + p) * 12;
                    Vec3::new(f32_at(o), f32_at(o + 4), f32_at(o + 8))
                })
                .collect()
        })
        .collect();
    (points as u32, start, rate, frames)
}

#[test]
fn pc2_holds_every_simulated_frame_and_its_mesh() {
    let dir = tmp("pc2");
    let files = export(&dir, ExportFormat::Pc2, 12, 9);
    let sim = simulated(20);
    let s = default_scene();
    assert_eq!(files.len(), 2 * s.world.meshes.len());
    for (k, m) in s.world.meshes.iter().enumerate() {
        let (points, start, rate, frames) = read_pc2(&dir.join(format!("{}.pc2", m.name)));
        assert_eq!(points as usize, m.len());
        assert_eq!((start, rate, frames.len()), (9.0, 1.0, 12));
        for (j, f) in frames.iter().enumerate() {
            // Sample j is frame 9 + j: bit for bit what the simulation had.
            assert_eq!(f, &sim[8 + j][k], "{} sample {j}", m.name);
        }
        // The OBJ beside it has the cache's vertex order and the mesh's triangles, at the
        // first exported frame.
        let path = dir.join(format!("{}.obj", m.name));
        let obj = scene::obj::parse_obj(&path, &std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(obj.positions.len(), m.len());
        assert_eq!(obj.triangles.len(), s.trimeshes[k].triangles.len());
        for (a, b) in obj.positions.iter().zip(&sim[8][k]) {
            assert!(a.distance(*b) < 1e-4, "{a} vs {b}");
        }
    }
}

#[test]
fn obj_sequences_read_back_as_the_frames() {
    let dir = tmp("obj");
    let files = export(&dir, ExportFormat::Obj, 3, 1);
    let sim = simulated(3);
    let s = default_scene();
    assert_eq!(files.len(), 3 * s.world.meshes.len());
    for (k, m) in s.world.meshes.iter().enumerate() {
        for f in 0..3 {
            let path = dir.join(&m.name).join(format!("frame_{:04}.obj", f + 1));
            let text = std::fs::read_to_string(&path).unwrap();
            let obj = scene::obj::parse_obj(&path, &text).unwrap();
            assert_eq!(obj.triangles.len(), s.trimeshes[k].triangles.len());
            let worst = obj
                .positions
                .iter()
                .zip(&sim[f][k])
                .map(|(a, b)| a.distance(*b))
                .fold(0.0f32, f32::max);
            // Five decimals of a metre.
            assert!(worst < 1e-5, "{} frame {}: {worst}", m.name, f + 1);
        }
    }
}

#[test]
fn gltf_is_valid_and_its_morph_targets_give_back_every_frame() {
    let dir = tmp("gltf");
    let files = export(&dir, ExportFormat::Gltf, 6, 1);
    assert_eq!(files.len(), 2);
    let json = std::fs::read(dir.join("animation.gltf")).unwrap();
    let bin = std::fs::read(dir.join("animation.bin")).unwrap();
    // The gltf crate validates the document against the specification on load.
    let doc = gltf::Gltf::from_slice(&json).unwrap();
    let sim = simulated(6);
    let s = default_scene();
    assert_eq!(doc.meshes().count(), s.world.meshes.len());
    let read_vec3 = |a: &gltf::Accessor| -> Vec<Vec3> {
        let v = a.view().unwrap();
        let start = v.offset() + a.offset();
        (0..a.count())
            .map(|i| {
                let o = start + i * 12;
                let f = |k: usize| f32::from_le_bytes(bin[o + k..o + k + 4].try_into().unwrap());
                Vec3::new(f(0), f(4), f(8))
            })
            .collect()
    };
    for (k, mesh) in doc.meshes().enumerate() {
        assert_eq!(mesh.name(), Some(s.world.meshes[k].name.as_str()));
        let prim = mesh.primitives().next().unwrap();
        let base = read_vec3(&prim.get(&gltf::Semantic::Positions).unwrap());
        assert_eq!(base, sim[0][k]);
        let targets: Vec<_> = prim.morph_targets().collect();
        assert_eq!(targets.len(), 5);
        for (f, t) in targets.iter().enumerate() {
            let d = read_vec3(&t.positions().unwrap());
            for ((b, d), want) in base.iter().zip(&d).zip(&sim[f + 1][k]) {
                assert!((*b + *d).distance(*want) < 1e-6);
            }
        }
    }
    // One animation channel per mesh, on its weights, one key per frame at 60 Hz.
    let anim = doc.animations().next().unwrap();
    assert_eq!(anim.channels().count(), s.world.meshes.len());
    for c in anim.channels() {
        assert_eq!(
            c.target().property(),
            gltf::animation::Property::MorphTargetWeights
        );
        let input = c.sampler().input();
        assert_eq!(input.count(), 6);
        assert_eq!(c.sampler().output().count(), 6 * 5);
    }
}

#[test]
fn the_command_line_exports_and_refuses_what_it_cannot() {
    let dir = tmp("cli");
    let out = Command::new(DRAPE)
        .args(["export", "--range", "3..5", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("wrote frames 3..5 of `Walk in trousers and blouse` (6 files)"),
        "{err}"
    );
    let (_, start, _, frames) = read_pc2(&dir.join("skin.pc2"));
    assert_eq!((start, frames.len()), (3.0, 3));
    // The face's mask is exported with the body in a scene that has one.
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = Command::new(DRAPE)
        .arg("export")
        .arg(root.join("assets/scenes/complete.ron"))
        .args(["--frames", "2", "--format", "obj", "--out"])
        .arg(dir.join("complete"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let face = dir.join("complete/face/frame_0002.obj");
    let obj = scene::obj::parse_obj(&face, &std::fs::read_to_string(&face).unwrap()).unwrap();
    assert!(obj.positions.len() > 400, "{}", obj.positions.len());
    // Bad ranges and too long a glTF are bad input (exit 2), said before anything runs.
    for (args, want) in [
        (vec!["--range", "5..3"], "expected 1 ≤ A ≤ B"),
        (vec!["--range", "0..3"], "expected at least 1 frame"),
        (vec!["--range", "3"], "expected A..B"),
        (
            vec!["--frames", "1001", "--format", "gltf"],
            "a glTF export holds at most 1000",
        ),
        (
            vec!["--frames", "3", "--range", "1..2"],
            "cannot be used with",
        ),
    ] {
        let out = Command::new(DRAPE)
            .arg("export")
            .args(&args)
            .arg("--out")
            .arg(dir.join("bad"))
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

#[test]
fn uv_seams_survive_a_round_trip_through_obj() {
    // A strip of two quads wrapped into a seam: vertices 2 and 5 (the seam) take u = 1 in
    // the second quad's faces and u = 0 where the first quad starts, as a cylinder's UVs do.
    let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nv 2 0 0\nv 2 1 0\n\
vt 0 0\nvt 0.5 0\nvt 0 1\nvt 0.5 1\nvt 1 0\nvt 1 1\n\
f 1/1 2/2 4/4\nf 1/1 4/4 3/3\nf 2/2 5/5 6/6\nf 2/2 6/6 4/4\n\
f 5/1 1/5 3/6\n";
    let p = Path::new("seam.obj");
    let m = scene::obj::parse_obj(p, text).unwrap();
    assert_eq!(m.corner_uvs.len(), 5);
    // Vertex 5 (index 4) has u = 1 in face 3 and u = 0 in face 5: both kept per corner.
    assert_eq!(m.corner_uvs[2][1], glam::Vec2::new(1.0, 0.0));
    assert_eq!(m.corner_uvs[4][0], glam::Vec2::new(0.0, 0.0));
    let written = scene::obj::write_obj(&m, &[], "seam");
    assert_eq!(
        written.matches("\nvt ").count() + usize::from(written.starts_with("vt ")),
        6
    );
    let back = scene::obj::parse_obj(p, &written).unwrap();
    assert_eq!(back.triangles, m.triangles);
    assert_eq!(back.corner_uvs, m.corner_uvs);
}

#[test]
fn a_crowd_exports_every_member_at_its_place_in_the_scenes_order() {
    // Three members: the first and third share a start (one simulation, two places), the
    // second starts half a second later, turned a quarter about +y.
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/default.ron"),
    )
    .unwrap();
    let dir = tmp("crowd-scene");
    std::fs::create_dir_all(&dir).unwrap();
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes");
    let t = text.trim_end().trim_end_matches(')').to_string()
        + "    crowd: [\n        CrowdMember(position: Vec3(0.0, 0.0, 0.0)),\n        CrowdMember(position: Vec3(3.0, 0.0, 0.0), heading: 90.0, time_offset: 0.5),\n        CrowdMember(position: Vec3(-2.0, 0.0, 1.0)),\n    ],\n)\n";
    let t = t.replace("\"../", &format!("\"{}/../", scenes.display()));
    std::fs::write(dir.join("three.ron"), t).unwrap();
    let mut s = scene::load_scene(&scene::FsSource, &dir.join("three.ron")).unwrap();
    let out = tmp("crowd");
    let mut e = Exporter::new(&s, &out, ExportFormat::Obj, 2, 1).unwrap();
    for _ in 0..2 {
        s.world.step();
        e.record(&s, &s.world).unwrap();
    }
    let files = e.finish().unwrap();
    let names: Vec<String> = s.world.meshes.iter().map(|m| m.name.clone()).collect();
    assert_eq!(files.len(), 3 * names.len() * 2, "{files:?}");
    let w = &s.world;
    assert_eq!(w.members, [0, 2]);
    assert_eq!(w.crowd[0].members, [1]);
    let read = |mesh: &str, member: usize| {
        let path = out.join(format!("{mesh}_{member:03}/frame_0002.obj"));
        let text = std::fs::read_to_string(&path).unwrap();
        scene::obj::parse_obj(&path, &text).unwrap().positions
    };
    for (k, name) in names.iter().enumerate() {
        // Each member is its simulation's mesh as drawn, turned by its heading and moved
        // to its place.
        let at = |sim: &drape::sim::World, turn: f32, place: Vec3| -> Vec<Vec3> {
            let shift = sim.origin.as_vec3();
            sim.shown(k)
                .iter()
                .map(|p| {
                    glam::Quat::from_rotation_y(turn.to_radians()) * (Vec3::from(*p) + shift)
                        + place
                })
                .collect()
        };
        for (member, expect) in [
            (0, at(w, 0.0, Vec3::ZERO)),
            (1, at(&w.crowd[0], 90.0, Vec3::new(3.0, 0.0, 0.0))),
            (2, at(w, 0.0, Vec3::new(-2.0, 0.0, 1.0))),
        ] {
            let got = read(name, member);
            assert_eq!(got.len(), expect.len());
            let worst = got
                .iter()
                .zip(&expect)
                .map(|(a, b)| a.distance(*b))
                .fold(0.0f32, f32::max);
            assert!(worst < 1e-4, "{name}_{member:03}: {worst} m off");
        }
    }
    // The second member is not a copy of the first: it started later in the walk.
    let worst = w.meshes[0]
        .pos
        .iter()
        .zip(&w.crowd[0].meshes[0].pos)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    assert!(worst > 0.01, "{worst}");
}
