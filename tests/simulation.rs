//! The simulation's promises on the shipped scenes: no penetration, garments stay put, cloth
//! hangs and swings, determinism and long-run stability.

#![allow(clippy::unwrap_used)]

mod common;

use drape::geometry::ellipsoid::local_fast_distance;
use drape::scene::LoadedScene;
use drape::sim::{Behaviour, World};

fn load(name: &str) -> LoadedScene {
    common::load_scene(name)
}

fn mesh<'a>(w: &'a World, name: &str) -> &'a drape::sim::ParticleMesh {
    w.meshes
        .iter()
        .find(|m| m.name == name)
        .unwrap_or_else(|| panic!("no mesh {name}"))
}

#[test]
fn walk_600_frames_no_sticky_or_skin_particle_inside_its_parent() {
    let mut s = load("default.ron");
    for frame in 1..=600 {
        s.world.step();
        for m in &s.world.meshes {
            // Buried particles were modelled inside the body and do not collide.
            for &i in &m.collide {
                let i = i as usize;
                if m.behaviour[i] == Behaviour::Sticky || m.name == "skin" {
                    // Deeper than modelled: a particle made up to 2 mm inside keeps that
                    // depth, inside the ellipsoid shrunk by its negative shell.
                    let e = &s.world.frames[m.parent[i] as usize];
                    let radii = e.radii + glam::Vec3A::splat(m.shell[i].min(0.0));
                    let p = -local_fast_distance(e.to_local(m.pos[i]), radii);
                    assert!(
                        p <= 1e-5,
                        "frame {frame}: {} particle {i} is {p} m inside its parent",
                        m.name
                    );
                }
            }
        }
    }
}

#[test]
fn pants_stay_on() {
    let mut s = load("default.ron");
    let mut worst = 0.0f32;
    for _ in 0..600 {
        s.world.step();
        let w = &s.world;
        let m = mesh(w, "pants");
        for &i in &m.dynamic {
            let i = i as usize;
            let e = &w.frames[m.parent[i] as usize];
            let d = drape::geometry::ellipsoid::local_level_distance(e.to_local(m.pos[i]), e.radii);
            worst = worst.max((d - m.rest_distance[i]).abs());
        }
    }
    // Held within 4 cm of the fitted distance from the body through the whole walk.
    assert!(
        worst < 0.04,
        "pants drifted {worst} m from their rest distance"
    );
}

#[test]
fn skirt_waist_stays_while_the_hem_swings_in_wind() {
    let mut s = load("skirt.ron");
    let k = s
        .world
        .meshes
        .iter()
        .position(|m| m.name == "skirt")
        .unwrap_or(0);
    let mut waist_worst = 0.0f32;
    let mut hem_swing = 0.0f32;
    for _ in 0..300 {
        s.world.step();
        let m = &s.world.meshes[k];
        for i in 0..m.len() {
            let off = m.pos[i].distance(m.target[i]);
            if i < 24 {
                waist_worst = waist_worst.max(off);
            }
            if i >= m.len() - 24 {
                hem_swing = hem_swing.max(off);
            }
        }
    }
    assert!(
        waist_worst < 0.03,
        "waist moved {waist_worst} m off the body"
    );
    // The strain limit keeps the hem from stretching out as it flies, so it swings by its
    // own length's arc rather than further.
    assert!(
        hem_swing > 0.05,
        "hem only swung {hem_swing} m: it should move visibly"
    );
}

#[test]
fn blouse_hangs_under_gravity() {
    // The same walk with and without gravity (each settled in its own first pose): under
    // gravity the free blouse particles sit lower.
    let mean_free_y = |gravity: glam::Vec3| {
        let mut s = load("default.ron");
        s.world.forces.gravity = gravity;
        s.world.reset();
        for _ in 0..120 {
            s.world.step();
        }
        let m = mesh(&s.world, "blouse");
        let free: Vec<usize> = (0..m.len())
            .filter(|&i| m.behaviour[i] == Behaviour::Free)
            .collect();
        free.iter().map(|&i| m.pos[i].y).sum::<f32>() / free.len() as f32
    };
    let sag = mean_free_y(glam::Vec3::ZERO) - mean_free_y(glam::Vec3::new(0.0, -9.81, 0.0));
    assert!(
        sag > 0.003,
        "free blouse particles should sit lower under gravity, sag {sag}"
    );
}

#[test]
fn two_runs_are_bit_identical() {
    let run = || {
        let mut s = load("skirt.ron");
        for _ in 0..200 {
            s.world.step();
        }
        s.world
            .meshes
            .iter()
            .flat_map(|m| m.pos.iter().flat_map(|p| p.to_array().map(f32::to_bits)))
            .collect::<Vec<u32>>()
    };
    assert_eq!(run(), run());
}

#[test]
fn ten_thousand_walk_frames_stay_finite() {
    let mut s = load("default.ron");
    s.world.diagnostics = false;
    for frame in 1..=10_000 {
        let st = s.world.step();
        assert_eq!(st.nonfinite, 0, "non-finite values at frame {frame}");
    }
    for m in &s.world.meshes {
        assert!(m.pos.iter().all(|p| p.is_finite()));
        // Nothing flew off: every particle within half a metre of where the skeleton puts it.
        let worst = m
            .pos
            .iter()
            .zip(&m.target)
            .map(|(p, t)| p.distance(*t))
            .fold(0.0, f32::max);
        assert!(
            worst < 0.5,
            "{} particle {worst} m from its target after 10000 frames",
            m.name
        );
    }
}

#[test]
fn nonfinite_values_are_detected_and_repaired() {
    let mut s = load("default.ron");
    s.world.step();
    let i = s.world.meshes[1].dynamic[10] as usize;
    s.world.meshes[1].pos[i] = glam::Vec3A::splat(f32::NAN);
    let st = s.world.step();
    assert!(st.nonfinite >= 1);
    let st = s.world.step();
    assert_eq!(st.nonfinite, 0);
    assert!(s
        .world
        .meshes
        .iter()
        .all(|m| m.pos.iter().all(|p| p.is_finite())));
}

