//! OBJ meshes, parsed in one pass with the line and column of every problem, and turned into
//! [`TriMesh`]es.
//!
//! Drape reads the polygonal subset of Wavefront OBJ that modelling and scanning tools write:
//! `v` (with an optional `w` or vertex colour), `vt`, `vn`, `f`/`fo` with `v`, `v/vt`, `v//vn`
//! or `v/vt/vn` references (negative references count back from the last vertex), `g`
//! (a face may belong to several groups), `o` (an object starts a group of its name until the
//! next `g`), `l` and `p` (ignored: no surface), `s`, `usemtl`, `mtllib`, `mg` and `vp`
//! (ignored), comments and `\` line continuations. Free-form geometry (`curv`, `surf`, …) and
//! unknown statements are errors at their line. The parser is linear in the file's size, and
//! every count is bounded by [`crate::range::MAX_VERTICES`] before it grows.

use std::path::Path;

use glam::{Vec2, Vec3};

use super::error::LoadError;
use crate::geometry::TriMesh;
use crate::range::{Limit, MAX_VERTICES, OBJ_COORD, OBJ_UV};

/// The most triangles one OBJ may produce.
pub const MAX_TRIANGLES: usize = 4 * MAX_VERTICES;
/// The most corners one polygon may have.
pub const MAX_POLYGON_CORNERS: usize = 256;
/// The most groups one OBJ may name.
pub const MAX_GROUPS: usize = 4096;

/// Statements of free-form geometry, which Drape cannot turn into particles.
const FREE_FORM: &[&str] = &[
    "cstype",
    "deg",
    "bmat",
    "step",
    "curv",
    "curv2",
    "surf",
    "parm",
    "trim",
    "hole",
    "scrv",
    "sp",
    "end",
    "con",
    "bevel",
    "c_interp",
    "d_interp",
    "lod",
    "shadow_obj",
    "trace_obj",
    "ctech",
    "stech",
];

/// Statements that carry nothing Drape uses.
const IGNORED: &[&str] = &[
    "s", "usemtl", "mtllib", "mg", "vp", "l", "p", "maplib", "usemap",
];

struct Parser<'a> {
    path: &'a Path,
    positions: Vec<Vec3>,
    tex: Vec<Vec2>,
    normals: usize,
    /// Per triangle corner: the vertex index (resolved) and the texture index (or u32::MAX).
    corners: Vec<[u32; 2]>,
    /// Line of each triangle, for errors found once every vertex is known.
    tri_lines: Vec<u32>,
    /// Group names and their triangles.
    groups: Vec<(String, Vec<u32>)>,
    /// Indices into `groups` that new faces join.
    current: Vec<u32>,
    poly: Vec<[i64; 2]>,
    /// For a statement continued over several lines: (first column in the joined text,
    /// physical line) of each piece.
    cont: Vec<(usize, usize)>,
}

impl<'a> Parser<'a> {
    fn err(&self, line: usize, col: usize, msg: impl Into<String>) -> LoadError {
        // In a continued statement, a column counts along the joined text: map it back to
        // the physical line it is on.
        if let Some(&(start, phys)) = self.cont.iter().rev().find(|(start, _)| *start <= col) {
            return LoadError::at(self.path, phys, Some(col - start + 1), msg);
        }
        LoadError::at(self.path, line, Some(col), msg)
    }

    fn number(&self, tok: (usize, &str), line: usize, limit: &Limit) -> Result<f32, LoadError> {
        let (col, t) = tok;
        let v: f32 = t.parse().map_err(|_| {
            self.err(
                line,
                col,
                format!("`{t}` is not a number: expected {}", limit.what),
            )
        })?;
        limit.check(v as f64).map_err(|e| self.err(line, col, e))?;
        Ok(v)
    }

    fn set_groups(&mut self, names: &[(usize, &str)], line: usize) -> Result<(), LoadError> {
        self.current.clear();
        for &(col, name) in names {
            if name == "default" {
                continue;
            }
            let k = match self.groups.iter().position(|(n, _)| n == name) {
                Some(k) => k,
                None => {
                    if self.groups.len() >= MAX_GROUPS {
                        return Err(self.err(
                            line,
                            col,
                            format!("more than {MAX_GROUPS} groups: expected fewer group names"),
                        ));
                    }
                    self.groups.push((name.to_string(), Vec::new()));
                    self.groups.len() - 1
                }
            };
            if !self.current.contains(&(k as u32)) {
                self.current.push(k as u32);
            }
        }
        Ok(())
    }

