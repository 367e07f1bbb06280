#![allow(clippy::unwrap_used)]
//! The MPEG-4 face: feature points follow the track, the jaw angle is recovered, no vertex
//! ends a frame inside the skull or jaw, fitting converges, FAP files round-trip, and bad
//! tracks and FAP files get errors with file and line.

use std::path::Path;

use drape::face::fdp::{self, FpId};
use drape::face::speech::speech_track;
use drape::face::{FaceSim, Track};
use drape::scene::face::{
    fap_to_track, load_face, parse_fap, parse_track, write_fap, write_track, FapFile, LoadedFace,
};
use drape::scene::{load_scene, FsSource};
use glam::{Quat, Vec3};

fn face() -> LoadedFace {
    load_face(
        &FsSource,
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/face/face.ron"),
    )
    .unwrap()
}

fn sample_track() -> Track {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/face/hello.track.csv");
    parse_track(&p, &std::fs::read_to_string(&p).unwrap(), 60.0).unwrap()
}

#[test]
fn the_generic_face_matches_the_paper() {
    let f = face();
    let m = &f.model;
    let (v, t) = (m.positions.len() as f32, m.triangles.len() as f32);
    // Within 15% of the paper's 526 vertices and 876 triangles (MediaPipe's 468-vertex
    // canonical face with its eyes and mouth opened).
    assert!((v / 526.0 - 1.0).abs() < 0.15, "{v} vertices");
    assert!((t / 876.0 - 1.0).abs() < 0.15, "{t} triangles");
    assert_eq!(m.muscles.len(), 28);
    assert!(
        m.muscles.iter().all(|mu| !mu.vertices.is_empty()),
        "every muscle moves vertices"
    );
    // 62 feature points on the mask; the pupils sit on the eyeballs: 64 in all.
    assert_eq!(m.points.len(), 62);
    assert_eq!(m.fixed_points.len(), 2);
    let mut all: Vec<FpId> = m
        .points
        .iter()
        .map(|p| p.0)
        .chain(m.fixed_points.iter().map(|p| p.0))
        .collect();
    all.sort();
    all.dedup();
    assert_eq!(all.len(), fdp::FEATURE_POINTS.len());
    for id in fdp::TRACKED {
        assert!(m.vertex_of(id).is_some(), "tracked point {id} has a vertex");
    }
    // The lips can part: the inner lip points are distinct vertices at the same place.
    let (up, down) = (
        m.vertex_of(FpId::new(2, 2)).unwrap(),
        m.vertex_of(FpId::new(2, 3)).unwrap(),
    );
    assert_ne!(up, down);
    assert!(m.positions[up as usize].distance(m.positions[down as usize]) < 1e-6);
    assert!(f.texture.is_some());
    for part in [
        "eye_l",
        "eye_r",
        "teeth_upper",
        "teeth_lower",
        "tongue",
        "hair",
    ] {
        assert!(f.parts.group_vertices(part).is_some(), "{part}");
    }
}

#[test]
fn fitting_converges_and_reproduces_the_speakers_neutral_points() {
    let f = face();
    let track = sample_track();
    let sim = FaceSim::new(&f.model, f.params.clone(), track.clone());
    assert!(sim.fit.converged, "{:?}", sim.fit);
    assert!(sim.fit.residual <= f.params.fit_tolerance);
    // Every tracked point of the fitted face is where the speaker's neutral face has it.
    for (k, id) in track.points.iter().enumerate() {
        let fitted = Vec3::from(sim.rest[f.model.vertex_of(*id).unwrap() as usize]);
        assert!(fitted.distance(track.frames[0][k]) < 1e-5, "{id}");
    }
    // And the speaker differs from the generic face, so this was a real fit.
    let generic = f.model.point(FpId::new(8, 3)).unwrap();
    assert!(generic.distance(track.position(0, FpId::new(8, 3)).unwrap()) > 1e-3);
}

