//! Small procedural meshes used by the overlays.

use super::{EllipsoidDraw, LineVertex};

/// Unit UV sphere: positions (which double as normals) and CCW-outward triangles.
pub(crate) fn unit_sphere(stacks: u32, slices: u32) -> (Vec<[f32; 3]>, Vec<u16>) {
    let stacks = stacks.max(2);
    let slices = slices.max(3);
    let mut pos = Vec::with_capacity(((stacks + 1) * (slices + 1)) as usize);
    for i in 0..=stacks {
        let theta = std::f32::consts::PI * i as f32 / stacks as f32;
        for j in 0..=slices {
            let phi = std::f32::consts::TAU * j as f32 / slices as f32;
            pos.push([
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            ]);
        }
    }
    let row = slices + 1;
    let mut idx = Vec::with_capacity((stacks * slices * 6) as usize);
    for i in 0..stacks {
        for j in 0..slices {
            let a = i * row + j;
            let b = a + row;
            for tri in [[a, b, a + 1], [a + 1, b, b + 1]] {
                push_outward(&pos, tri, &mut idx);
            }
        }
    }
    (pos, idx)
}

/// Appends a triangle wound counter-clockwise when seen from outside the
/// sphere; degenerate pole triangles are dropped.
fn push_outward(pos: &[[f32; 3]], tri: [u32; 3], idx: &mut Vec<u16>) {
    let p = tri.map(|i| glam::Vec3::from(pos[i as usize]));
    let n = (p[1] - p[0]).cross(p[2] - p[0]);
    if n.length_squared() < 1e-12 {
        return;
    }
    let centroid = p[0] + p[1] + p[2];
    // Sphere sizes here stay far below u16::MAX vertices.
    let t = tri.map(|i| i as u16);
    if n.dot(centroid) > 0.0 {
        idx.extend_from_slice(&t);
    } else {
        idx.extend_from_slice(&[t[0], t[2], t[1]]);
    }
}

/// Precomputed unit circle (cos, sin) samples for the ellipsoid wireframe.
pub(crate) fn circle_table(segments: usize) -> Vec<[f32; 2]> {
    (0..=segments)
        .map(|k| {
            let a = std::f32::consts::TAU * k as f32 / segments as f32;
            [a.cos(), a.sin()]
        })
        .collect()
}

/// Three great circles (the ellipsoid's principal sections) as a line list.
pub(crate) fn push_ellipsoid_wire(
    e: &EllipsoidDraw,
    circle: &[[f32; 2]],
    color: [f32; 4],
    out: &mut Vec<LineVertex>,
) {
    let planes = [
        (e.axes.x_axis, e.axes.y_axis),
        (e.axes.y_axis, e.axes.z_axis),
        (e.axes.z_axis, e.axes.x_axis),
    ];
    for (u, v) in planes {
        for w in circle.windows(2) {
            for cs in w {
                let p = e.center + u * cs[0] + v * cs[1];
                out.push(LineVertex {
                    position: p.to_array(),
                    color,
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_is_closed_and_outward() {
        let (pos, idx) = unit_sphere(8, 12);
        assert_eq!(idx.len() % 3, 0);
        for t in idx.chunks(3) {
            let p = [0, 1, 2].map(|k| glam::Vec3::from(pos[t[k] as usize]));
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            assert!(n.dot(p[0] + p[1] + p[2]) > 0.0);
        }
        for p in &pos {
            assert!((glam::Vec3::from(*p).length() - 1.0).abs() < 1e-5);
        }
    }

    #[test]
    fn wire_has_three_circles() {
        let circle = circle_table(16);
        let e = EllipsoidDraw {
            center: glam::Vec3::Y,
            axes: glam::Mat3::from_diagonal(glam::Vec3::new(1.0, 2.0, 3.0)),
        };
        let mut out = Vec::new();
        push_ellipsoid_wire(&e, &circle, [1.0; 4], &mut out);
        assert_eq!(out.len(), 3 * 16 * 2);
    }
}