#[test]
fn paper_vertex_counts_within_five_percent() {
    let s = load("default.ron");
    let skirt = load("skirt.ron");
    let near = |n: usize, want: usize| (n as f32 - want as f32).abs() <= want as f32 * 0.05;
    let count = |sc: &LoadedScene, name: &str| mesh(&sc.world, name).len();
    assert!(near(count(&s, "pants"), 464));
    assert!(near(count(&s, "blouse"), 454));
    assert!(near(count(&skirt, "skirt"), 312));
    assert!(near(count(&s, "skin"), 1965));
    let k = s
        .world
        .meshes
        .iter()
        .position(|m| m.name == "skin")
        .unwrap_or(0);
    let tri = &s.trimeshes[k];
    let part = |g: &str| tri.group_vertices(g).map_or(0, |v| v.len());
    assert!(near(part("torso"), 511), "torso {}", part("torso"));
    assert!(near(part("arm_l"), 225), "arm {}", part("arm_l"));
    assert!(near(part("leg_l"), 215), "leg {}", part("leg_l"));
}

#[test]
fn hands_and_feet_are_geometric_and_the_rest_of_the_skin_sticky() {
    let s = load("default.ron");
    let k = s
        .world
        .meshes
        .iter()
        .position(|m| m.name == "skin")
        .unwrap_or(0);
    let m = &s.world.meshes[k];
    let tri = &s.trimeshes[k];
    for g in ["hand_l", "hand_r", "foot_l", "foot_r"] {
        for v in tri.group_vertices(g).unwrap_or_default() {
            assert_eq!(m.behaviour[v as usize], Behaviour::Geometric);
            assert_eq!(m.inv_mass[v as usize], 0.0);
        }
    }
    let torso = tri.group_vertices("torso").unwrap_or_default();
    let sticky = torso
        .iter()
        .filter(|&&v| m.behaviour[v as usize] == Behaviour::Sticky)
        .count();
    // All but the few torso vertices buried inside the shoulders and arms are sticky.
    assert!(
        sticky as f32 > torso.len() as f32 * 0.75,
        "{sticky} of {}",
        torso.len()
    );
}

#[test]
fn garments_start_outside_their_shells() {
    // Every colliding particle starts outside its shell: the shell is the mesh's collision
    // offset, cut down to the particle's own gap from the ellipsoids at rest, so the first
    // projection has nothing to throw out. Only buried particles (which do not collide)
    // start inside the body.
    let s = load("default.ron");
    let w = &s.world;
    let rest = w.body.rest_ellipsoids();
    let mut cut = 0;
    for name in ["skin", "pants", "blouse"] {
        let m = mesh(w, name);
        for &i in &m.collide {
            let i = i as usize;
            assert!(m.shell[i] <= m.collision_offset + 1e-9);
            if m.shell[i] < m.collision_offset {
                cut += 1;
            }
            for e in &rest {
                let d = e.exact_distance(m.rest[i]);
                assert!(
                    d >= m.shell[i] - 1e-5,
                    "{name} particle {i} is {d} m from an ellipsoid at rest, inside its shell {}",
                    m.shell[i]
                );
            }
        }
    }
    // The blouse was modelled closer than its offset in places (the armpits).
    assert!(cut > 0);
}

#[test]
fn every_stage_can_be_switched_off() {
    let mut s = load("default.ron");
    s.world.solver.spring_step = false;
    s.world.solver.projection_step = false;
    s.world.reset();
    for _ in 0..30 {
        s.world.step();
    }
    // With only the geometric move, sticky particles sit exactly on their targets.
    let m = mesh(&s.world, "pants");
    let worst = m
        .pos
        .iter()
        .zip(&m.target)
        .map(|(p, t)| p.distance(*t))
        .fold(0.0, f32::max);
    assert!(worst < 1e-4, "{worst}");
}

/// The geometric move carries an offset with the bones that carry the particle: with the
/// spring and projection steps off, a sticky particle pushed off its target keeps the same
/// offset in its bone's frame through the twirl, which turns the body all the way round.
#[test]
fn geometric_move_turns_offsets_with_the_body() {
    let mut s = load("skirt.ron");
    let w = &mut s.world;
    w.solver.spring_step = false;
    w.solver.projection_step = false;
    let k = w.meshes.iter().position(|m| m.name == "skin").unwrap();
    // Single-bone sticky particles, each pushed 2 cm along a different axis.
    let single: Vec<usize> = (0..w.meshes[k].len())
        .filter(|&i| {
            w.meshes[k].behaviour[i] == Behaviour::Sticky && w.meshes[k].bone_weight[i][0] >= 1.0
        })
        .collect();
    let picked: Vec<usize> = single
        .iter()
        .copied()
        .step_by((single.len() / 12).max(1))
        .take(12)
        .collect();
    assert_eq!(picked.len(), 12);
    let axes = [glam::Vec3A::X, glam::Vec3A::Y, glam::Vec3A::Z];
    let mut local = Vec::new();
    for (n, &i) in picked.iter().enumerate() {
        let m = &mut w.meshes[k];
        let o = axes[n % 3] * 0.02;
        m.pos[i] = m.target[i] + o;
        let bone = w.skinning[m.bones[i][0] as usize];
        local.push(bone.matrix3.inverse() * o);
    }
    let mut turned = 0.0f32;
    for _ in 0..240 {
        w.step();
        let m = &w.meshes[k];
        for (n, &i) in picked.iter().enumerate() {
            let bone = w.skinning[m.bones[i][0] as usize];
            let want = bone.matrix3 * local[n];
            let got = m.pos[i] - m.target[i];
            assert!(
                (got - want).length() < 1e-5,
                "particle {i}: offset {got} want {want}"
            );
            turned = turned.max((got - axes[n % 3] * 0.02).length());
        }
    }
    // The body did turn: a translation-only move would have kept the world offsets.
    assert!(turned > 0.02, "the twirl turned offsets by only {turned} m");
}