#[test]
fn lip_points_follow_the_track_exactly_and_nothing_enters_skull_or_jaw() {
    let f = face();
    let track = sample_track();
    let mut sim = FaceSim::new(&f.model, f.params.clone(), track.clone());
    // At the fitted neutral nothing is folded; the measure sees every interior edge.
    assert_eq!(sim.fold(), drape::face::fold::Fold::default());
    assert!(
        sim.folds.edges() > sim.triangles.len(),
        "{}",
        sim.folds.edges()
    );
    let lips: Vec<FpId> = track
        .points
        .iter()
        .copied()
        .filter(|p| p.group == 2 || p.group == 8)
        .collect();
    assert!(lips.len() >= 12);
    let mut opened = 0.0f32;
    for frame in 1..track.len() {
        sim.step();
        assert_eq!(sim.frame, frame);
        for &id in &lips {
            let want = track.position(frame, id).unwrap();
            let got = sim.point(id).unwrap();
            assert!(
                got.distance(want) < 1e-4,
                "frame {frame} {id}: {got} vs {want}"
            );
        }
        assert!(
            sim.max_penetration() < 1e-4,
            "frame {frame}: {}",
            sim.max_penetration()
        );
        assert!(sim.pos.iter().all(|p| p.is_finite()));
        opened = opened.max(sim.jaw_angle);
        let fold = sim.fold();
        assert!(fold.max_fold_deg.is_finite() && fold.max_fold_deg <= 180.0);
        assert!(fold.turned as usize <= sim.triangles.len());
    }
    assert!(
        opened.to_degrees() > 3.0,
        "the jaw opens while speaking: {opened}"
    );
}

#[test]
fn the_shipped_speech_track_never_folds_the_face() {
    // The sample track played through: no edge creases more than 35° from the fitted
    // neutral, no triangle turns past 60°.
    let f = face();
    let mut sim = FaceSim::new(&f.model, f.params.clone(), sample_track());
    let mut worst = (0.0f32, 0);
    for frame in 1..sim.track.len() {
        sim.step();
        let fold = sim.fold();
        assert_eq!(fold.turned, 0, "frame {frame}");
        if fold.max_fold_deg > worst.0 {
            worst = (fold.max_fold_deg, frame);
        }
    }
    assert!(worst.0 > 5.0, "the face moves: {worst:?}");
    assert!(worst.0 <= 35.0, "{:.1}° at frame {}", worst.0, worst.1);
}

#[test]
fn the_jaw_angle_of_a_known_rotation_is_recovered() {
    let f = face();
    let m = &f.model;
    let neutral = m.neutral();
    let pivot = m.jaw_pivot;
    // A synthetic track: the chin and lower lip turn about the jaw pivot by a known angle;
    // the point below the nose stays.
    let angles: Vec<f32> = (0..60).map(|k| (k as f32 * 0.4).to_radians()).collect();
    let points: Vec<FpId> = vec![fdp::JAW_TOP, fdp::JAW_CHIN, FpId::new(2, 3)];
    let at = |id| neutral.iter().find(|(p, _)| *p == id).unwrap().1;
    let frames = angles
        .iter()
        .map(|&a| {
            let q = Quat::from_axis_angle(m.jaw_axis, a);
            points
                .iter()
                .map(|&id| {
                    let p = at(id);
                    if id == fdp::JAW_TOP {
                        p
                    } else {
                        q * (p - pivot) + pivot
                    }
                })
                .collect()
        })
        .collect();
    let track = Track {
        fps: 60.0,
        points,
        frames,
        head: Vec::new(),
    };
    let sim = FaceSim::new(m, f.params.clone(), track);
    for (k, &a) in angles.iter().enumerate() {
        let got = sim.jaw_angle_at(k);
        assert!(
            (got - a).abs().to_degrees() < 1.0,
            "frame {k}: {} vs {}",
            got.to_degrees(),
            a.to_degrees()
        );
    }
}

#[test]
fn fap_files_round_trip_and_drive_the_face() {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/face/smile.fap");
    let text = std::fs::read_to_string(&p).unwrap();
    let fap = parse_fap(&p, &text).unwrap();
    assert_eq!(fap.fps, 25.0);
    assert_eq!(fap.frames.len(), 100);
    let again = parse_fap(&p, &write_fap(&fap)).unwrap();
    assert_eq!(again, fap);
    // Converted through the FAPU and resampled to 60 Hz: the jaw opens (FAP 3) by
    // value × MNS.
    let f = face();
    let fapu = f.model.fapu();
    let track = fap_to_track(&fap, &f.model.neutral(), &fapu, 60.0);
    assert_eq!(track.len(), (99.0 / 25.0 * 60.0) as usize + 1);
    let k = 12; // t = 0.2 s, on a 25 Hz sample
    let chin0 = track.position(0, fdp::JAW_CHIN).unwrap();
    let chin = track.position(k, fdp::JAW_CHIN).unwrap();
    let open = fap.frames[5][2].unwrap() as f32;
    assert!(((chin0.y - chin.y) - open * fapu.mns).abs() < 1e-6);
    // Tracks round-trip through their CSV too.
    let csv = write_track(&track);
    let back = parse_track(Path::new("t.csv"), &csv, 60.0).unwrap();
    assert_eq!(back.len(), track.len());
    assert!((back.frames[7][3] - track.frames[7][3]).length() < 1e-4);
}

