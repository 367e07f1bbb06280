//! The shipped squat: a deep knee and hip bend with the feet planted and the arms over the
//! head, starting from the standing idle pose and looping without a jump.

#![allow(clippy::unwrap_used)]

mod common;

use drape::sim::World;
use glam::Vec3A;

/// Joint positions of the pose at clip time `t`.
fn positions(world: &mut World, t: f64) -> Vec<Vec3A> {
    world.pose(t);
    world.joint_world().iter().map(|m| m.translation).collect()
}

fn joint(world: &World, name: &str) -> usize {
    world
        .body
        .skeleton
        .find(name)
        .unwrap_or_else(|| panic!("no joint {name}")) as usize
}

fn angle_deg(a: Vec3A, b: Vec3A) -> f32 {
    a.angle_between(b).to_degrees()
}

/// Angles of one side at clip time `t`, in degrees.
struct Side {
    /// Between the thigh (hip → knee) and the calf (knee → ankle): 0 with the leg straight.
    knee: f32,
    /// Between the thigh and the pelvis's own down axis: 0 standing.
    hip: f32,
    /// Between the thigh and the world's down axis.
    thigh_from_vertical: f32,
    /// Between the shin (ankle → knee) and the world's up axis: the ankle's dorsiflexion.
    shin_lean: f32,
    /// Between the upper arm (shoulder → elbow) and the world's down axis: 0 hanging.
    arm_raise: f32,
    /// Between the foot's own up axis and the world's: 0 with the sole level.
    foot_tilt: f32,
}

fn side(world: &mut World, t: f64, s: &str) -> Side {
    let p = positions(world, t);
    let j = |n: &str| joint(world, &format!("{n}_{s}"));
    let (hip, knee, ankle) = (p[j("thigh")], p[j("calf")], p[j("foot")]);
    let (shoulder, elbow) = (p[j("upperarm")], p[j("forearm")]);
    let pelvis = world.joint_world()[joint(world, "pelvis")].matrix3;
    let foot = world.joint_world()[j("foot")].matrix3;
    Side {
        knee: angle_deg(knee - hip, ankle - knee),
        hip: angle_deg(knee - hip, -pelvis.y_axis),
        thigh_from_vertical: angle_deg(knee - hip, -Vec3A::Y),
        shin_lean: angle_deg(knee - ankle, Vec3A::Y),
        arm_raise: angle_deg(elbow - shoulder, -Vec3A::Y),
        foot_tilt: angle_deg(foot.y_axis, Vec3A::Y),
    }
}

/// Clip time of the deepest point: the lowest pelvis over one loop, sampled at 60 Hz.
fn deepest(world: &mut World, period: f64) -> f64 {
    let pelvis = joint(world, "pelvis");
    let n = (period * 60.0).round() as usize;
    (0..n)
        .map(|k| k as f64 / 60.0)
        .min_by(|&a, &b| {
            let ya = positions(world, a)[pelvis].y;
            let yb = positions(world, b)[pelvis].y;
            ya.total_cmp(&yb)
        })
        .unwrap()
}

#[test]
fn squat_bends_knees_and_hips_deeply_with_feet_planted_and_arms_overhead() {
    let mut s = common::load_scene("squat.ron");
    assert_eq!(s.file.name, "Squat in trousers and blouse");
    let w = &mut s.world;
    assert!(w.clip.looping);
    let period = f64::from(w.clip.duration());
    assert!((period - 4.0).abs() < 1e-3, "period {period}");
    let bottom = deepest(w, period);
    assert!(
        (1.8..=2.3).contains(&bottom),
        "deepest at {bottom} s, not in the hold"
    );
    let head = joint(w, "head");
    let pelvis = joint(w, "pelvis");
    let stand = positions(w, 0.0);
    let low = positions(w, bottom);
    for s in ["l", "r"] {
        let a = side(w, bottom, s);
        assert!(a.knee >= 110.0, "{s}: knee {}°", a.knee);
        assert!(a.hip >= 95.0, "{s}: hip {}°", a.hip);
        assert!(a.shin_lean >= 20.0, "{s}: shin lean {}°", a.shin_lean);
        assert!(a.arm_raise >= 150.0, "{s}: arm raised {}°", a.arm_raise);
        assert!(a.foot_tilt < 2.0, "{s}: foot tilted {}°", a.foot_tilt);
        println!(
            "{s} at {bottom:.3} s: knee {:.1}°, hip {:.1}° (thigh {:.1}° from vertical), \
             shin lean {:.1}°, upper arm {:.1}° from hanging, foot tilt {:.2}°",
            a.knee, a.hip, a.thigh_from_vertical, a.shin_lean, a.arm_raise, a.foot_tilt
        );
        let hand = joint(w, &format!("hand_{s}"));
        assert!(
            low[hand].y > low[head].y + 0.1,
            "{s}: wrist at {} m, head joint at {} m",
            low[hand].y,
            low[head].y
        );
    }
    let drop = stand[pelvis].y - low[pelvis].y;
    assert!(drop > 0.35, "the pelvis drops only {drop} m");
    println!(
        "pelvis {:.3} m → {:.3} m, head joint {:.3} m, wrists {:.3} / {:.3} m",
        stand[pelvis].y,
        low[pelvis].y,
        low[head].y,
        low[joint(w, "hand_l")].y,
        low[joint(w, "hand_r")].y
    );
}

