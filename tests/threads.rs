#![allow(clippy::unwrap_used)]
//! Threads never change a result: the default scene (skin, trousers, blouse), the talking
//! face and a crowd stepped whole on one thread, and split in chunks on 1, 2 and 4 threads,
//! give every particle's position and velocity to the bit. Chunks are made small here so
//! every mesh of the character is split (the viewer splits only meshes of thousands of
//! particles).

use std::path::Path;

use drape::scene::{self, FsSource};

fn load(name: &str) -> scene::LoadedScene {
    scene::load_scene(
        &FsSource,
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("assets/scenes")
            .join(name),
    )
    .unwrap()
}

/// Every particle's position and velocity bits, the face's and a crowd's, after `frames`
/// frames.
fn run(name: &str, threads: usize, min_chunk: usize, frames: u32) -> Vec<u32> {
    let mut s = load(name);
    s.world.set_threads(threads);
    s.world.workers.min_chunk = min_chunk;
    assert_eq!(s.world.workers.threads(), threads);
    for _ in 0..frames {
        s.world.step();
    }
    let mut bits = Vec::new();
    for m in &s.world.meshes {
        for v in m.pos.iter().chain(&m.vel) {
            bits.extend(v.to_array().map(f32::to_bits));
        }
    }
    if let Some(f) = &s.world.face {
        for v in &f.sim.pos {
            bits.extend(v.to_array().map(f32::to_bits));
        }
    }
    for w in &s.world.crowd {
        for m in &w.meshes {
            for v in m.pos.iter().chain(&m.vel) {
                bits.extend(v.to_array().map(f32::to_bits));
            }
        }
    }
    bits
}

/// A `min_chunk` no mesh reaches: every mesh in one piece, the spring pass's scatter.
const WHOLE: usize = usize::MAX / 4;

fn first_difference(a: &[u32], b: &[u32]) -> Option<usize> {
    a.iter().zip(b).position(|(x, y)| x != y)
}

#[test]
fn the_default_scene_is_bit_identical_on_1_2_and_4_threads() {
    let one = run("default.ron", 1, WHOLE, 90);
    assert!(!one.is_empty());
    for threads in [1, 2, 4] {
        let many = run("default.ron", threads, 64, 90);
        assert_eq!(one.len(), many.len());
        assert_eq!(
            first_difference(&one, &many),
            None,
            "{threads} threads differ from one"
        );
    }
}

#[test]
fn the_complete_character_with_its_face_is_bit_identical_on_1_2_and_4_threads() {
    let one = run("complete.ron", 1, WHOLE, 60);
    for threads in [1, 2, 4] {
        let many = run("complete.ron", threads, 64, 60);
        assert_eq!(
            first_difference(&one, &many),
            None,
            "{threads} threads differ from one"
        );
    }
}

#[test]
fn the_crowd_is_bit_identical_on_1_2_and_4_threads() {
    let one = run("crowd.ron", 1, WHOLE, 20);
    // 25 simulations of the character: 100 members, four to a starting time.
    assert_eq!(one.len(), 25 * (1927 + 447 + 450) * 6);
    for threads in [1, 2, 4] {
        let many = run("crowd.ron", threads, 64, 20);
        assert_eq!(
            first_difference(&one, &many),
            None,
            "{threads} threads differ from one"
        );
    }
}