/// Huge finite values are blown-up particles too: reset to the target and counted, so a
/// value on its way to infinity never reaches it.
#[test]
fn huge_finite_values_are_repaired_and_counted() {
    let mut s = load("default.ron");
    s.world.step();
    let m = &mut s.world.meshes[1];
    let far = m.dynamic[10] as usize;
    let fast = m.dynamic[20] as usize;
    m.pos[far] = glam::Vec3A::new(1e19, 0.0, 0.0);
    m.vel[fast] = glam::Vec3A::new(0.0, 3.0e4, 0.0);
    let st = s.world.step();
    // The two, and the neighbours their springs flung away in the same frame; all in the
    // trousers.
    assert!((2..=20).contains(&st.nonfinite), "{}", st.nonfinite);
    assert_eq!(s.world.mesh_nonfinite[1], st.nonfinite);
    let m = &s.world.meshes[1];
    assert!(m.pos[far].distance(m.target[far]) < 0.1, "{}", m.pos[far]);
    assert!(m.vel[fast].length() < 10.0);
    let st = s.world.step();
    assert_eq!(st.nonfinite, 0);
}

/// Time is kept in f64 by the step itself, and a looping clip sampled an hour in gives the
/// pose of the same phase in its first cycle.
#[test]
fn an_hour_of_frames_keeps_time_exactly() {
    let mut s = load("default.ron");
    let w = &mut s.world;
    let dt = f64::from(w.solver.frame_dt);
    for _ in 0..600 {
        w.step();
    }
    assert!(
        (w.time - 600.0 * dt).abs() < 1e-12,
        "{} vs {}",
        w.time,
        600.0 * dt
    );
    let hour = 216_000.0 * dt;
    let mut a = vec![glam::Quat::IDENTITY; w.body.skeleton.len()];
    let mut b = a.clone();
    let period = w.clip.frames() as f64 / f64::from(w.clip.fps);
    let phase = hour - (hour / period).floor() * period;
    // A phase between keys, where f32 time an hour in would have lost the fraction.
    let t = hour + 0.37 / f64::from(w.clip.fps);
    w.clip.sample(t, &mut a);
    w.clip.sample(phase + 0.37 / f64::from(w.clip.fps), &mut b);
    for (x, y) in a.iter().zip(&b) {
        assert!(1.0 - x.dot(*y).abs() < 1e-6, "{x} vs {y}");
    }
}

/// An hour's walk is simulated like its first minute: the world's origin follows the
/// character in whole metres, so positions stay small. From an hour in (3.5 km from where the
/// walk began), the penetration, the stretch and the skin relative to the root are those of
/// the same phase of the first cycle (without re-centring, the penetration alone is 500
/// times the first cycle's there).
#[test]
fn an_hour_into_the_walk_is_simulated_like_its_start() {
    let run = |start: f64| {
        let mut s = load("default.ron");
        let w = &mut s.world;
        w.time = start;
        w.pose(start);
        for m in &mut w.meshes {
            m.reset(&w.skinning);
        }
        w.settle();
        let mut worst = (0.0f32, 0.0f32);
        for _ in 0..240 {
            let st = w.step();
            worst.0 = worst.0.max(st.max_penetration_m);
            worst.1 = worst.1.max(st.max_stretch_ratio);
            let r = w.root_position();
            assert!(
                r.x.abs().max(r.z.abs()) <= drape::sim::world::RECENTRE_M + 0.1,
                "{r}"
            );
        }
        let root = w.root_position();
        let skin = mesh(w, "skin");
        let rel: Vec<glam::Vec3A> = skin.pos.iter().map(|&p| p - root).collect();
        (worst, rel, w.origin)
    };
    let period = {
        let s = load("default.ron");
        s.world.clip.frames() as f64 / f64::from(s.world.clip.fps)
    };
    let hour = (3600.0 / period).round() * period;
    let (early, early_rel, early_origin) = run(0.0);
    let (late, late_rel, late_origin) = run(hour);
    assert!(late_origin.length() > 3000.0, "{late_origin}");
    assert!(early_origin.length() < 100.0);
    assert!(
        late.0 <= early.0 + 1e-5,
        "penetration {} vs {}",
        late.0,
        early.0
    );
    assert!(
        (late.1 - early.1).abs() < 0.03,
        "stretch {} vs {}",
        late.1,
        early.1
    );
    let worst = early_rel
        .iter()
        .zip(&late_rel)
        .map(|(a, b)| a.distance(*b))
        .fold(0.0f32, f32::max);
    // The skin follows the same path to within the chaos of the cloth pressing on it.
    assert!(
        worst < 3e-3,
        "skin relative to the root differs by {worst} m"
    );
}

/// The layer backstop holds a garment outside the mesh beneath it: a trouser particle
/// pushed 15 mm behind the skin is back in front of it within a few frames (each push is
/// capped), and while it is behind, `max_layer_penetration_m` reports its depth.
#[test]
fn a_garment_pushed_behind_the_skin_is_held_back_out_and_measured() {
    let mut s = load("default.ron");
    let w = &mut s.world;
    w.step();
    let (pants, skin) = (1usize, 0usize);
    let b = w
        .backstops
        .iter()
        .position(|b| b.outer as usize == pants && b.inner as usize == skin)
        .expect("the trousers are layered over the skin");
    // A dynamic trouser particle bound to a skin vertex on the thigh, in front of it.
    let (i, j) = (0..w.backstops[b].particle.len())
        .map(|k| {
            let bs = &w.backstops[b];
            (k, bs.particle[k] as usize, bs.nearest[k] as usize)
        })
        .find(|&(k, i, _)| {
            let m = &w.meshes[pants];
            m.inv_mass[i] > 0.0
                && m.rest[i].y > 0.6
                && m.rest[i].y < 0.8
                && w.backstops[b].fit[k] > 0.0
        })
        .map(|(_, i, j)| (i, j))
        .expect("a thigh particle");
    let n = w.meshes[skin].normals[j];
    let q = w.meshes[skin].pos[j];
    w.meshes[pants].pos[i] = q - n * 0.015;
    w.meshes[pants].vel[i] = glam::Vec3A::ZERO;
    // Measured before anything moves it.
    let depth = w.backstops[b].depth(&w.meshes[pants], &w.meshes[skin], &w.frames);
    assert!((depth - 0.015).abs() < 2e-3, "measured {depth}");
    let mut worst_after = f32::INFINITY;
    for _ in 0..10 {
        let st = w.step();
        worst_after = st.max_layer_penetration_m;
    }
    let skin_m = &w.meshes[skin];
    let j = w.backstops[b].nearest[w.backstops[b].binding_of[i] as usize] as usize;
    let d = (w.meshes[pants].pos[i] - skin_m.pos[j]).dot(skin_m.normals[j]);
    assert!(d > 0.0, "the particle is still {d} m in front of the skin");
    assert!(worst_after < 2e-3, "layer penetration {worst_after}");
}

