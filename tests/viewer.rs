#![allow(clippy::unwrap_used)]
//! The viewer's pieces that are not pixels: camera maths, the frame cache, painting, the
//! atomic save with its `.bak`, and reload after a bad edit.

use std::path::{Path, PathBuf};

use drape::render::{Camera, Projection};
use drape::scene;
use drape::sim::{seek, Behaviour, FrameCache, World};
use drape::view::{
    backup_path, pick, project_point, view_ray, write_atomic, Brush, Document, OrbitCamera,
    Playback, Reload, Stroke, ViewPreset,
};
use glam::{Vec3, Vec3A};

fn cam() -> OrbitCamera {
    OrbitCamera::from_camera(&Camera {
        eye: Vec3::new(0.0, 1.0, 4.0),
        target: Vec3::new(0.0, 1.0, 0.0),
        up: Vec3::Y,
        fov_y_deg: 40.0,
        near: 0.05,
        far: 100.0,
        projection: Projection::Perspective,
    })
}

#[test]
fn orbit_camera_round_trips_and_keeps_distance() {
    let c = cam();
    let r = c.camera(Vec3::ZERO);
    assert!((r.eye - Vec3::new(0.0, 1.0, 4.0)).length() < 1e-5);
    let mut o = c;
    o.orbit(120.0, -40.0);
    let e = o.camera(Vec3::ZERO);
    assert!(((e.eye - e.target).length() - 4.0).abs() < 1e-4);
    assert!(e.eye.y < 1.0, "dragging up lowers the eye");
    // Orbiting can never cross the pole.
    o.orbit(0.0, 1e6);
    assert!(o.pitch < std::f32::consts::FRAC_PI_2);
    assert!(o.camera(Vec3::ZERO).view_proj(1.5).is_finite());
}

#[test]
fn pan_keeps_the_pivot_under_the_cursor() {
    let mut o = cam();
    let before = o.camera(Vec3::ZERO);
    let (x0, y0) = project_point(&before, o.pivot, 800.0, 600.0).unwrap();
    assert!((x0 - 400.0).abs() < 0.01 && (y0 - 300.0).abs() < 0.01);
    let old_pivot = o.pivot;
    o.pan(100.0, 50.0, 600.0);
    // The old pivot follows the mouse: 100 px right and 50 px down.
    let after = o.camera(Vec3::ZERO);
    let (x1, y1) = project_point(&after, old_pivot, 800.0, 600.0).unwrap();
    assert!((x1 - 500.0).abs() < 0.5, "x {x1}");
    assert!((y1 - 350.0).abs() < 0.5, "y {y1}");
    // The same in orthographic projection.
    o.orthographic = true;
    let before = o.camera(Vec3::ZERO);
    let p = o.pivot;
    o.pan(-80.0, 20.0, 600.0);
    let (x, y) = project_point(&o.camera(Vec3::ZERO), p, 800.0, 600.0).unwrap();
    let (xb, yb) = project_point(&before, p, 800.0, 600.0).unwrap();
    assert!((x - xb + 80.0).abs() < 0.5 && (y - yb - 20.0).abs() < 0.5);
}

#[test]
fn zoom_presets_and_orthographic() {
    let mut o = cam();
    o.zoom(1.0);
    assert!((o.distance - 3.6).abs() < 1e-4);
    o.zoom(-1.0);
    assert!((o.distance - 4.0).abs() < 1e-4);
    o.preset(ViewPreset::Front);
    let c = o.camera(Vec3::ZERO);
    assert!((c.eye - c.target).normalize().dot(Vec3::Z) > 0.9999);
    o.preset(ViewPreset::Right);
    let c = o.camera(Vec3::ZERO);
    assert!((c.eye - c.target).normalize().dot(Vec3::X) > 0.9999);
    o.preset(ViewPreset::Top);
    let c = o.camera(Vec3::ZERO);
    assert!((c.eye - c.target).normalize().dot(Vec3::Y) > 0.9999);
    assert!(c.view_proj(1.0).is_finite());
    // Orthographic keeps the framing at the pivot: a point one half-height above the pivot
    // lands on the top edge in both projections.
    o.preset(ViewPreset::Front);
    for ortho in [false, true] {
        o.orthographic = ortho;
        let c = o.camera(Vec3::ZERO);
        let top = o.pivot + Vec3::Y * o.half_height();
        let (_, y) = project_point(&c, top, 640.0, 480.0).unwrap();
        assert!(y.abs() < 0.5, "ortho {ortho}: y {y}");
    }
    // Orthographic rays are parallel; perspective ones are not.
    let c = o.camera(Vec3::ZERO);
    let (_, d1) = view_ray(&c, 10.0, 10.0, 640.0, 480.0).unwrap();
    let (_, d2) = view_ray(&c, 600.0, 400.0, 640.0, 480.0).unwrap();
    assert!(d1.dot(d2) > 0.99999);
    o.orthographic = false;
    let c = o.camera(Vec3::ZERO);
    let (_, d1) = view_ray(&c, 10.0, 10.0, 640.0, 480.0).unwrap();
    let (_, d2) = view_ray(&c, 600.0, 400.0, 640.0, 480.0).unwrap();
    assert!(d1.dot(d2) < 0.999);
}