#[test]
fn eyeball_faps_turn_the_eyes() {
    // Two frames: at rest, then the left eye 0.2 rad to the face's left and 0.1 rad down,
    // the right 0.15 rad to the face's right.
    let mut frames = vec![vec![None; 68], vec![None; 68]];
    frames[1][22] = Some(20_000);
    frames[1][24] = Some(10_000);
    frames[1][23] = Some(-15_000);
    let fap = FapFile {
        version: "2.1".into(),
        name: "look".into(),
        fps: 60.0,
        frames,
    };
    let f = face();
    let mut points = f.model.neutral();
    points.extend(
        f.model
            .fixed_points
            .iter()
            .filter(|(id, _)| fdp::PUPILS.contains(id)),
    );
    let track = fap_to_track(&fap, &points, &f.model.fapu(), 60.0);
    let mut sim = FaceSim::new(&f.model, f.params.clone(), track);
    assert_eq!(sim.eye_turns(), [glam::Quat::IDENTITY; 2]);
    sim.step();
    let [l, r] = sim.eye_turns();
    let want_l = fdp::eye_rotation(0.2, 0.1);
    let want_r = fdp::eye_rotation(-0.15, 0.0);
    for v in [glam::Vec3::X, glam::Vec3::Y, glam::Vec3::Z] {
        assert!((l * v - want_l * v).length() < 1e-4, "{l:?}");
        assert!((r * v - want_r * v).length() < 1e-4, "{r:?}");
    }
    // Looking left moves the pupil towards +x, looking down towards −y.
    let gaze = l * glam::Vec3::Z;
    assert!(gaze.x > 0.19 && gaze.y < -0.09, "{gaze}");
}

#[test]
fn a_track_at_another_rate_is_resampled_to_the_faces() {
    // 25 frames a second of a point moving 1 cm a second: at 60 Hz, the same motion.
    let mut text = String::from("# fps: 25\nframe,fp,x,y,z\n");
    for f in 0..26 {
        text += &format!("{f},2.1,{},0,0\n", 0.01 * f as f32 / 25.0);
    }
    let t = parse_track(Path::new("t.csv"), &text, 60.0).unwrap();
    assert_eq!(t.fps, 60.0);
    assert_eq!(t.len(), 61);
    for (k, f) in t.frames.iter().enumerate() {
        assert!((f[0].x - 0.01 * k as f32 / 60.0).abs() < 1e-7, "frame {k}");
    }
}

fn track_err(text: &str) -> String {
    parse_track(Path::new("bad.csv"), text, 60.0)
        .unwrap_err()
        .to_string()
}

#[test]
fn bad_tracks_name_file_line_and_what_was_expected() {
    let head = "# fps: 60\nframe,fp,x,y,z\n";
    let e = track_err(&format!("{head}0,2.1,0,0\n"));
    assert!(e.contains("bad.csv:3") && e.contains("5 columns"), "{e}");
    let e = track_err(&format!("{head}0,7.7,0,0,0\n"));
    assert!(
        e.contains("bad.csv:3") && e.contains("unknown feature point `7.7`"),
        "{e}"
    );
    let e = track_err("# fps: 0\nframe,fp,x,y,z\n0,2.1,0,0,0\n");
    assert!(
        e.contains("bad.csv:1:8") && e.contains("frame rate 0 is out of range"),
        "{e}"
    );
    let e = track_err(&format!("{head}0,2.1,0,0,0\n0,2.2,0,0,0\n1,2.1,0,0,0\n"));
    assert!(
        e.contains("missing feature points 2.2") && e.contains("truncated"),
        "{e}"
    );
    let e = track_err(&format!("{head}0,2.1,0,0,0\n2,2.1,0,0,0\n"));
    assert!(
        e.contains("bad.csv:4") && e.contains("expected frame 1"),
        "{e}"
    );
    let e = track_err(&format!("{head}0,2.1,x,0,0\n"));
    assert!(e.contains("not a finite number"), "{e}");
    let e = track_err("frame,fp,x,y,z\n0,2.1,0,0,0\n");
    assert!(e.contains("fps"), "{e}");
}

