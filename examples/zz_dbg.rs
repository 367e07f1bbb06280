use glam::Vec3A;
fn lap(pos: &[Vec3A], edges: &[[u32;2]]) -> f32 {
    let n = pos.len(); let mut sum = vec![Vec3A::ZERO; n]; let mut c = vec![0f32; n];
    for &[a,b] in edges { sum[a as usize] += pos[b as usize]; sum[b as usize] += pos[a as usize]; c[a as usize]+=1.0; c[b as usize]+=1.0; }
    (0..n).map(|i| (pos[i] - sum[i]/c[i].max(1.0)).length()).sum::<f32>() / n as f32
}
fn main() {
    for scene in ["assets/scenes/face.ron", "/tmp/face_neutral.ron"] {
    let s = drape::scene::load_scene(&drape::scene::FsSource, std::path::Path::new(scene)).unwrap();
    let f = s.world.face.as_ref().unwrap();
    let e = &f.sim.springs[..f.sim.edge_springs];
    let generic: Vec<Vec3A> = s.face.as_ref().unwrap().model.positions.iter().map(|&p| p.into()).collect();
    println!("{scene}: fit {:?}", f.sim.fit);
    println!(" lap generic {:.5} rest {:.5}", lap(&generic, e), lap(&f.sim.rest, e));
    let mut sim = f.sim.clone();
    for k in 0..120 { sim.step(); if k % 30 == 0 { println!("  step {k} lap {:.5}", lap(&sim.pos, e)); } }
    let mut sim2 = f.sim.clone(); sim2.params.muscle_scale = 0.0;
    }
}