#[test]
fn frame_fits_the_box() {
    let mut o = cam();
    let (lo, hi) = (Vec3::new(-0.3, 0.0, -0.2), Vec3::new(0.3, 1.8, 0.2));
    o.frame(lo, hi, 16.0 / 9.0);
    assert!((o.pivot - Vec3::new(0.0, 0.9, 0.0)).length() < 1e-5);
    let c = o.camera(Vec3::ZERO);
    for x in [lo.x, hi.x] {
        for y in [lo.y, hi.y] {
            for z in [lo.z, hi.z] {
                let (px, py) = project_point(&c, Vec3::new(x, y, z), 1600.0, 900.0).unwrap();
                assert!((0.0..=1600.0).contains(&px) && (0.0..=900.0).contains(&py));
            }
        }
    }
    // ... and not absurdly small: the box spans a good part of the view height.
    let (_, top) = project_point(&c, Vec3::new(0.0, hi.y, 0.0), 1600.0, 900.0).unwrap();
    let (_, bottom) = project_point(&c, Vec3::new(0.0, lo.y, 0.0), 1600.0, 900.0).unwrap();
    assert!(bottom - top > 600.0, "{}", bottom - top);
}

#[test]
fn view_ray_goes_through_the_pixel() {
    let o = cam();
    let c = o.camera(Vec3::ZERO);
    let p = Vec3::new(0.2, 1.3, 0.1);
    let (x, y) = project_point(&c, p, 640.0, 480.0).unwrap();
    let (origin, dir) = view_ray(&c, x, y, 640.0, 480.0).unwrap();
    let to_p = p - origin;
    let off_ray = (to_p - dir * to_p.dot(dir)).length();
    assert!(off_ray < 1e-4, "{off_ray}");
}

fn world() -> World {
    scene::load_builtin().unwrap().world
}

fn snapshot(w: &World) -> Vec<Vec3A> {
    w.meshes
        .iter()
        .flat_map(|m| m.pos.iter().chain(&m.vel).copied())
        .collect()
}

#[test]
fn cache_restores_frames_bit_identically_and_resumes() {
    let mut straight = world();
    let mut states = vec![snapshot(&straight)];
    for _ in 0..40 {
        straight.step();
        states.push(snapshot(&straight));
    }

    let mut w = world();
    let mut cache = FrameCache::new(&w, 1 << 30);
    assert_eq!(seek(&mut w, &mut cache, 25), 25);
    assert_eq!(cache.len(), 26);
    assert_eq!(snapshot(&w), states[25]);
    // Backwards is a restore, no simulation.
    assert_eq!(seek(&mut w, &mut cache, 3), 0);
    assert_eq!(w.frame, 3);
    assert_eq!(snapshot(&w), states[3]);
    // Forwards past the cache simulates only the missing frames, from the end of the cache,
    // and matches a straight run exactly.
    assert_eq!(seek(&mut w, &mut cache, 40), 15);
    assert_eq!(snapshot(&w), states[40]);
    assert_eq!(cache.len(), 41);
    assert!(cache.bytes() > 0);
}