#[test]
fn the_trousers_do_not_show_through_the_blouse_in_the_walk() {
    // Each blouse particle against the trouser triangle it lies over (the nearest one its
    // projection falls inside): in front of it, or no more than a millimetre behind. The
    // generated trousers once had fins beside the seams at the hips (29–36 mm out of their
    // rings) that the blouse hem lay 2–3 mm behind at frame 1.
    let mut s = load("default.ron");
    let w = &mut s.world;
    let (pants, blouse) = (
        w.meshes.iter().position(|m| m.name == "pants").unwrap(),
        w.meshes.iter().position(|m| m.name == "blouse").unwrap(),
    );
    let mut worst = (0.0f32, 0u64, 0usize);
    for f in 1..=90u64 {
        w.step();
        if f % 15 != 1 {
            continue;
        }
        let (pa, bl) = (&w.meshes[pants], &w.meshes[blouse]);
        for (i, &q) in bl.pos.iter().enumerate() {
            let mut under: Option<f32> = None;
            for t in &pa.triangles {
                let [a, b, c] = t.map(|v| pa.pos[v as usize]);
                let n = (b - a).cross(c - a).normalize_or_zero();
                let h = (q - a).dot(n);
                let p = q - n * h;
                let inside = [(a, b), (b, c), (c, a)]
                    .iter()
                    .all(|&(u, v)| (v - u).cross(p - u).dot(n) >= 0.0);
                if inside && h.abs() < 0.05 && under.is_none_or(|u| h.abs() < u.abs()) {
                    under = Some(h);
                }
            }
            if let Some(h) = under {
                if -h > worst.0 {
                    worst = (-h, f, i);
                }
            }
        }
    }
    assert!(
        worst.0 <= 0.001,
        "blouse particle {} is {} m behind the trousers at frame {}",
        worst.2,
        worst.0,
        worst.1
    );
}

#[test]
fn trousers_take_the_binding_of_the_skin_they_lie_on() {
    let s = load("default.ron");
    let w = &s.world;
    let (skin, pants) = (mesh(w, "skin"), mesh(w, "pants"));
    let mut checked = 0;
    for i in 0..pants.len() {
        if pants.is_buried[i] {
            continue;
        }
        let p = pants.rest[i];
        // The nearest skin vertex on the surface (not buried), as the binding looks for it.
        let (j, d) = (0..skin.len())
            .filter(|&j| !skin.is_buried[j])
            .map(|j| (j, skin.rest[j].distance(p)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        if d > drape::sim::mesh::INHERIT_REACH_M {
            continue;
        }
        assert_eq!(
            pants.parent[i], skin.parent[j],
            "trouser particle {i} (skin {j})"
        );
        assert_eq!(
            pants.bones[i], skin.bones[j],
            "trouser particle {i} (skin {j})"
        );
        assert_eq!(pants.bone_weight[i], skin.bone_weight[j]);
        // Its own distance from that ellipsoid, which it is held at.
        let e = &w.body.ellipsoids[pants.parent[i] as usize].rest;
        let level = drape::geometry::ellipsoid::local_level_distance(e.to_local(p), e.radii);
        assert!((pants.rest_distance[i] - level).abs() < 1e-6);
        checked += 1;
    }
    // All but the few trouser particles farther than 4 cm from the skin.
    assert!(
        checked * 10 > pants.len() * 9,
        "{checked} of {}",
        pants.len()
    );
}

#[test]
fn trousers_stay_over_the_skin_through_the_first_squat() {
    // Down over 1.4 s, held, and up again: the waistband and the hip creases once went
    // 19 mm behind the skin here (bound apart from the skin, and held back by a 5 mm push).
    let mut s = load("squat.ron");
    let w = &mut s.world;
    let pants = w.meshes.iter().position(|m| m.name == "pants").unwrap();
    let mut worst = (0.0f32, 0u32);
    let mut stretch = 0.0f32;
    for f in 1..=300u32 {
        w.step();
        let d = w.mesh_layer_penetration[pants];
        if d > worst.0 {
            worst = (d, f);
        }
        stretch = stretch.max(drape::sim::step::max_stretch(&w.meshes[pants]));
    }
    assert!(
        worst.0 <= 0.002,
        "{} m behind the skin at frame {}",
        worst.0,
        worst.1
    );
    assert!(stretch <= 1.2, "trouser stretch {stretch}");
}

#[test]
fn the_trousers_are_one_garment_open_at_the_waist_and_ankles() {
    // The legs were two tubes meeting on the midline, each simulated on its own; now their
    // midline vertices are shared, with no inner wall between them. Every edge has one
    // triangle on each side, wound the same way, except round the three openings.
    let s = load("default.ron");
    let pants = mesh(&s.world, "pants");
    assert!(pants.seams.is_empty(), "{} seams", pants.seams.len());
    let mut edges = std::collections::HashMap::<(u32, u32), (u32, u32)>::new();
    for t in &pants.triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let e = edges.entry((a.min(b), a.max(b))).or_default();
            if a < b {
                e.0 += 1;
            } else {
                e.1 += 1;
            }
        }
    }
    let mut open = Vec::new();
    for (&(a, b), &(fwd, back)) in &edges {
        assert!(fwd <= 1 && back <= 1, "edge {a}-{b}: {fwd} + {back}");
        if fwd + back == 1 {
            open.push(pants.rest[a as usize].y);
            open.push(pants.rest[b as usize].y);
        }
    }
    // The waist ring and the two ankles' rings.
    assert!(open
        .iter()
        .all(|&y| (y - 1.03).abs() < 1e-3 || (y - 0.175).abs() < 1e-3));
    assert_eq!(open.len() / 2, 28 + 2 * 18);
    // No particle is buried any more: the crotch lies on the body.
    assert_eq!((0..pants.len()).filter(|&i| pants.is_buried[i]).count(), 0);
}

