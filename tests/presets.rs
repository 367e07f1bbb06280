//! Garment presets: the starting behaviour map a garment's `preset` gives it from where its
//! vertices sit on the body, against the shipped garments' hand-made maps, and a user's own
//! skirt (meshed at another resolution, with no map) that the preset holds up at the waist.

#![allow(clippy::unwrap_used)]

mod common;

use std::path::Path;

use drape::scene::{self, MemorySource};
use drape::sim::Behaviour;

fn src() -> MemorySource {
    common::shipped(&common::DEFAULT_SCENE_DIRS)
}

/// A shipped scene's text with one mesh's map line replaced by `with`.
fn scene_with(scene: &str, map_line: &str, with: &str) -> String {
    let text = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("assets/scenes")
            .join(scene),
    )
    .unwrap();
    assert!(text.contains(map_line), "{scene} has no `{map_line}`");
    text.replacen(map_line, with, 1)
}

fn load(text: &str, extra: &[(&str, String)]) -> scene::LoadedScene {
    let mut s = src();
    for (p, t) in extra {
        s.insert(p, t.as_bytes().to_vec());
    }
    s.insert("assets/scenes/user.ron", text.as_bytes().to_vec());
    scene::load_scene(&s, Path::new("assets/scenes/user.ron")).unwrap()
}

fn mesh<'a>(s: &'a scene::LoadedScene, name: &str) -> &'a drape::sim::ParticleMesh {
    s.world.meshes.iter().find(|m| m.name == name).unwrap()
}

const SKIRT_MAP: &str = "behaviour_map: Some(\"../characters/default/skirt.map.ron\"),";
const BLOUSE_MAP: &str = "behaviour_map: Some(\"../characters/default/blouse.map.ron\"),";

#[test]
fn the_skirt_preset_gives_the_shipped_skirt_its_hand_made_map() {
    let hand = scene::load_scene(&src(), Path::new("assets/scenes/skirt.ron")).unwrap();
    let preset = load(
        &scene_with("skirt.ron", SKIRT_MAP, "preset: Some(Skirt),"),
        &[],
    );
    let (a, b) = (mesh(&hand, "skirt"), mesh(&preset, "skirt"));
    // The waistband above the hip joints: the top three of its thirteen rings, as made.
    assert_eq!(a.requested, b.requested);
    assert_eq!(
        b.requested
            .iter()
            .filter(|&&x| x == Behaviour::Sticky)
            .count(),
        72
    );
}

#[test]
fn the_shirt_preset_holds_the_blouse_at_collar_and_shoulders() {
    let s = load(
        &scene_with("default.ron", BLOUSE_MAP, "preset: Some(Shirt),"),
        &[],
    );
    let m = mesh(&s, "blouse");
    let shoulder = s.world.body.skeleton.rest_world
        [s.world.body.skeleton.find("upperarm_l").unwrap() as usize]
        .translation
        .y;
    let mut sticky = 0;
    for (p, b) in m.rest.iter().zip(&m.requested) {
        let above = p.y >= shoulder - 0.015;
        assert_eq!(*b == Behaviour::Sticky, above, "vertex at {p}");
        sticky += usize::from(*b == Behaviour::Sticky);
    }
    // The blouse is 16 rings of 24 round the body less the two armholes' six inner vertices,
    // then two sleeves of 3 rings of 12: the three rings of the neckline and shoulders are
    // held, the fourth and the hem are free, and so are the cuffs.
    let is = |i: usize| m.requested[i] == Behaviour::Sticky;
    assert!((0..72).all(is));
    assert!(!(72..94).any(is) && !(354..378).any(is));
    assert!(!(402..414).any(is) && !(438..450).any(is));
    assert!((60..=90).contains(&sticky), "{sticky}");
    // Pants are sticky everywhere; a preset on a skin is refused at its field.
    let text = scene_with(
        "default.ron",
        "obj: \"../characters/default/pants.obj\",",
        "obj: \"../characters/default/pants.obj\", preset: Some(Pants),",
    );
    let s = load(&text, &[]);
    assert!(mesh(&s, "pants")
        .requested
        .iter()
        .all(|&b| b == Behaviour::Sticky));
    let text = scene_with(
        "default.ron",
        "obj: \"../characters/default/skin.obj\",",
        "obj: \"../characters/default/skin.obj\", preset: Some(Pants),",
    );
    let mut src = src();
    src.insert("assets/scenes/user.ron", text.as_bytes().to_vec());
    let e = scene::load_scene(&src, Path::new("assets/scenes/user.ron")).unwrap_err();
    let at = text.find("preset: Some(Pants)").unwrap();
    let line = text[..at].matches('\n').count() + 1;
    let col = at - text[..at].rfind('\n').unwrap();
    assert_eq!((e.line, e.col), (Some(line), Some(col)), "{e}");
    assert!(
        e.message
            .contains("mesh `skin` is a skin: a preset is for garments"),
        "{e}"
    );
}