#[test]
fn changing_a_parameter_invalidates_from_the_current_frame_on() {
    let mut w = world();
    let mut cache = FrameCache::new(&w, 1 << 30);
    seek(&mut w, &mut cache, 30);
    seek(&mut w, &mut cache, 10);
    let at10 = snapshot(&w);
    // A parameter change at frame 10: frames 0..=10 stay, later ones go.
    w.forces.gravity *= 3.0;
    cache.invalidate_after(10);
    assert_eq!(cache.len(), 11);
    assert!(cache.contains(10) && !cache.contains(11));
    assert_eq!(seek(&mut w, &mut cache, 20), 10);
    let new20 = snapshot(&w);
    // The new history differs from the old one after frame 10, and scrubbing back to 10
    // still shows the original frame.
    let mut old = world();
    for _ in 0..20 {
        old.step();
    }
    assert_ne!(new20, snapshot(&old));
    seek(&mut w, &mut cache, 10);
    assert_eq!(snapshot(&w), at10);
}

#[test]
fn cache_respects_its_memory_limit() {
    let mut w = world();
    let per_frame = w.particle_count() * 24;
    let mut cache = FrameCache::new(&w, per_frame * 5);
    assert_eq!(cache.capacity(), 5);
    seek(&mut w, &mut cache, 12);
    assert_eq!(cache.len(), 5);
    assert_eq!(w.frame, 12);
    // Past the cache, seeking forward continues from the world itself.
    assert_eq!(seek(&mut w, &mut cache, 14), 2);
    // And backwards beyond what is cached re-simulates from the last cached frame.
    assert_eq!(seek(&mut w, &mut cache, 8), 4);
    assert_eq!(w.frame, 8);
}

#[test]
fn playback_loops_steps_and_stops() {
    let mut p = Playback::new(10);
    p.advance(5.0 / 60.0 + 1e-6, 1.0 / 60.0);
    assert_eq!(p.frame, 5);
    p.speed = 0.5;
    p.advance(4.0 / 60.0 + 1e-6, 1.0 / 60.0);
    assert_eq!(p.frame, 7);
    p.speed = 1.0;
    p.step(5);
    assert_eq!(p.frame, 1, "wraps within 0..=10");
    p.step(-3);
    assert_eq!(p.frame, 9);
    p.looping = false;
    p.step(5);
    assert_eq!(p.frame, 10);
    assert!(!p.playing);
    p.playing = true;
    // A long stall advances a bounded number of frames.
    p.looping = true;
    p.set_frame(0);
    p.advance(10.0, 1.0 / 60.0);
    assert_eq!(p.frame, drape::view::playback::MAX_FRAMES_PER_ADVANCE);
    p.set_range(3, 6);
    assert_eq!(p.frame, 6);
}

fn grid(n: usize) -> Vec<Vec3A> {
    (0..n * n)
        .map(|i| Vec3A::new((i % n) as f32 * 0.01, (i / n) as f32 * 0.01, 0.0))
        .collect()
}

#[test]
fn a_hard_brush_paints_exactly_its_disc() {
    let pos = grid(21);
    let mut map = vec![Behaviour::Sticky; pos.len()];
    let brush = Brush {
        radius: 0.035,
        falloff: 0.0,
        strength: 1.0,
        behaviour: Behaviour::Free,
    };
    let centre = Vec3::new(0.1, 0.1, 0.0);
    let mut stroke = Stroke::new(pos.len());
    let changed = stroke.dab(&brush, centre, &pos, &mut map);
    let expected: Vec<usize> = (0..pos.len())
        .filter(|&i| Vec3::from(pos[i]).distance(centre) < 0.035)
        .collect();
    assert_eq!(changed, expected.len());
    for (i, b) in map.iter().enumerate() {
        assert_eq!(*b == Behaviour::Free, expected.contains(&i), "vertex {i}");
    }
    // A second dab on the same spot changes nothing more.
    assert_eq!(stroke.dab(&brush, centre, &pos, &mut map), 0);
}