/// The blouse's largest stretch over the first `frames` frames of CMU 01_01, and the frame
/// it came at; no value may go non-finite on the way.
fn worst_blouse_stretch_under_the_cmu_capture(frames: u32) -> (f32, u32) {
    let mut s = load("mocap.ron");
    let w = &mut s.world;
    let blouse = w.meshes.iter().position(|m| m.name == "blouse").unwrap();
    let mut worst = (0.0f32, 0u32);
    for f in 1..=frames {
        w.step();
        let r = drape::sim::step::max_stretch(&w.meshes[blouse]);
        if r > worst.0 {
            worst = (r, f);
        }
        assert_eq!(w.mesh_nonfinite[blouse], 0);
    }
    worst
}

#[test]
fn the_blouse_bridges_the_armpit_under_the_cmu_capture() {
    // Arms swinging down against the chest at the start of CMU 01_01: cloth in the crease
    // between the upper arm and the chest was pushed out of each part alone, in opposite
    // directions, and one armpit spring stretched to 2.14 at frame 35. Pushed out of the
    // smooth union of the parts, the cloth bridges the crease.
    let (r, f) = worst_blouse_stretch_under_the_cmu_capture(300);
    assert!(r <= 1.35, "blouse stretch {r} at frame {f}");
}

#[test]
fn the_blouse_does_not_tear_where_the_forearm_presses_it_to_the_hip() {
    // At frame 468 of CMU 01_01 the right forearm presses into the hip with the hem between
    // them. The last passes kept the hem out of the whole body, so it went round the forearm
    // and a spring across it reached 1.61; kept out of its own part only, the hem stays
    // pinched under the forearm.
    let (r, f) = worst_blouse_stretch_under_the_cmu_capture(600);
    assert!(r <= 1.20, "blouse stretch {r} at frame {f}");
}

/// Height (metres, positive in front) of the skin of the shoulders in front of the blouse at
/// its deepest: each skin vertex within 8 cm of a shoulder joint at rest, against the point
/// of the blouse nearest it (within 3 cm, with the blouse's normal blended there), where
/// the offset from that point is more along the normal than across it (squarely in front
/// or behind, not past the sleeve's edge).
fn shoulders_in_front_of_the_blouse(w: &World) -> f32 {
    use drape::geometry::{closest_on_triangle, compute_normals};
    let skin = mesh(w, "skin");
    let blouse = mesh(w, "blouse");
    let sk = &w.body.skeleton;
    let joints: Vec<glam::Vec3A> = ["upperarm_l", "upperarm_r"]
        .iter()
        .map(|j| sk.rest_world[sk.find(j).unwrap() as usize].translation)
        .collect();
    let mut normals = vec![glam::Vec3A::Y; blouse.len()];
    compute_normals(&blouse.pos, &blouse.triangles, &mut normals);
    let mut worst = f32::NEG_INFINITY;
    for (q, rest) in skin.pos.iter().zip(&skin.rest) {
        if joints.iter().all(|j| rest.distance(*j) >= 0.08) {
            continue;
        }
        let mut best = (f32::INFINITY, 0.0f32);
        for t in &blouse.triangles {
            let [a, b, c] = t.map(|v| v as usize);
            let (pa, pb, pc) = (blouse.pos[a], blouse.pos[b], blouse.pos[c]);
            let wt = closest_on_triangle(*q, pa, pb, pc);
            let cp = pa * wt[0] + pb * wt[1] + pc * wt[2];
            let d2 = q.distance_squared(cp);
            if d2 < best.0 {
                let n = (normals[a] * wt[0] + normals[b] * wt[1] + normals[c] * wt[2]).normalize();
                best = (d2, (*q - cp).dot(n));
            }
        }
        let (d2, h) = best;
        if d2 < 0.03 * 0.03 && h * h > 0.6 * d2 {
            worst = worst.max(h);
        }
    }
    worst
}

#[test]
fn the_shoulders_stay_under_the_blouse_when_the_arms_hang_down() {
    // CMU 01_01 starts with the arms hanging; the blouse was made in the A-pose. A body tube
    // closed over the shoulders wrapped the arms and was pulled taut across the shoulder,
    // which came 20 mm through it at frame 1 and 29 mm in the first 600 frames. With
    // armholes and the sleeves sewn into them, the shoulders stay under the cloth.
    let mut s = load("mocap.ron");
    s.world.step();
    let first = shoulders_in_front_of_the_blouse(&s.world);
    assert!(first <= 0.001, "frame 1: {first} m in front");
    let mut worst = (first, 1);
    for f in 2..=600 {
        s.world.step();
        if f % 3 == 0 {
            let h = shoulders_in_front_of_the_blouse(&s.world);
            if h > worst.0 {
                worst = (h, f);
            }
        }
    }
    assert!(
        worst.0 <= 0.008,
        "{} m in front at frame {}",
        worst.0,
        worst.1
    );
}