#[test]
fn bad_fap_files_name_file_line_and_what_was_expected() {
    let ok = FapFile {
        version: "2.1".into(),
        name: "t".into(),
        fps: 25.0,
        frames: vec![vec![None; 68], vec![None; 68]],
    };
    let good = write_fap(&ok);
    let err = |t: &str| parse_fap(Path::new("bad.fap"), t).unwrap_err().to_string();
    let e = err("2.1 t 25\n");
    assert!(e.contains("bad.fap:1") && e.contains("header"), "{e}");
    let e = err(&good.replacen("2.1 t 25 2", "2.1 t 25 3", 1));
    assert!(
        e.contains("promises 3 frames") && e.contains("truncated"),
        "{e}"
    );
    let mut lines: Vec<&str> = good.lines().collect();
    lines.truncate(4);
    let e = err(&lines.join("\n"));
    assert!(e.contains("bad.fap:4") && e.contains("truncated"), "{e}");
    let e = err(&good.replacen("0 0 0 0", "0 0 0", 1));
    assert!(e.contains("bad.fap:2") && e.contains("68"), "{e}");
    let masked = good.replacen("\n0 0 0", "\n0 0 1", 1);
    let e = err(&masked);
    assert!(e.contains("bad.fap:3") && e.contains("1 values"), "{e}");
    let e = err("2.1 t zero 2\n");
    assert!(e.contains("frame rate `zero`"), "{e}");
}

#[test]
fn the_face_scenes_load_and_play() {
    for scene in ["assets/scenes/face.ron", "assets/scenes/complete.ron"] {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join(scene);
        let mut s = load_scene(&FsSource, &p).unwrap();
        assert!(s.world.face.is_some(), "{scene}");
        for _ in 0..90 {
            let st = s.world.step();
            assert_eq!(st.nonfinite, 0);
        }
        let f = s.world.face.as_ref().unwrap();
        assert_eq!(f.sim.frame, 90);
        assert!(f.sim.max_penetration() < 1e-4);
    }
}

#[test]
fn speech_tracks_blink_and_start_neutral() {
    let f = face();
    let m = &f.model;
    let t = speech_track(
        "Hello there, how are you today?",
        &m.neutral(),
        m.jaw_pivot,
        m.jaw_axis,
        60.0,
    );
    assert_eq!(t.points.len(), 27);
    for (k, id) in t.points.iter().enumerate() {
        assert!(
            t.frames[0][k].distance(m.point(*id).unwrap()) < 1e-6,
            "{id}"
        );
    }
    let lid = FpId::new(3, 1);
    let open = m.point(lid).unwrap().y - m.point(FpId::new(3, 3)).unwrap().y;
    let closed =
        (0..t.len()).any(|k| m.point(lid).unwrap().y - t.position(k, lid).unwrap().y > 0.8 * open);
    assert!(closed, "the eyes blink");
}

#[test]
fn the_frame_cache_restores_the_face_exactly() {
    use drape::sim::{seek, FrameCache};
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/scenes/face.ron");
    let snapshot = |w: &drape::sim::World| {
        let f = w.face.as_ref().unwrap();
        (
            f.sim.frame,
            f.sim.jaw_angle,
            f.sim.pos.clone(),
            f.sim.vel.clone(),
        )
    };
    let mut straight = load_scene(&FsSource, &p).unwrap().world;
    let mut states = vec![snapshot(&straight)];
    for _ in 0..40 {
        straight.step();
        states.push(snapshot(&straight));
    }
    let mut w = load_scene(&FsSource, &p).unwrap().world;
    let mut cache = FrameCache::new(&w, 1 << 30);
    seek(&mut w, &mut cache, 30);
    assert_eq!(snapshot(&w), states[30]);
    seek(&mut w, &mut cache, 10);
    assert_eq!(snapshot(&w), states[10]);
    seek(&mut w, &mut cache, 40);
    assert_eq!(snapshot(&w), states[40]);
}

