//! OBJ meshes through obj-rs, checked and turned into [`TriMesh`]es.

use std::path::Path;

use glam::{Vec2, Vec3};
use obj::raw::object::Polygon;

use super::error::LoadError;
use crate::geometry::TriMesh;

/// Parses OBJ text. Polygons are fan-triangulated; groups (`g`) become triangle groups.
pub fn parse_obj(path: &Path, text: &str) -> Result<TriMesh, LoadError> {
    // obj-rs reports what failed but not where, so locate bad lines ourselves first.
    prescan(path, text)?;
    let raw = obj::raw::parse_obj(text.as_bytes())
        .map_err(|e| LoadError::file(path, format!("not a valid OBJ file: {e}")))?;
    if raw.positions.is_empty() {
        return Err(LoadError::file(
            path,
            "no vertices: expected `v x y z` lines",
        ));
    }
    let positions: Vec<Vec3> = raw
        .positions
        .iter()
        .map(|&(x, y, z, _)| Vec3::new(x, y, z))
        .collect();
    if let Some(bad) = positions.iter().position(|p| !p.is_finite()) {
        let line = nth_line_starting(text, "v ", bad).unwrap_or(0);
        return Err(LoadError::at(path, line, None, format!("vertex {} is not finite (NaN or infinity): expected three finite coordinates in metres", bad + 1)));
    }
    let n = positions.len();
    let mut uvs = vec![Vec2::ZERO; n];
    let mut has_uv = false;
    let mut triangles = Vec::new();
    let mut poly_first_tri = Vec::with_capacity(raw.polygons.len() + 1);
    for (pi, poly) in raw.polygons.iter().enumerate() {
        poly_first_tri.push(triangles.len() as u32);
        let idx: Vec<usize> = match poly {
            Polygon::P(v) => v.clone(),
            Polygon::PT(v) => {
                for &(p, t) in v {
                    if let (Some(uv), Some(slot)) = (raw.tex_coords.get(t), uvs.get_mut(p)) {
                        *slot = Vec2::new(uv.0, uv.1);
                        has_uv = true;
                    }
                }
                v.iter().map(|&(p, _)| p).collect()
            }
            Polygon::PN(v) => v.iter().map(|&(p, _)| p).collect(),
            Polygon::PTN(v) => {
                for &(p, t, _) in v {
                    if let (Some(uv), Some(slot)) = (raw.tex_coords.get(t), uvs.get_mut(p)) {
                        *slot = Vec2::new(uv.0, uv.1);
                        has_uv = true;
                    }
                }
                v.iter().map(|&(p, _, _)| p).collect()
            }
        };
        let line = nth_line_starting(text, "f ", pi).unwrap_or(0);
        if idx.len() < 3 {
            return Err(LoadError::at(
                path,
                line,
                None,
                "face with fewer than three vertices",
            ));
        }
        if let Some(&bad) = idx.iter().find(|&&i| i >= n) {
            return Err(LoadError::at(
                path,
                line,
                None,
                format!(
                    "face refers to vertex {} but the file has {n} vertices",
                    bad + 1
                ),
            ));
        }
        for k in 1..idx.len() - 1 {
            let t = [idx[0] as u32, idx[k] as u32, idx[k + 1] as u32];
            if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                return Err(LoadError::at(
                    path,
                    line,
                    None,
                    "degenerate face: a vertex appears twice",
                ));
            }
            triangles.push(t);
        }
    }
    poly_first_tri.push(triangles.len() as u32);
    if triangles.is_empty() {
        return Err(LoadError::file(path, "no faces: expected `f a b c` lines"));
    }
    let mut groups: Vec<(String, Vec<u32>)> = raw
        .groups
        .iter()
        .filter(|(name, _)| name.as_str() != "default")
        .map(|(name, g)| {
            let mut tris = Vec::new();
            for r in &g.polygons {
                for p in r.start..r.end.min(raw.polygons.len()) {
                    tris.extend(poly_first_tri[p]..poly_first_tri[p + 1]);
                }
            }
            (name.clone(), tris)
        })
        .filter(|(_, t)| !t.is_empty())
        .collect();
    // Deterministic order regardless of the parser's hash map.
    groups.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(TriMesh {
        positions,
        uvs: if has_uv { uvs } else { Vec::new() },
        triangles,
        groups,
    })
}