/// The blouse's largest structural stretch and its deepest point behind a layer over the
/// first `frames` frames of a scene, each with the frame it came at.
fn worst_blouse(mut s: LoadedScene, frames: u32) -> ((f32, u32), (f32, u32)) {
    let w = &mut s.world;
    w.diagnostics = true;
    let blouse = w.meshes.iter().position(|m| m.name == "blouse").unwrap();
    let (mut stretch, mut layer) = ((0.0f32, 0u32), (0.0f32, 0u32));
    for f in 1..=frames {
        w.step();
        let st = drape::sim::step::max_stretch(&w.meshes[blouse]);
        if st > stretch.0 {
            stretch = (st, f);
        }
        let d = w.mesh_layer_penetration[blouse];
        if d > layer.0 {
            layer = (d, f);
        }
    }
    (stretch, layer)
}

#[test]
fn the_blouse_stays_over_the_trousers_and_whole_through_the_squat() {
    // The strain passes hold off the layers only the particles they moved; without a pass
    // over every binding, a blouse hem particle ended 3.85 mm behind the trousers' seat at
    // frame 1128. At the bottom of the squat the thigh leaves the blouse no room over the
    // trousers at the hip crease: held hard by the last backstop, the blouse stretched to
    // 1.225 at frame 5693 (and 1.229 at 7325); the layers now yield to the strain limit
    // past 5%.
    let (stretch, layer) = worst_blouse(load("squat.ron"), 6000);
    assert!(
        stretch.0 <= 1.20,
        "blouse stretched {} at frame {}",
        stretch.0,
        stretch.1
    );
    assert!(
        layer.0 <= 0.002,
        "blouse {} m behind a layer at frame {}",
        layer.0,
        layer.1
    );
}

/// A scene with the spring damping of every mesh taken to 0, settled again.
fn undamped(name: &str) -> LoadedScene {
    let mut s = load(name);
    for m in &mut s.world.meshes {
        m.spring_c.fill(0.0);
    }
    s.world.refresh_substeps();
    s.world.reset();
    s
}

#[test]
fn undamped_blouse_stays_over_the_trousers_at_the_hip_crease() {
    // With spring damping 0 the trousers fold into a sharp crease between thigh and belly
    // at the bottom of the squat. One push off the thigh side took a blouse hem particle
    // from 2.3 mm in front of the trousers to 6.1 mm behind them (frame 1127), where the
    // strain limit then held it 2.2 mm behind; the push is now repeated from where it ends.
    let (stretch, layer) = worst_blouse(undamped("squat.ron"), 1200);
    assert!(stretch.0 <= 1.20, "blouse stretched {stretch:?}");
    assert!(layer.0 <= 0.001, "blouse behind a layer: {layer:?}");
}

#[test]
fn undamped_cloth_takes_no_longer_substeps_than_damped() {
    // Without damping's bound the step used to lengthen (the squat's blouse from 3 substeps
    // to 2), right where nothing takes out the ringing of a step near the stability limit.
    let damped = load("squat.ron");
    let undamped = undamped("squat.ron");
    for (k, m) in damped.world.meshes.iter().enumerate() {
        assert!(
            undamped.world.mesh_substeps[k] >= damped.world.mesh_substeps[k],
            "{}: {} substeps undamped, {} damped",
            m.name,
            undamped.world.mesh_substeps[k],
            damped.world.mesh_substeps[k]
        );
    }
}

#[test]
fn undamped_garments_hold_their_layers_under_the_cmu_capture() {
    // Spring damping 0: the trousers stretched to 1.41 at frame 277 at the back of the knee,
    // then, with the layers yielding, went 2.4 mm into the thigh at frame 9212 and the
    // blouse 7 mm behind the trousers at 9886, shaken by the undamped ringing of the step.
    let mut s = undamped("mocap.ron");
    let w = &mut s.world;
    w.diagnostics = true;
    let n = w.meshes.len();
    let mut worst = vec![(0.0f32, 0.0f32, 0.0f32); n];
    for _ in 0..10_000 {
        w.step();
        for (k, m) in w.meshes.iter().enumerate() {
            let e = &mut worst[k];
            e.0 = e.0.max(drape::sim::step::max_stretch(m));
            e.1 = e.1.max(drape::sim::step::max_penetration(m, &w.frames));
            e.2 = e.2.max(w.mesh_layer_penetration[k]);
        }
    }
    for (k, m) in w.meshes.iter().enumerate() {
        if m.name == "skin" {
            continue;
        }
        let (stretch, pen, layer) = worst[k];
        assert!(stretch <= 1.20, "{} stretched {stretch}", m.name);
        assert!(pen <= 0.001, "{} {pen} m inside its parent", m.name);
        assert!(layer <= 0.002, "{} {layer} m behind a layer", m.name);
    }
}

/// Distance along a ray to its nearest hit on a mesh's triangles (Möller–Trumbore), if any.
fn ray_hit(o: glam::Vec3A, d: glam::Vec3A, pos: &[glam::Vec3A], tris: &[[u32; 3]]) -> Option<f32> {
    let mut best: Option<f32> = None;
    for t in tris {
        let [a, b, c] = t.map(|v| pos[v as usize]);
        let (e1, e2) = (b - a, c - a);
        let p = d.cross(e2);
        let det = e1.dot(p);
        if det.abs() < 1e-12 {
            continue;
        }
        let s = o - a;
        let u = s.dot(p) / det;
        let q = s.cross(e1);
        let v = d.dot(q) / det;
        if u < 0.0 || v < 0.0 || u + v > 1.0 {
            continue;
        }
        let t = e2.dot(q) / det;
        if t > 0.0 && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    }
    best
}