    fn face(&mut self, refs: &[(usize, &str)], line: usize) -> Result<(), LoadError> {
        if refs.len() < 3 {
            return Err(self.err(
                line,
                1,
                "expected `f` with at least three vertex references",
            ));
        }
        if refs.len() > MAX_POLYGON_CORNERS {
            return Err(self.err(
                line,
                1,
                format!(
                    "polygon with {} corners: expected at most {MAX_POLYGON_CORNERS}",
                    refs.len()
                ),
            ));
        }
        self.poly.clear();
        for &(col, r) in refs {
            let mut parts = r.split('/');
            let bad = || {
                self.err(
                    line,
                    col,
                    format!("bad vertex reference `{r}`: expected v, v/vt, v//vn or v/vt/vn with integers"),
                )
            };
            let v = parts.next().unwrap_or("");
            let t = parts.next().unwrap_or("");
            let n = parts.next().unwrap_or("");
            if parts.next().is_some() || v.is_empty() {
                return Err(bad());
            }
            let v: i64 = v.parse().map_err(|_| bad())?;
            let t: i64 = if t.is_empty() {
                0
            } else {
                t.parse().map_err(|_| bad())?
            };
            if !n.is_empty() {
                let n: i64 = n.parse().map_err(|_| bad())?;
                if n == 0 || (n > 0 && n as u64 > self.normals as u64 + MAX_VERTICES as u64) {
                    return Err(self.err(
                        line,
                        col,
                        format!("normal index {n}: expected an index of a `vn` line"),
                    ));
                }
            }
            let resolve = |i: i64, count: usize, what: &str| -> Result<i64, LoadError> {
                if i == 0 {
                    return Err(self.err(
                        line,
                        col,
                        format!("{what} index 0: OBJ indices start at 1"),
                    ));
                }
                if i < 0 {
                    // Relative: -1 is the last one defined so far.
                    let k = count as i64 + i;
                    if k < 0 {
                        return Err(self.err(
                            line,
                            col,
                            format!("{what} index {i} reaches before the first {what} ({count} defined so far)"),
                        ));
                    }
                    return Ok(k);
                }
                if i as u64 > MAX_VERTICES as u64 {
                    return Err(self.err(
                        line,
                        col,
                        format!("{what} index {i}: expected at most {MAX_VERTICES}"),
                    ));
                }
                Ok(i - 1)
            };
            let vi = resolve(v, self.positions.len(), "vertex")?;
            let ti = if t == 0 {
                -1
            } else {
                resolve(t, self.tex.len(), "texture")?
            };
            self.poly.push([vi, ti]);
        }
        let corners = self.poly.len();
        for k in 1..corners - 1 {
            if self.tri_lines.len() >= MAX_TRIANGLES {
                return Err(self.err(line, 1, format!("more than {MAX_TRIANGLES} triangles")));
            }
            let tri = self.tri_lines.len() as u32;
            for c in [0, k, k + 1] {
                let [v, t] = self.poly[c];
                self.corners
                    .push([v as u32, if t < 0 { u32::MAX } else { t as u32 }]);
            }
            self.tri_lines.push(line as u32);
            for &g in &self.current {
                self.groups[g as usize].1.push(tri);
            }
        }
        Ok(())
    }
}

/// Splits a line into whitespace-separated tokens with their 1-based columns.
fn tokens(line: &str) -> impl Iterator<Item = (usize, &str)> {
    let mut col = 0usize;
    let mut rest = line;
    std::iter::from_fn(move || {
        let skip = rest.len() - rest.trim_start().len();
        col += rest[..skip].chars().count();
        rest = &rest[skip..];
        if rest.is_empty() {
            return None;
        }
        let len = rest.find(char::is_whitespace).unwrap_or(rest.len());
        let tok = &rest[..len];
        let at = col + 1;
        col += tok.chars().count();
        rest = &rest[len..];
        Some((at, tok))
    })
}

