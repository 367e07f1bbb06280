//! The README's scene format example loads as written.

#![allow(clippy::unwrap_used)]

use std::path::Path;

mod common;

use drape::scene;

#[test]
fn readme_scene_example_loads() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let section = &readme[readme.find("## Scene format reference").unwrap()..];
    let start = section.find("```ron\n").unwrap() + "```ron\n".len();
    let example = &section[start..start + section[start..].find("```").unwrap()];
    let mut src = common::shipped(&common::DEFAULT_SCENE_DIRS);
    src.insert("assets/scenes/example.ron", example);
    let loaded = scene::load_scene(&src, Path::new("assets/scenes/example.ron"))
        .unwrap_or_else(|e| panic!("the README example does not load: {e}"));
    let shipped = scene::load_scene(&src, Path::new("assets/scenes/default.ron")).unwrap();
    // The example is the default scene: the same meshes with the same parameters.
    let names: Vec<&str> = loaded
        .world
        .meshes
        .iter()
        .map(|m| m.name.as_str())
        .collect();
    assert_eq!(names, ["skin", "pants", "blouse"]);
    for (a, b) in loaded.world.meshes.iter().zip(&shipped.world.meshes) {
        assert_eq!(a.len(), b.len());
        assert_eq!(a.behaviour_counts(), b.behaviour_counts());
        let (pa, pb) = (&a.params, &b.params);
        assert!(
            (pa.drag - pb.drag).abs() < 1e-5,
            "{}: {} vs {}",
            a.name,
            pa.drag,
            pb.drag
        );
        assert_eq!(
            (
                pa.stiffness,
                pa.damping,
                pa.collision_offset,
                pa.max_stretch
            ),
            (
                pb.stiffness,
                pb.damping,
                pb.collision_offset,
                pb.max_stretch
            )
        );
    }
    assert_eq!(
        loaded.world.solver.integrator,
        shipped.world.solver.integrator
    );
}