/// Of a grid of rays from the front and from the back through the hips and crotch (within
/// 12 cm of the root to either side, from 20 cm below it to its height, 4 mm apart), how
/// many meet the skin the trousers cover more than 2 mm (the layers' bound) before the
/// trousers: the skin showing through them. That skin is the triangles lying, at rest,
/// 6 cm or more below the waistband (1.03 m; the waistband's own slide, down the back in the
/// CMU capture's crouch at frame 241, is another matter) and within 20 cm of the midline
/// (the legs and hips; the hands hang further out). A ray that meets other skin first (a
/// hand in front of the hip) is not counted.
fn skin_through_the_trousers(w: &World) -> usize {
    let skin = mesh(w, "skin");
    let pants = mesh(w, "pants");
    let (covered, other): (Vec<[u32; 3]>, Vec<[u32; 3]>) = skin.triangles.iter().partition(|t| {
        t.iter().all(|&v| {
            let r = skin.rest[v as usize];
            r.y < 0.97 && r.x.abs() < 0.2
        })
    });
    grid_rays(w.root_position(), (-0.12, 60), (-0.20, 50))
        .filter(|&(o, d)| {
            let Some(s) = ray_hit(o, d, &skin.pos, &covered) else {
                return false;
            };
            if ray_hit(o, d, &skin.pos, &other).is_some_and(|h| h < s) {
                return false;
            }
            ray_hit(o, d, &pants.pos, &pants.triangles).is_none_or(|p| p > s + 0.002)
        })
        .count()
}

/// Rays along ±z from 2 m in front of and behind `root`, on a grid 4 mm apart: `x.1 + 1`
/// columns from `x.0` metres to the side of it, `y.1 + 1` rows from `y.0` metres above it.
fn grid_rays(
    root: glam::Vec3A,
    x: (f32, u32),
    y: (f32, u32),
) -> impl Iterator<Item = (glam::Vec3A, glam::Vec3A)> {
    [-1.0f32, 1.0].into_iter().flat_map(move |dir| {
        (0..=x.1).flat_map(move |i| {
            (0..=y.1).map(move |j| {
                let o = glam::Vec3A::new(
                    root.x + x.0 + 0.004 * i as f32,
                    root.y + y.0 + 0.004 * j as f32,
                    root.z - 2.0 * dir,
                );
                (o, glam::Vec3A::new(0.0, 0.0, dir))
            })
        })
    })
}

#[test]
fn the_skin_does_not_show_through_the_trousers_at_the_hips() {
    // The two legs were separate tubes that met on the midline. Their rays towards the other
    // leg stopped inside the body under the crotch, so the skin showed through there, and
    // each leg followed its own thigh, so the front and back seams opened in the walk: 121
    // to 188 of these rays met the skin first. Welded into one garment with a gusset at
    // the crotch, none do, in the walk and under the CMU capture.
    for scene in ["default.ron", "mocap.ron"] {
        let mut s = load(scene);
        let w = &mut s.world;
        let mut counts = Vec::new();
        for f in 1..=600u32 {
            w.step();
            if f % 40 == 1 {
                counts.push((f, skin_through_the_trousers(w)));
            }
        }
        assert!(counts.iter().all(|c| c.1 == 0), "{scene}: {counts:?}");
    }
}

/// Of a grid of rays from the front and from the back through the waist (within 20 cm of
/// the root to either side, from 8 cm below it to 12 cm above, 4 mm apart), how many meet
/// `inner` more than 2 mm (the layers' bound) before `outer`, where they meet `outer` at all:
/// the inner garment showing through the outer one.
fn through_at_the_waist(w: &World, inner: &str, outer: &str) -> usize {
    let (inner, outer) = (mesh(w, inner), mesh(w, outer));
    grid_rays(w.root_position(), (-0.2, 100), (-0.08, 50))
        .filter(|&(o, d)| {
            ray_hit(o, d, &outer.pos, &outer.triangles).is_some_and(|b| {
                ray_hit(o, d, &inner.pos, &inner.triangles).is_some_and(|s| s < b - 0.002)
            })
        })
        .count()
}

#[test]
fn the_skirts_waistband_does_not_show_through_the_blouse_in_the_twirl() {
    // The skirt was held out at the hips' width above them: its waistband stood 37 mm off
    // the waist, outside the blouse hanging over it (28 mm), and showed through the blouse's
    // back from the first frame (153 of these rays then, up to 215 by frame 61). It now hugs the waist.
    let mut s = load("skirt.ron");
    let w = &mut s.world;
    let mut counts = Vec::new();
    for f in 1..=240u32 {
        w.step();
        if f % 20 == 1 {
            counts.push((f, through_at_the_waist(w, "skirt", "blouse")));
        }
    }
    assert!(counts.iter().all(|c| c.1 == 0), "{counts:?}");
}

/// How far (metres) the drawn `inner` mesh comes through the drawn `outer` one at its
/// worst, and on which triangle of `inner`: over the triangles of `inner` that `outer`
/// covers (every corner squarely in front of or behind a triangle of `outer`, within 3 cm of
/// it), the largest height of a point of them (corners, edge middles, centre) in front of
/// `outer` (its normals blended at the nearest point). A triangle reaching out from under a
/// hem is not covered; hands and feet, which nothing covers, are left out.
fn shown_through(w: &World, inner: &str, outer: &str) -> (f32, usize) {
    shown_within(w, (inner, outer), 0.0)
}

