#![allow(clippy::unwrap_used, clippy::all)]
use drape::scene;
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let mut s = scene::load_scene(&scene::FsSource, std::path::Path::new(&args[1])).unwrap();
    let w = &mut s.world;
    let mn = &args[2];
    let vs: Vec<usize> = args[3].split(',').map(|x| x.parse().unwrap()).collect();
    let frames: u64 = args[4].parse().unwrap();
    w.reset();
    let k = w.meshes.iter().position(|m| &m.name == mn).unwrap();
    let mut rn = vec![glam::Vec3A::ZERO; w.meshes[k].len()];
    drape::geometry::compute_normals(&w.meshes[k].rest, &w.meshes[k].triangles, &mut rn);
    let mut worst = vec![1.0f32; vs.len()];
    for _ in 0..frames {
        w.step();
        let m = &w.meshes[k];
        for (q, &v) in vs.iter().enumerate() {
            let b = m.bones[v][0] as usize;
            let r = glam::Mat3A::from(w.skinning[b].matrix3);
            let e = (r * rn[v]).normalize();
            worst[q] = worst[q].min(e.dot(m.normals[v]));
        }
    }
    let m = &w.meshes[k];
    for (q, &v) in vs.iter().enumerate() {
        let tris: Vec<_> = m
            .triangles
            .iter()
            .filter(|t| t.contains(&(v as u32)))
            .collect();
        println!(
            "v{v} rest {:.3?} rn {:.3?} min dot(expected,current) {:.3} tris {:?} beh {:?}",
            m.rest[v], rn[v], worst[q], tris, m.behaviour[v]
        );
    }
}