#[test]
fn a_soft_brush_paints_its_core_then_spreads() {
    let pos = grid(21);
    let mut map = vec![Behaviour::Sticky; pos.len()];
    let brush = Brush {
        radius: 0.05,
        falloff: 0.6,
        strength: 1.0,
        behaviour: Behaviour::Geometric,
    };
    let centre = Vec3::new(0.1, 0.1, 0.0);
    let mut stroke = Stroke::new(pos.len());
    let first = stroke.dab(&brush, centre, &pos, &mut map);
    let core = (0..pos.len())
        .filter(|&i| Vec3::from(pos[i]).distance(centre) <= 0.05 * 0.4 + 1e-6)
        .count();
    assert_eq!(first, core);
    let mut total = first;
    for _ in 0..10 {
        total += stroke.dab(&brush, centre, &pos, &mut map);
    }
    assert!(total > first, "held strokes spread towards the rim");
    // Nothing outside the radius is ever touched.
    for (i, b) in map.iter().enumerate() {
        if Vec3::from(pos[i]).distance(centre) >= 0.05 {
            assert_eq!(*b, Behaviour::Sticky);
        }
    }
    // A half-strength brush needs two dabs for the core.
    let mut map2 = vec![Behaviour::Sticky; pos.len()];
    let half = Brush {
        strength: 0.5,
        ..brush
    };
    let mut s2 = Stroke::new(pos.len());
    assert_eq!(s2.dab(&half, centre, &pos, &mut map2), 0);
    assert_eq!(s2.dab(&half, centre, &pos, &mut map2), core);
}

#[test]
fn pick_finds_the_nearest_triangle() {
    let pos = vec![
        Vec3A::new(-1.0, -1.0, 0.0),
        Vec3A::new(1.0, -1.0, 0.0),
        Vec3A::new(0.0, 1.0, 0.0),
        Vec3A::new(-1.0, -1.0, -1.0),
        Vec3A::new(1.0, -1.0, -1.0),
        Vec3A::new(0.0, 1.0, -1.0),
    ];
    let tris = [[3, 4, 5], [0, 1, 2]];
    let (t, p) = pick(&pos, &tris, Vec3::new(0.0, 0.0, 5.0), Vec3::NEG_Z).unwrap();
    assert!((t - 5.0).abs() < 1e-5 && p.z.abs() < 1e-5);
    assert!(pick(&pos, &tris, Vec3::new(3.0, 0.0, 5.0), Vec3::NEG_Z).is_none());
}

#[test]
fn painting_a_garment_changes_its_simulation() {
    let mut w = world();
    let k = w.meshes.iter().position(|m| m.name == "blouse").unwrap();
    let m = &w.meshes[k];
    let mut map = m.requested.clone();
    let sticky_before = m.behaviour_counts()[0];
    let centre = Vec3::from(m.pos[m.len() / 2]);
    let brush = Brush {
        radius: 0.1,
        falloff: 0.0,
        strength: 1.0,
        behaviour: Behaviour::Sticky,
    };
    let changed = Stroke::new(m.len()).dab(&brush, centre, &m.pos, &mut map);
    assert!(changed > 0);
    let params = m.params.clone();
    w.meshes[k].reconfigure(params, &map);
    let m = &w.meshes[k];
    assert!(m.behaviour_counts()[0] > sticky_before);
    for i in 0..m.len() {
        assert_eq!(m.inv_mass[i] == 0.0, m.behaviour[i] == Behaviour::Geometric);
    }
    // The force pass's loops follow the paint: each particle is in the list of its
    // behaviour, and only there.
    let listed = |list: &[u32], i: usize| list.binary_search(&(i as u32)).is_ok();
    for i in 0..m.len() {
        assert_eq!(
            listed(&m.sticky, i),
            m.behaviour[i] == Behaviour::Sticky,
            "{i}"
        );
        assert_eq!(listed(&m.free, i), m.behaviour[i] == Behaviour::Free, "{i}");
    }
    assert_eq!(m.sticky.len(), m.behaviour_counts()[0]);
    // And the strain limit's rows carry the springs they name.
    for (&k, &(ends, rest)) in m.particle_springs.iter().zip(&m.particle_spring_ends) {
        assert_eq!(
            (ends, rest),
            (m.springs[k as usize], m.spring_rest[k as usize])
        );
    }
    assert_eq!(m.particle_spring_ends.len(), m.particle_springs.len());
    // The skin's parts overlap at the joints, their hidden sides inside the body. Painted
    // free there, buried particles still never collide and are held at their depth as
    // sticky ones; masses follow behaviour.
    let k = w.meshes.iter().position(|m| m.name == "skin").unwrap();
    let m = &w.meshes[k];
    let buried = (0..m.len()).find(|&i| m.is_buried[i]).unwrap();
    let mut map = m.requested.clone();
    let free = Brush {
        behaviour: Behaviour::Free,
        ..brush
    };
    let changed = Stroke::new(m.len()).dab(&free, Vec3::from(m.pos[buried]), &m.pos, &mut map);
    assert!(changed > 0);
    let params = m.params.clone();
    w.meshes[k].reconfigure(params, &map);
    let m = &w.meshes[k];
    assert!(m.behaviour_counts()[1] > 0);
    for i in 0..m.len() {
        assert_eq!(m.inv_mass[i] == 0.0, m.behaviour[i] == Behaviour::Geometric);
        if m.is_buried[i] {
            assert!(!m.collide.contains(&(i as u32)));
            if m.requested[i] == Behaviour::Free {
                assert_eq!(m.behaviour[i], Behaviour::Sticky);
            }
        }
    }
    assert!(
        (0..m.len()).any(|i| m.is_buried[i] && m.requested[i] == Behaviour::Free),
        "the stroke should have painted a buried particle free"
    );
    w.refresh_substeps();
    for _ in 0..30 {
        assert_eq!(w.step().nonfinite, 0);
    }
}