/// Parses OBJ text. Polygons are fan-triangulated; groups (`g`, or `o` before any `g`)
/// become triangle groups, sorted by name.
pub fn parse_obj(path: &Path, text: &str) -> Result<TriMesh, LoadError> {
    let mut p = Parser {
        path,
        positions: Vec::new(),
        tex: Vec::new(),
        normals: 0,
        corners: Vec::new(),
        tri_lines: Vec::new(),
        groups: Vec::new(),
        current: Vec::new(),
        poly: Vec::new(),
        cont: Vec::new(),
    };
    let mut lines = text.split('\n').enumerate();
    while let Some((k, raw)) = lines.next() {
        let mut joined = String::new();
        let line_no = k + 1;
        let mut line = raw.strip_suffix('\r').unwrap_or(raw);
        // A trailing backslash continues the statement on the next line. The backslash
        // becomes a space, so every character keeps its column within its own line.
        p.cont.clear();
        if line.ends_with('\\') {
            joined.push_str(&line[..line.len() - 1]);
            joined.push(' ');
            p.cont.push((1, line_no));
            for (k, next) in lines.by_ref() {
                let next = next.strip_suffix('\r').unwrap_or(next);
                p.cont.push((joined.chars().count() + 1, k + 1));
                match next.strip_suffix('\\') {
                    Some(more) => {
                        joined.push_str(more);
                        joined.push(' ');
                    }
                    None => {
                        joined.push_str(next);
                        break;
                    }
                }
            }
            line = joined.as_str();
        }
        let line = match line.find('#') {
            Some(c) => &line[..c],
            None => line,
        };
        let toks: Vec<(usize, &str)> = tokens(line).collect();
        let Some(&(_, tag)) = toks.first() else {
            continue;
        };
        let args = &toks[1..];
        match tag {
            "v" => {
                if !matches!(args.len(), 3 | 4 | 6 | 7) {
                    return Err(p.err(
                        line_no,
                        1,
                        format!("`v` with {} numbers: expected `v x y z` (optionally w, or r g b)", args.len()),
                    ));
                }
                if p.positions.len() >= MAX_VERTICES {
                    return Err(p.err(line_no, 1, format!("more than {MAX_VERTICES} vertices")));
                }
                let x = p.number(args[0], line_no, &OBJ_COORD)?;
                let y = p.number(args[1], line_no, &OBJ_COORD)?;
                let z = p.number(args[2], line_no, &OBJ_COORD)?;
                for &a in &args[3..] {
                    p.number(a, line_no, &OBJ_UV)?;
                }
                p.positions.push(Vec3::new(x, y, z));
            }
            "vt" => {
                if !(1..=3).contains(&args.len()) {
                    return Err(p.err(line_no, 1, format!("`vt` with {} numbers: expected `vt u v`", args.len())));
                }
                if p.tex.len() >= MAX_VERTICES {
                    return Err(p.err(line_no, 1, format!("more than {MAX_VERTICES} texture coordinates")));
                }
                let u = p.number(args[0], line_no, &OBJ_UV)?;
                let v = match args.get(1) {
                    Some(&a) => p.number(a, line_no, &OBJ_UV)?,
                    None => 0.0,
                };
                if let Some(&a) = args.get(2) {
                    p.number(a, line_no, &OBJ_UV)?;
                }
                p.tex.push(Vec2::new(u, v));
            }
            "vn" => {
                if args.len() != 3 {
                    return Err(p.err(line_no, 1, format!("`vn` with {} numbers: expected `vn x y z`", args.len())));
                }
                for &a in args {
                    p.number(a, line_no, &OBJ_UV)?;
                }
                p.normals += 1;
            }
            "f" | "fo" => p.face(args, line_no)?,
            "g" => p.set_groups(args, line_no)?,
            "o" => {
                // An object name groups its faces until a `g` says otherwise.
                let name = line.trim_start()[1..].trim();
                if !name.is_empty() {
                    let col = args.first().map_or(1, |a| a.0);
                    p.set_groups(&[(col, name)], line_no)?;
                }
            }
            t if IGNORED.contains(&t) => {}
            t if FREE_FORM.contains(&t) => {
                return Err(p.err(
                    line_no,
                    1,
                    format!("`{t}`: free-form curves and surfaces are not supported: expected polygons (`f`)"),
                ))
            }
            t => {
                return Err(p.err(
                    line_no,
                    1,
                    format!("unknown statement `{t}`: expected v, vt, vn, f, g, o, s, usemtl, mtllib, l, p or a # comment"),
                ))
            }
        }
    }
    finish(p)
}