#[test]
fn the_dress_preset_fits_the_bodice() {
    let s = load(
        &scene_with("default.ron", BLOUSE_MAP, "preset: Some(Dress),"),
        &[],
    );
    let m = mesh(&s, "blouse");
    let waist = s.world.body.skeleton.rest_world
        [s.world.body.skeleton.find("spine").unwrap() as usize]
        .translation
        .y;
    let rest = s.world.body.rest_ellipsoids();
    let mut sticky = 0;
    for (p, b) in m.rest.iter().zip(&m.requested) {
        let near = rest
            .iter()
            .map(|e| e.fast_distance(*p))
            .fold(f32::INFINITY, f32::min);
        assert_eq!(
            *b == Behaviour::Sticky,
            p.y >= waist && near <= 0.03,
            "vertex at {p}"
        );
        sticky += usize::from(*b == Behaviour::Sticky);
    }
    assert!(sticky > 100 && sticky < m.len(), "{sticky} of {}", m.len());
}

/// A user's skirt: a cone of `rings` × `segments` vertices from the waist (1.04 m, 0.21 m
/// across the hips) flaring to the hem (0.56 m), written as an OBJ.
fn cone_skirt(rings: usize, segments: usize) -> String {
    let mut out = String::from("# a skirt made elsewhere\n");
    for r in 0..rings {
        let t = r as f32 / (rings - 1) as f32;
        let y = 1.04 - 0.48 * t;
        let (rx, rz) = (0.205 + 0.2 * t, 0.16 + 0.2 * t);
        for s in 0..segments {
            let a = s as f32 / segments as f32 * std::f32::consts::TAU;
            out += &format!("v {} {} {}\n", rx * a.cos(), y, rz * a.sin());
        }
    }
    for r in 0..rings - 1 {
        for s in 0..segments {
            let (a, b) = (r * segments + s + 1, r * segments + (s + 1) % segments + 1);
            let (c, d) = (a + segments, b + segments);
            out += &format!("f {a} {c} {d}\nf {a} {d} {b}\n");
        }
    }
    out
}

/// Mean height above the pelvis joint of the skirt's top and bottom rows, after `frames`.
fn waist_and_hem(behaviour: &str, frames: u32) -> (f32, f32, f32) {
    let text = scene_with(
        "skirt.ron",
        "obj: \"../characters/default/skirt.obj\",",
        "obj: \"../characters/default/user_skirt.obj\",",
    )
    .replacen(SKIRT_MAP, behaviour, 1);
    let mut s = load(
        &text,
        &[(
            "assets/characters/default/user_skirt.obj",
            cone_skirt(25, 40),
        )],
    );
    let m = mesh(&s, "skirt");
    let rest_top: Vec<usize> = (0..40).collect();
    let rest_hem: Vec<usize> = (24 * 40..25 * 40).collect();
    assert_eq!(m.len(), 1000);
    for _ in 0..frames {
        s.world.step();
    }
    let m = mesh(&s, "skirt");
    let pelvis = s.world.root_position().y;
    let mean =
        |ids: &[usize]| ids.iter().map(|&i| m.pos[i].y).sum::<f32>() / ids.len() as f32 - pelvis;
    let (waist, hem) = (mean(&rest_top), mean(&rest_hem));
    let stretch = drape::soak::soak(
        &mut s.world,
        "user skirt",
        &drape::soak::SoakOptions {
            frames: 600,
            window: 600,
        },
        |_| {},
    );
    (
        waist,
        hem,
        stretch.mesh("skirt").unwrap().max_stretch as f32,
    )
}

#[test]
fn a_users_skirt_stays_at_the_waist_with_its_preset() {
    // Rest: the waist 0.04 m above the pelvis joint (1.0 m), the hem 0.44 m below.
    let (waist, hem, stretch) = waist_and_hem("preset: Some(Skirt),", 300);
    assert!((waist - 0.04).abs() < 0.03, "waist {waist}");
    assert!(hem > -0.50, "hem {hem}");
    assert!(stretch < 1.5, "stretch {stretch}");
    // Without it the whole skirt is free and slides down the legs.
    let (waist_free, _, _) = waist_and_hem("", 300);
    assert!(
        waist_free < waist - 0.1,
        "free waist {waist_free} vs {waist}"
    );
}