#[test]
fn a_face_scene_naming_a_missing_group_or_joint_is_an_error() {
    let assets = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    // The scene with its paths made absolute, so the broken copies can live in a temp folder.
    let text = std::fs::read_to_string(assets.join("scenes/face.ron"))
        .unwrap()
        .replace("\"../", &format!("\"{}/", assets.display()));
    let tmp = std::env::temp_dir().join(format!("drape_bad_face_{}.ron", std::process::id()));
    let try_load = |t: &str| {
        std::fs::write(&tmp, t).unwrap();
        load_scene(&FsSource, &tmp)
            .map(|_| ())
            .unwrap_err()
            .to_string()
    };
    let e = try_load(&text.replace("(\"skin\", \"head\")", "(\"skin\", \"hat\")"));
    assert!(e.contains("group `hat`") && e.contains("head"), "{e}");
    let e = try_load(&text.replace("joint: \"head\"", "joint: \"noggin\""));
    assert!(
        e.contains("unknown joint `noggin`") && e.contains(":"),
        "{e}"
    );
    let e = try_load(&text.replace("face/hello.track.csv", "face/missing.csv"));
    assert!(
        e.contains("missing.csv") && e.contains("cannot read"),
        "{e}"
    );
    let _ = std::fs::remove_file(&tmp);
}

/// The face is guarded like every mesh: stiffness far past what its one substep can take
/// blows particles up, and they are reset and counted every frame instead of staying NaN
/// for good; an injected NaN is repaired the same way.
#[test]
fn blown_up_face_particles_are_repaired_and_counted() {
    let f = face();
    let track = sample_track();
    let mut params = f.params.clone();
    params.stiffness *= 100.0;
    // The strain limit would hold the mask together; without it the springs blow up.
    params.max_stretch = None;
    let mut sim = FaceSim::new(&f.model, params, track.clone());
    let mut repaired = 0u32;
    for _ in 0..120 {
        sim.step();
        repaired += sim.repair_nonfinite();
        assert!(sim.pos.iter().chain(&sim.vel).all(|p| p.is_finite()));
    }
    assert!(
        repaired > 0,
        "stiffness ×100 should blow up and be repaired"
    );
    // With the strain limit the same stiffness holds together: nothing to repair.
    let mut params = f.params.clone();
    params.stiffness *= 100.0;
    let mut sim = FaceSim::new(&f.model, params, track.clone());
    let mut held = 0u32;
    for _ in 0..120 {
        sim.step();
        held += sim.repair_nonfinite();
    }
    assert_eq!(
        held, 0,
        "the strain limit should hold the mask at stiffness ×100"
    );
    let mut sim = FaceSim::new(&f.model, f.params.clone(), track);
    sim.step();
    assert_eq!(sim.repair_nonfinite(), 0);
    let v = sim.pos.len() / 2;
    sim.pos[v] = glam::Vec3A::splat(f32::NAN);
    assert_eq!(sim.repair_nonfinite(), 1);
    assert!(sim.pos[v].distance(sim.rest[v]) < 0.05, "{}", sim.pos[v]);
    sim.step();
    assert_eq!(sim.repair_nonfinite(), 0);
}

/// The face's springs damp the whole relative velocity of their ends, as the body's do, and
/// stay inside the explicit-Euler bound at the shipped parameters (a muscle end carries
/// dozens of springs, so their damping must scale with their stiffness): speaking and then
/// holding still, no edge stretches wildly and the motion dies away, with either integrator.
#[test]
fn the_face_speaks_calmly_with_either_integrator() {
    let f = face();
    let track = sample_track();
    for integrator in [
        drape::sim::Integrator::ExplicitEuler,
        drape::sim::Integrator::SemiImplicitEuler,
    ] {
        let mut params = f.params.clone();
        params.integrator = integrator;
        let mut sim = FaceSim::new(&f.model, params, track.clone());
        let (mut max_ke, mut max_stretch, mut ke) = (0.0f32, 0.0f32, 0.0f32);
        for _ in 0..track.len() + 240 {
            sim.step();
            assert_eq!(sim.repair_nonfinite(), 0, "{integrator:?}");
            ke = sim
                .vel
                .iter()
                .zip(&sim.inv_mass)
                .filter(|(_, &w)| w > 0.0)
                .map(|(v, &w)| 0.5 / w * v.length_squared())
                .sum();
            max_ke = max_ke.max(ke);
            for (s, &[a, b]) in sim.springs.iter().enumerate().take(sim.edge_springs) {
                let len = sim.pos[a as usize].distance(sim.pos[b as usize]);
                max_stretch = max_stretch.max(len / sim.spring_rest[s]);
            }
        }
        assert!(max_ke < 1e-2, "{integrator:?}: kinetic energy {max_ke} J");
        assert!(max_stretch < 2.0, "{integrator:?}: stretch {max_stretch}");
        assert!(
            ke < 1e-6,
            "{integrator:?}: still moving after the track: {ke} J"
        );
    }
}