fn finish(p: Parser<'_>) -> Result<TriMesh, LoadError> {
    let n = p.positions.len();
    if n == 0 {
        return Err(LoadError::file(
            p.path,
            "no vertices: expected `v x y z` lines",
        ));
    }
    if p.tri_lines.is_empty() {
        return Err(LoadError::file(
            p.path,
            "no faces: expected `f a b c` lines",
        ));
    }
    let mut uvs = vec![Vec2::ZERO; n];
    let mut has_uv = false;
    let mut triangles = Vec::with_capacity(p.tri_lines.len());
    let mut corner_uvs: Vec<[Vec2; 3]> = Vec::with_capacity(p.tri_lines.len());
    let mut every_corner = true;
    for (t, c) in p.corners.chunks_exact(3).enumerate() {
        let mut corner = [Vec2::ZERO; 3];
        let line = p.tri_lines[t] as usize;
        let tri = [c[0][0], c[1][0], c[2][0]];
        for (k, &[v, ti]) in c.iter().enumerate() {
            if v as usize >= n {
                return Err(LoadError::at(
                    p.path,
                    line,
                    None,
                    format!(
                        "face refers to vertex {} but the file has {n} vertices",
                        v as u64 + 1
                    ),
                ));
            }
            if ti != u32::MAX {
                let Some(&uv) = p.tex.get(ti as usize) else {
                    return Err(LoadError::at(
                        p.path,
                        line,
                        None,
                        format!(
                            "face refers to texture coordinate {} but the file has {}",
                            ti as u64 + 1,
                            p.tex.len()
                        ),
                    ));
                };
                uvs[v as usize] = uv;
                corner[k] = uv;
                has_uv = true;
            } else {
                every_corner = false;
            }
        }
        corner_uvs.push(corner);
        if tri[0] == tri[1] || tri[1] == tri[2] || tri[0] == tri[2] {
            return Err(LoadError::at(
                p.path,
                line,
                None,
                "degenerate face: a vertex appears twice",
            ));
        }
        triangles.push(tri);
    }
    let mut groups: Vec<(String, Vec<u32>)> = p
        .groups
        .into_iter()
        .filter(|(_, t)| !t.is_empty())
        .collect();
    groups.sort_by(|a, b| a.0.cmp(&b.0));
    Ok(TriMesh {
        positions: p.positions,
        uvs: if has_uv { uvs } else { Vec::new() },
        corner_uvs: if has_uv && every_corner {
            corner_uvs
        } else {
            Vec::new()
        },
        triangles,
        groups,
    })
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
    // With per-corner UVs, each distinct one once, so seams stay apart; else one per vertex.
    let by_corner = mesh.corner_uvs.len() == mesh.triangles.len() && !mesh.triangles.is_empty();
    let mut corner_index: Vec<[u32; 3]> = Vec::new();
    if by_corner {
        let mut seen: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
        for c in &mesh.corner_uvs {
            let mut idx = [0u32; 3];
            for (k, uv) in c.iter().enumerate() {
                let key = (uv.x.to_bits(), uv.y.to_bits());
                let next = seen.len() as u32;
                idx[k] = *seen.entry(key).or_insert_with(|| {
                    let _ = writeln!(s, "vt {:.5} {:.5}", uv.x, uv.y);
                    next
                });
            }
            corner_index.push(idx);
        }
    } else {
        for uv in &mesh.uvs {
            let _ = writeln!(s, "vt {:.5} {:.5}", uv.x, uv.y);
        }
    }
    for n in normals {
        let _ = writeln!(s, "vn {:.4} {:.4} {:.4}", n.x, n.y, n.z);
    }
    let has_uv = by_corner || !mesh.uvs.is_empty();
    let has_n = !normals.is_empty();
    let face = |s: &mut String, t: usize| {
        let _ = write!(s, "f");
        for (k, &v) in mesh.triangles[t].iter().enumerate() {
            let i = v + 1;
            let u = if by_corner { corner_index[t][k] + 1 } else { i };
            let _ = match (has_uv, has_n) {
                (true, true) => write!(s, " {i}/{u}/{i}"),
                (true, false) => write!(s, " {i}/{u}"),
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
            face(&mut s, t as usize);
        }
    }
    let rest: Vec<usize> = (0..mesh.triangles.len()).filter(|&t| !grouped[t]).collect();
    if !rest.is_empty() {
        let _ = writeln!(s, "g default");
        for t in rest {
            face(&mut s, t);
        }
    }
    s
}