/// A scratch copy of the shipped default scene and its assets.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("drape-viewer-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    for (rel, text) in scene::builtin().files {
        let p = dir.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }
    dir.join(scene::BUILTIN_SCENE)
}

#[test]
fn atomic_write_keeps_a_backup() {
    let dir = std::env::temp_dir().join(format!("drape-atomic-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("scene.ron");
    write_atomic(&p, b"first").unwrap();
    assert!(
        !backup_path(&p).exists(),
        "nothing to back up the first time"
    );
    write_atomic(&p, b"second").unwrap();
    assert_eq!(std::fs::read_to_string(&p).unwrap(), "second");
    assert_eq!(backup_path(&p), dir.join("scene.ron.bak"));
    assert_eq!(std::fs::read_to_string(backup_path(&p)).unwrap(), "first");
    // No temporary files left behind.
    let names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 2, "{names:?}");
    // A write into a folder that does not exist fails and creates nothing.
    assert!(write_atomic(&dir.join("missing/scene.ron"), b"x").is_err());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn save_writes_live_parameters_and_paint_and_reloads_identically() {
    let path = scratch("save");
    let original = std::fs::read_to_string(&path).unwrap();
    let mut doc = Document::open(&path).unwrap();
    let k = doc
        .scene
        .world
        .meshes
        .iter()
        .position(|m| m.name == "pants")
        .unwrap();
    let mut params = doc.scene.world.meshes[k].params.clone();
    params.stiffness *= 0.5;
    let mut map = doc.scene.world.meshes[k].requested.clone();
    map[..40].fill(Behaviour::Free);
    doc.scene.world.meshes[k].reconfigure(params.clone(), &map);
    doc.scene.world.forces.wind.speed = 3.5;
    assert!(doc.painted(k));
    let saved = doc.save().unwrap();
    assert_eq!(saved, path);
    assert_eq!(
        std::fs::read_to_string(backup_path(&path)).unwrap(),
        original
    );
    assert!(
        !doc.changed_on_disk(),
        "our own save does not trigger a reload"
    );
    let again = Document::open(&path).unwrap();
    let m = &again.scene.world.meshes[k];
    assert_eq!(m.params, params);
    assert_eq!(m.requested, map);
    assert_eq!(again.scene.world.forces.wind.speed, 3.5);
    std::fs::remove_dir_all(path.ancestors().nth(3).unwrap()).unwrap();
}

fn touch_write(path: &Path, text: &str) {
    // Make sure the modification stamp moves even on coarse-grained file systems.
    let before = std::fs::metadata(path).and_then(|m| m.modified()).ok();
    loop {
        std::fs::write(path, text).unwrap();
        let after = std::fs::metadata(path).and_then(|m| m.modified()).ok();
        if after != before || text.len() as u64 != std::fs::metadata(path).unwrap().len() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

#[test]
fn reload_after_a_bad_edit_keeps_the_last_good_scene() {
    let path = scratch("reload");
    let good = std::fs::read_to_string(&path).unwrap();
    let mut doc = Document::open(&path).unwrap();
    assert_eq!(doc.poll(), Reload::Unchanged);
    let meshes = doc.scene.world.meshes.len();

    // A broken edit: the error names the file and line, the old scene stays.
    let broken = good.replacen("name:", "name ", 1);
    touch_write(&path, &broken);
    assert_eq!(doc.poll(), Reload::Failed);
    let e = doc.error.clone().unwrap();
    assert_eq!(e.path, path);
    assert!(e.line.is_some(), "{e}");
    assert_eq!(doc.scene.world.meshes.len(), meshes);
    // Not retried until the file changes again.
    assert_eq!(doc.poll(), Reload::Unchanged);

    // Fixing it (here: a different wind) reloads and clears the error.
    let fixed = good.replacen(
        "speed: 0.0,\n            gust_amplitude",
        "speed: 2.25,\n            gust_amplitude",
        1,
    );
    assert_ne!(fixed, good, "the scene has a forces block to edit");
    touch_write(&path, &fixed);
    assert_eq!(doc.poll(), Reload::Reloaded, "{:?}", doc.error);
    assert!(doc.error.is_none());
    assert_eq!(doc.scene.world.forces.wind.speed, 2.25);

    // An asset the scene names changes: that reloads too; a broken asset fails with its
    // own file named.
    let skel = path
        .parent()
        .unwrap()
        .join("../characters/default/skeleton.ron");
    let skel = scene::source::normalize(&skel);
    let text = std::fs::read_to_string(&skel).unwrap();
    touch_write(&skel, &text.replacen("joints:", "joints: oops", 1));
    assert_eq!(doc.poll(), Reload::Failed);
    assert_eq!(doc.error.as_ref().unwrap().path, skel);
    assert_eq!(doc.scene.world.forces.wind.speed, 2.25);
    std::fs::remove_dir_all(path.ancestors().nth(3).unwrap()).unwrap();
}

#[test]
fn the_builtin_scene_cannot_be_saved_but_exports() {
    let mut doc = Document::builtin().unwrap();
    assert!(doc.save().is_err());
    let dir = std::env::temp_dir().join(format!("drape-export-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    doc.scene.world.forces.wind.speed = 1.25;
    let p = doc.export_builtin(&dir).unwrap();
    assert!(!doc.builtin);
    let again = Document::open(&p).unwrap();
    assert_eq!(again.scene.world.forces.wind.speed, 1.25);
    assert!(!doc.changed_on_disk());
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_bvh_dropped_on_the_viewer_plays_on_the_current_character() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut v = drape::ui::state::Viewer::new(drape::view::Document::builtin().unwrap());
    let meshes = v.doc.scene.world.meshes.len();
    let walk_frames = v.doc.scene.world.clip.frames();
    let bvh = root.join("tests/fixtures/realdata/test_mocapbank.bvh");
    v.open(&bvh);
    assert!(v.open_error.is_none(), "{:?}", v.open_error);
    let m = v.doc.scene.motion.as_ref().unwrap();
    assert_eq!(m.mapped.len(), 17);
    assert_eq!(m.source_frames, 455);
    // Same character and garments, the dropped clip at 60 Hz.
    assert_eq!(v.doc.scene.world.meshes.len(), meshes);
    assert_eq!(v.doc.scene.world.clip.fps, 60.0);
    assert_ne!(v.doc.scene.world.clip.frames(), walk_frames);
    assert_eq!(v.doc.motion.as_deref(), Some(bvh.as_path()));
    // The timeline covers the whole clip (15 s of capture at 60 Hz).
    assert!(v.playback.end >= 900, "{}", v.playback.end);
    v.goto(30);
    assert_eq!(v.doc.scene.world.frame, 30);
    // A broken file: the error is shown, the clip keeps playing.
    let bad = std::env::temp_dir().join(format!("drape-bad-{}.bvh", std::process::id()));
    std::fs::write(&bad, "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0\n").unwrap();
    v.open(&bad);
    let e = v.open_error.clone().unwrap();
    assert!(e.contains(":4:"), "{e}");
    assert_eq!(v.doc.scene.motion.as_ref().unwrap().source_frames, 455);
    std::fs::remove_file(&bad).unwrap();
}

#[test]
fn the_viewers_export_writes_the_playback_range() {
    let mut v = drape::ui::state::Viewer::new(drape::view::Document::builtin().unwrap());
    let dir = std::env::temp_dir().join(format!("drape-viewer-export-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    v.anim_dir = dir.display().to_string();
    v.playback.start = 2;
    v.playback.end = 6;
    v.goto(4);
    v.export_animation();
    let status = v.status.as_ref().unwrap();
    assert!(!status.error, "{}", status.text);
    assert!(
        status
            .text
            .starts_with("exported frames 2..=6 (6 files) to"),
        "{}",
        status.text
    );
    assert_eq!(v.doc.scene.world.frame, 4, "back on the frame shown");
    let b = std::fs::read(dir.join("skin.pc2")).unwrap();
    let i32_at = |o: usize| i32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let f32_at = |o: usize| f32::from_le_bytes(b[o..o + 4].try_into().unwrap());
    let points = i32_at(16) as usize;
    assert_eq!((f32_at(20), i32_at(28)), (2.0, 5));
    // Sample 3 is frame 5, as a fresh simulation has it.
    let mut s = drape::scene::load_builtin().unwrap();
    for _ in 0..5 {
        s.world.step();
    }
    let skin = &s.world.meshes[0];
    assert_eq!(points, skin.len());
    let o = 32 + 3 * points * 12;
    let shift = s.world.origin.as_vec3();
    for (i, p) in skin.pos.iter().enumerate().step_by(97) {
        let got = glam::Vec3::new(
            f32_at(o + i * 12),
            f32_at(o + i * 12 + 4),
            f32_at(o + i * 12 + 8),
        );
        assert!(
            got.distance(glam::Vec3::from(*p) + shift) < 1e-5,
            "vertex {i}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_viewer_fits_a_body_and_opens_its_scene() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("drape-viewer-fit-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let body = dir.join("me.obj");
    std::fs::copy(root.join("tests/fixtures/realdata/mh_body_1229.obj"), &body).unwrap();
    let mut v = drape::ui::state::Viewer::new(drape::view::Document::builtin().unwrap());
    v.fit_body(&body);
    assert!(v.open_error.is_none(), "{:?}", v.open_error);
    let status = v.status.as_ref().unwrap();
    assert!(
        status.text.starts_with("fitted 115 ellipsoids to"),
        "{}",
        status.text
    );
    assert_eq!(v.doc.path(), dir.join("me-fit/scene.ron").as_path());
    assert_eq!(v.doc.scene.world.meshes.len(), 1);
    assert_eq!(v.doc.scene.world.meshes[0].len(), 1229);
    v.goto(30);
    assert!(v.doc.scene.world.meshes[0]
        .pos
        .iter()
        .all(|p| p.is_finite()));
    // Again: the fit there is kept, and the error says so.
    v.fit_body(&body);
    let e = v.open_error.clone().unwrap();
    assert!(
        e.contains("already exist: expected an empty output folder"),
        "{e}"
    );
    // Not a body: the error names the file.
    v.fit_body(&root.join("assets/characters/default/skeleton.ron"));
    assert!(v.open_error.clone().unwrap().contains("skeleton.ron"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_joint_editor_moves_a_joint_and_refits() {
    use drape::rig::fit::{joint_index, JOINTS};
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = std::env::temp_dir().join(format!("drape-viewer-joints-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let body = dir.join("me.obj");
    std::fs::copy(root.join("tests/fixtures/realdata/mh_body_1229.obj"), &body).unwrap();
    let mut v = drape::ui::state::Viewer::new(drape::view::Document::builtin().unwrap());
    assert!(
        v.joint_edit.is_none(),
        "the built-in scene has no fit to edit"
    );
    v.fit_body(&body);
    assert!(v.open_error.is_none(), "{:?}", v.open_error);
    let fit_dir = dir.join("me-fit");
    let scene_text = std::fs::read(fit_dir.join("scene.ron")).unwrap();

    // The editor starts from the scene's skeleton at rest.
    let e = v.joint_edit.clone().unwrap();
    assert_eq!(e.dir, fit_dir);
    let sk = &v.doc.scene.world.body.skeleton;
    for (k, (name, _)) in JOINTS.iter().enumerate() {
        let j = sk.find(name).unwrap() as usize;
        assert_eq!(
            e.joints[k],
            Vec3::from(sk.rest_world[j].translation),
            "{name}"
        );
    }
    assert!(!e.moved());

    // A frame on the timeline, then editing: the body stands at rest, the frame waits.
    v.goto(30);
    let at_30: Vec<Vec3A> = v.doc.scene.world.meshes[0].pos.clone();
    v.set_joint_editing(true);
    v.tick(1.0 / 60.0);
    assert_eq!(v.playback.frame, 30);
    {
        let w = &v.doc.scene.world;
        let skin = &w.meshes[0];
        for (p, r) in skin.pos.iter().zip(&skin.rest) {
            assert!(p.distance(*r) < 1e-6);
        }
        let knee = joint_index("calf_l").unwrap();
        let j = sk_index(w, "calf_l");
        assert!(Vec3::from(w.joint_world()[j].translation).distance(e.joints[knee]) < 1e-6);
    }
    // Scrubbing while editing moves the timeline only.
    v.goto(40);
    assert_eq!(v.playback.frame, 40);
    assert!(v.doc.scene.world.meshes[0]
        .pos
        .iter()
        .zip(&v.doc.scene.world.meshes[0].rest)
        .all(|(p, r)| p.distance(*r) < 1e-6));
    v.goto(30);

    // Grab the left knee where it is drawn and drag it 12 points down the view.
    let cam = v.camera();
    let (w, h) = (800.0, 600.0);
    let knee = joint_index("calf_l").unwrap();
    let (x, y) = project_point(&cam, e.joints[knee], w, h).unwrap();
    let ed = v.joint_edit.as_mut().unwrap();
    assert_eq!(ed.nearest(&cam, x + 3.0, y - 2.0, w, h, 14.0), Some(knee));
    assert_eq!(ed.nearest(&cam, x + 300.0, y - 200.0, w, h, 14.0), None);
    assert!(ed.drag_to(knee, &cam, x, y + 12.0, w, h));
    let moved = ed.joints[knee];
    let (x2, y2) = project_point(&cam, moved, w, h).unwrap();
    assert!(
        (x2 - x).abs() < 0.01 && (y2 - y - 12.0).abs() < 0.01,
        "{x2} {y2}"
    );
    let view = (cam.target - cam.eye).normalize();
    assert!(
        (moved - e.joints[knee]).dot(view).abs() < 1e-5,
        "depth kept"
    );
    assert!(moved.y < e.joints[knee].y - 0.005);
    assert!(ed.moved());
    for k in (0..JOINTS.len()).filter(|&k| k != knee) {
        assert_eq!(ed.joints[k], e.joints[k]);
    }

    // Refit: the skeleton, map and joint file are rewritten, the scene is not, the scene
    // reloads with the knee where it was dragged, and editing goes on at rest.
    v.refit_joints();
    let status = v.status.as_ref().unwrap();
    assert!(!status.error, "{}", status.text);
    assert!(status.text.starts_with("refitted "), "{}", status.text);
    assert_eq!(
        std::fs::read(fit_dir.join("scene.ron")).unwrap(),
        scene_text
    );
    let ed = v.joint_edit.clone().unwrap();
    assert!(ed.enabled);
    assert!(!ed.moved());
    assert!(
        ed.joints[knee].distance(moved) < 1e-5,
        "{}",
        ed.joints[knee]
    );
    v.tick(1.0 / 60.0);
    let j = sk_index(&v.doc.scene.world, "calf_l");
    assert!(Vec3::from(v.doc.scene.world.joint_world()[j].translation).distance(moved) < 1e-5);
    // joints.json gives `drape fit --skeleton` the same joints.
    let o = drape::scene::fit::fit_body_file(
        &drape::scene::FsSource,
        &drape::scene::fit::FitRequest {
            body: &body,
            skeleton: Some(&fit_dir.join("joints.json")),
            transform: Default::default(),
        },
    )
    .unwrap();
    for ((name, _), (got, want)) in JOINTS
        .iter()
        .zip(o.fit.joints.positions.iter().zip(&ed.joints))
    {
        assert!(got.distance(*want) < 1e-4, "{name}");
    }

    // Editing off: the timeline's frame comes back, simulated with the new skeleton.
    v.set_joint_editing(false);
    assert_eq!(v.doc.scene.world.frame, 30);
    let skin = &v.doc.scene.world.meshes[0];
    assert!(skin.pos.iter().all(|p| p.is_finite()));
    assert!(skin.pos.iter().zip(&at_30).any(|(a, b)| a != b));

    // Without a refit, leaving the editor gives the frame back bit for bit.
    v.goto(30);
    let again: Vec<Vec3A> = v.doc.scene.world.meshes[0].pos.clone();
    v.set_joint_editing(true);
    v.tick(1.0 / 60.0);
    v.set_joint_editing(false);
    assert_eq!(v.doc.scene.world.meshes[0].pos, again);
    std::fs::remove_dir_all(&dir).unwrap();
}

fn sk_index(w: &World, name: &str) -> usize {
    w.body.skeleton.find(name).unwrap() as usize
}