#[test]
fn squat_feet_stay_planted_through_the_loop() {
    let mut s = common::load_scene("squat.ron");
    let w = &mut s.world;
    let period = f64::from(w.clip.duration());
    let feet = [joint(w, "foot_l"), joint(w, "foot_r")];
    let stand = positions(w, 0.0);
    let mut worst = 0.0f32;
    // Between keys too: 240 samples a loop against 120 keys.
    for k in 0..=240 {
        let t = period * k as f64 / 240.0;
        let p = positions(w, t);
        for &f in &feet {
            worst = worst.max(p[f].distance(stand[f]));
        }
        for s in ["l", "r"] {
            let tilt = side(w, t, s).foot_tilt;
            assert!(tilt < 2.0, "{s}: foot tilted {tilt}° at {t} s");
        }
    }
    assert!(
        worst < 0.02,
        "an ankle moves {worst} m from where it stands"
    );
    println!(
        "ankles move at most {:.2} mm from where they stand",
        worst * 1e3
    );
    for &f in &feet {
        assert!(
            (stand[f].y - 0.09).abs() < 0.01,
            "ankle at {} m",
            stand[f].y
        );
    }
}

#[test]
fn squat_starts_from_the_standing_idle_pose_and_loops_smoothly() {
    let mut s = common::load_scene("squat.ron");
    let w = &mut s.world;
    let period = f64::from(w.clip.duration());
    for s in ["l", "r"] {
        let a = side(w, 0.0, s);
        assert!(
            a.knee < 2.0 && a.hip < 2.0,
            "{s}: knee {}°, hip {}°",
            a.knee,
            a.hip
        );
        assert!(a.arm_raise < 45.0, "{s}: arm raised {}°", a.arm_raise);
    }
    // The idle clip (played by the wind scene) at its start: every joint within a centimetre.
    let mut idle = common::load_scene("wind.ron");
    assert!(idle.file.motion.clip.ends_with("idle.ron"));
    let a = positions(w, 0.0);
    let b = positions(&mut idle.world, 0.0);
    for (k, (pa, pb)) in a.iter().zip(&b).enumerate() {
        let d = pa.distance(*pb);
        assert!(
            d < 0.01,
            "{}: {d} m from the idle pose",
            w.body.skeleton.names[k]
        );
    }
    // Across the loop point the pose is the same and still: no jump, no velocity step.
    let h = 1.0 / 60.0;
    let before = positions(w, period - h);
    let end = positions(w, period - 1e-6);
    let start = positions(w, 0.0);
    let after = positions(w, h);
    for k in 0..start.len() {
        let name = &w.body.skeleton.names[k];
        assert!(end[k].distance(start[k]) < 1e-3, "{name} jumps at the loop");
        let v_in = end[k].distance(before[k]) / h as f32;
        let v_out = after[k].distance(start[k]) / h as f32;
        assert!(v_in < 0.01 && v_out < 0.01, "{name}: {v_in} / {v_out} m/s");
    }
    // And nowhere in the loop does a joint jump between 60 Hz samples.
    let mut prev = positions(w, 0.0);
    let mut fastest = 0.0f32;
    for k in 1..=240 {
        let p = positions(w, period * k as f64 / 240.0);
        for (a, b) in p.iter().zip(&prev) {
            fastest = fastest.max(a.distance(*b) * 60.0);
        }
        prev = p;
    }
    assert!(fastest < 3.0, "a joint moves at {fastest} m/s");
    println!("fastest joint {fastest:.2} m/s");
}