#[test]
fn the_mask_stretches_little_through_the_sample_track() {
    // At a strain limit of 1.25 the sample track's wide vowels left 1% of the mask's edges
    // 15% or more stretched over the track (the lower face elongating as the jaw opens,
    // taken up by the edges beside the tracked points); the limit at 1.08 shares it out.
    let f = face();
    let mut sim = FaceSim::new(&f.model, f.params.clone(), sample_track());
    // As `drape soak` counts them: an edge between two tracked points (a lid closing in a
    // blink) stretches as the track does.
    let pinned = |v: u32| sim.inv_mass[v as usize] == 0.0;
    let edges: Vec<usize> = (0..sim.edge_springs)
        .filter(|&k| !(pinned(sim.springs[k][0]) && pinned(sim.springs[k][1])))
        .collect();
    let mut ratios = Vec::new();
    for _ in 1..sim.track.len() {
        sim.step();
        for &k in &edges {
            let [a, b] = sim.springs[k];
            ratios.push(sim.pos[a as usize].distance(sim.pos[b as usize]) / sim.spring_rest[k]);
        }
    }
    ratios.sort_by(|a, b| b.total_cmp(a));
    let (max, p99) = (ratios[0], ratios[ratios.len() / 100]);
    assert!(max <= 1.35, "max stretch {max}");
    assert!(p99 <= 1.10, "99th percentile {p99}");
}

#[test]
fn head_faps_turn_the_head_on_its_joint() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("drape-headfap-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // 60 frames at 60 Hz: still, then from frame 10 the head turned 0.3 rad to the face's
    // left and nodded 0.1 rad down (FAPs 49 and 48); the eyes not given.
    let mut frames = vec![vec![None; 68]; 60];
    for f in frames.iter_mut().skip(10) {
        f[48] = Some(30_000);
        f[47] = Some(10_000);
    }
    let fap = FapFile {
        version: "2.1".into(),
        name: "turn".into(),
        fps: 60.0,
        frames,
    };
    std::fs::write(dir.join("turn.fap"), write_fap(&fap)).unwrap();
    let scenes = root.join("assets/scenes");
    let text = std::fs::read_to_string(scenes.join("face.ron"))
        .unwrap()
        .replace("\"../", &format!("\"{}/../", scenes.display()));
    let with = text.replacen(
        &format!(
            "track: Some(\"{}/../face/hello.track.csv\")",
            scenes.display()
        ),
        &format!("fap: Some(\"{}\")", dir.join("turn.fap").display()),
        1,
    );
    assert_ne!(with, text);
    std::fs::write(dir.join("with.ron"), &with).unwrap();
    let mut a = load_scene(&FsSource, &dir.join("with.ron")).unwrap();
    let mut b = load_scene(&FsSource, &scenes.join("face.ron")).unwrap();
    let head = a.world.body.skeleton.find("head").unwrap() as usize;
    for _ in 0..30 {
        a.world.step();
        b.world.step();
    }
    let ra = Quat::from_affine3(&a.world.joint_world()[head].into());
    let rb = Quat::from_affine3(&b.world.joint_world()[head].into());
    let turn = rb.inverse() * ra;
    let want = fdp::head_turn(&fap.frames[30]);
    for v in [Vec3::X, Vec3::Y, Vec3::Z] {
        assert!(
            (turn * v - want * v).length() < 1e-4,
            "{turn:?} vs {want:?}"
        );
    }
    // Turned to its left: the face's forward axis swings towards +x and down.
    let fwd = want * Vec3::Z;
    assert!(fwd.x > 0.28 && fwd.y < -0.09, "{fwd}");
    // The neck below it is not turned.
    let neck = a.world.body.skeleton.find("neck").unwrap() as usize;
    let na = Quat::from_affine3(&a.world.joint_world()[neck].into());
    let nb = Quat::from_affine3(&b.world.joint_world()[neck].into());
    assert!((na * Vec3::Z - nb * Vec3::Z).length() < 1e-5);
    std::fs::remove_dir_all(&dir).unwrap();
}