/// Checks every `v`, `vt`, `vn` and `f` line's shape, so a malformed line is reported by number.
fn prescan(path: &Path, text: &str) -> Result<(), LoadError> {
    let vertices = text
        .lines()
        .filter(|l| l.trim_start().starts_with("v "))
        .count() as i64;
    for (k, line) in text.lines().enumerate() {
        let line_no = k + 1;
        let mut it = line.split_whitespace();
        let Some(tag) = it.next() else { continue };
        let rest: Vec<&str> = it.collect();
        let (min, what) = match tag {
            "v" => (3, "`v x y z` with three numbers"),
            "vt" => (1, "`vt u v` with numbers"),
            "vn" => (3, "`vn x y z` with three numbers"),
            "f" => {
                if rest.len() < 3 {
                    return Err(LoadError::at(
                        path,
                        line_no,
                        None,
                        "expected `f` with at least three vertex references",
                    ));
                }
                for r in &rest {
                    for part in r.split('/') {
                        if !part.is_empty() && part.parse::<i64>().is_err() {
                            return Err(LoadError::at(path, line_no, None, format!("bad vertex reference `{r}`: expected v, v/vt, v//vn or v/vt/vn with integers")));
                        }
                    }
                    match r.split('/').next().and_then(|p| p.parse::<i64>().ok()) {
                        Some(0) => {
                            return Err(LoadError::at(
                                path,
                                line_no,
                                None,
                                "vertex index 0: OBJ indices start at 1",
                            ))
                        }
                        Some(i) if i > vertices || -i > vertices => {
                            return Err(LoadError::at(path, line_no, None, format!("face refers to vertex {i} but the file has {vertices} vertices")));
                        }
                        _ => {}
                    }
                }
                continue;
            }
            _ => continue,
        };
        if rest.len() < min {
            return Err(LoadError::at(
                path,
                line_no,
                None,
                format!("expected {what}"),
            ));
        }
        for r in &rest {
            if r.parse::<f32>().is_err() {
                return Err(LoadError::at(
                    path,
                    line_no,
                    None,
                    format!("`{r}` is not a number: expected {what}"),
                ));
            }
        }
    }
    Ok(())
}

/// 1-based line number of the `n`-th (0-based) line starting with `prefix`.
fn nth_line_starting(text: &str, prefix: &str, n: usize) -> Option<usize> {
    text.lines()
        .enumerate()
        .filter(|(_, l)| l.trim_start().starts_with(prefix))
        .nth(n)
        .map(|(k, _)| k + 1)
}

/// Writes a triangle mesh as OBJ text with groups, UVs and normals.
pub fn write_obj(mesh: &TriMesh, normals: &[Vec3], header: &str) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    for l in header.lines() {
        let _ = writeln!(s, "# {l}");
    }
    for p in &mesh.positions {
        let _ = writeln!(s, "v {:.5} {:.5} {:.5}", p.x, p.y, p.z);
    }
    for uv in &mesh.uvs {
        let _ = writeln!(s, "vt {:.5} {:.5}", uv.x, uv.y);
    }
    for n in normals {
        let _ = writeln!(s, "vn {:.4} {:.4} {:.4}", n.x, n.y, n.z);
    }
    let has_uv = !mesh.uvs.is_empty();
    let has_n = !normals.is_empty();
    let face = |s: &mut String, t: &[u32; 3]| {
        let _ = write!(s, "f");
        for &i in t {
            let i = i + 1;
            let _ = match (has_uv, has_n) {
                (true, true) => write!(s, " {i}/{i}/{i}"),
                (true, false) => write!(s, " {i}/{i}"),
                (false, true) => write!(s, " {i}//{i}"),
                (false, false) => write!(s, " {i}"),
            };
        }
        let _ = writeln!(s);
    };
    let mut grouped = vec![false; mesh.triangles.len()];
    for (name, tris) in &mesh.groups {
        let _ = writeln!(s, "g {name}");
        for &t in tris {
            grouped[t as usize] = true;
            face(&mut s, &mesh.triangles[t as usize]);
        }
    }
    let rest: Vec<usize> = (0..mesh.triangles.len()).filter(|&t| !grouped[t]).collect();
    if !rest.is_empty() {
        let _ = writeln!(s, "g default");
        for t in rest {
            face(&mut s, &mesh.triangles[t]);
        }
    }
    s
}