/// [`shown_through`], counting a point less than `margin` metres behind `outer` as through
/// by what it lacks of the margin: within a millimetre, the depth buffer of a frame seen
/// from a few metres away may show the inner layer.
fn shown_within(w: &World, (inner, outer): (&str, &str), margin: f32) -> (f32, usize) {
    use drape::geometry::{closest_on_triangle, compute_normals};
    use glam::Vec3A;
    let index = |name: &str| w.meshes.iter().position(|m| m.name == name).unwrap();
    let (ki, ko) = (index(inner), index(outer));
    let (inner, outer) = (&w.meshes[ki], &w.meshes[ko]);
    let (inner_pos, outer_pos) = (w.shown(ki), w.shown(ko));
    let mut normals = vec![Vec3A::Y; outer.len()];
    compute_normals(outer_pos, &outer.triangles, &mut normals);
    let tris: Vec<([usize; 3], Vec3A)> = outer
        .triangles
        .iter()
        .map(|t| {
            let t = t.map(|v| v as usize);
            (
                t,
                (outer_pos[t[0]] + outer_pos[t[1]] + outer_pos[t[2]]) / 3.0,
            )
        })
        .collect();
    let mut worst = (0.0f32, usize::MAX);
    for (k, t) in inner.triangles.iter().enumerate() {
        if t.iter().any(|&v| inner.inv_mass[v as usize] == 0.0) {
            continue;
        }
        let [a, b, c] = t.map(|v| inner_pos[v as usize]);
        let samples = [
            a,
            b,
            c,
            (a + b) * 0.5,
            (b + c) * 0.5,
            (c + a) * 0.5,
            (a + b + c) / 3.0,
        ];
        let mut heights = [0.0f32; 7];
        for (s, q) in samples.into_iter().enumerate() {
            let mut best = (f32::INFINITY, 0.0f32);
            for &([x, y, z], centre) in &tris {
                if centre.distance_squared(q) > 0.08 * 0.08 {
                    continue;
                }
                let wt = closest_on_triangle(q, outer_pos[x], outer_pos[y], outer_pos[z]);
                let on = outer_pos[x] * wt[0] + outer_pos[y] * wt[1] + outer_pos[z] * wt[2];
                let d2 = q.distance_squared(on);
                if d2 < best.0 {
                    let n = normals[x] * wt[0] + normals[y] * wt[1] + normals[z] * wt[2];
                    best = (d2, (q - on).dot(n.normalize()));
                }
            }
            let (d2, h) = best;
            let covered = d2 < 0.03 * 0.03 && h * h > 0.6 * d2;
            if s < 3 && !covered {
                break;
            }
            heights[s] = if covered { h + margin } else { 0.0 };
            if s == 6 {
                let h = heights.iter().copied().fold(0.0f32, f32::max);
                if h > worst.0 {
                    worst = (h, k);
                }
            }
        }
    }
    worst
}

#[test]
fn no_skin_shows_through_the_blouse_in_the_walk() {
    // The blouse lies taut over the shoulders, and its triangles, larger than the skin's,
    // cut chords under the curve the skin follows: skin at the back of the left shoulder
    // came 2.1 mm through the blouse between its particles, and showed (frames 30, 90 and
    // 178). The skin is pressed behind the garments over it in every drawn frame.
    let mut s = load("default.ron");
    let mut worst = (0.0f32, 0u32, usize::MAX);
    for f in 1..=250 {
        s.world.step();
        for (inner, outer) in [("skin", "blouse"), ("pants", "blouse")] {
            let (h, k) = shown_through(&s.world, inner, outer);
            if h > worst.0 {
                worst = (h, f, k);
            }
        }
    }
    assert_eq!(
        worst.0,
        0.0,
        "{} mm at frame {}, triangle {}",
        worst.0 * 1e3,
        worst.1,
        worst.2
    );
}

#[test]
fn the_trousers_and_the_skin_stay_behind_the_blouse_in_the_squat() {
    // In the squat the trousers' triangles reach 11 cm across the hip crease, and with all
    // three corners 2 cm behind the blouse, triangle 478 came within 0.3 mm of the blouse's
    // fold into the crease at frame 61 (and showed in speckles, from frame 60). Pressed by
    // the blouse's vertices over it, every covered point of the trousers is at least 1 mm
    // behind the blouse. At the right shoulder a skin edge came 0.56 mm through a fold of
    // the blouse at its middle, its ends behind (frames 68 and 69); pressed by points along
    // the blouse's edges too, the skin is at least 0.5 mm behind.
    // The skin's triangles are the smaller, and the press keeps their corners, not their
    // middles, 2 mm behind.
    const LAYERS: [(&str, f32); 2] = [("pants", 0.001), ("skin", 0.0005)];
    let mut s = load("squat.ron");
    let mut worst = [(0.0f32, 0u32, usize::MAX); 2];
    for f in 1..=75 {
        s.world.step();
        if f < 40 {
            continue;
        }
        for (w, (inner, margin)) in worst.iter_mut().zip(LAYERS) {
            let (h, k) = shown_within(&s.world, (inner, "blouse"), margin);
            if h > w.0 {
                *w = (h, f, k);
            }
        }
    }
    for (w, (inner, margin)) in worst.iter().zip(LAYERS) {
        assert_eq!(
            w.0,
            0.0,
            "{inner}: {} mm short of {} mm behind at frame {}, triangle {}",
            w.0 * 1e3,
            margin * 1e3,
            w.1,
            w.2
        );
    }
}

#[test]
fn the_press_is_drawn_but_not_fed_back_into_the_simulation() {
    // Pressed and never pressed, the same walk, and the blouse in the wind (whose force
    // reads the blouse's normals): the simulated particles are the same bit for bit, and the
    // press moved only skin and trouser vertices as drawn, by at most its reach.
    for scene in ["default.ron", "wind.ron"] {
        pressed_and_plain_agree(scene);
    }
}

fn pressed_and_plain_agree(scene: &str) {
    let mut pressed = load(scene).world;
    let mut plain = load(scene).world;
    plain.presses.clear();
    plain.reset();
    assert!(pressed.presses.len() >= 3, "{}", pressed.presses.len());
    let mut moved = 0;
    for _ in 0..120 {
        pressed.step();
        plain.step();
        for (k, (a, b)) in pressed.meshes.iter().zip(&plain.meshes).enumerate() {
            assert_eq!(a.pos, b.pos, "{}", a.name);
            assert_eq!(a.vel, b.vel, "{}", a.name);
            assert_eq!(plain.shown(k), &b.pos[..]);
            for (i, (s, p)) in pressed.shown(k).iter().zip(&a.pos).enumerate() {
                if s != p {
                    assert!(a.name == "skin" || a.name == "pants", "{} moved", a.name);
                    let by = s.distance(*p);
                    let reach = drape::sim::press::MAX_PRESS_M * 1.5;
                    assert!(by <= reach, "{} {i} by {by}", a.name);
                    moved += 1;
                }
            }
        }
    }
    assert!(moved > 0, "the shoulders are pressed");
}
