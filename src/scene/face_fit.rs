//! `drape fit-face`'s files: a head scan (OBJ) and its 68 landmarks in; the generic face
//! fitted to it ([`crate::face::scan`]) out, as a face file a scene uses like the generic
//! one (`fitted: true`: tracks move it by their motion and keep its shape).

use std::path::{Path, PathBuf};

use super::face::{FaceEllipsoid, FaceFile, LoadedFace};
use super::fit::{relative_ref, WriteError};
use super::{obj, source, AssetSource, LoadError};
use crate::face::scan::{fit_to_scan, ScanFit, ScanFitError, MAX_GRID_ENTRIES};
use crate::geometry::TriMesh;

/// The generic face `drape fit-face` fits when none is given.
pub const GENERIC_FACE: &str = "assets/face/face.ron";

/// What fitting a scan read and made.
#[derive(Clone, Debug)]
pub struct FaceFitOutcome {
    /// The generic face's description, as read.
    pub file: FaceFile,
    /// Where it was read from.
    pub face_path: PathBuf,
    /// The generic mask (its triangles and UVs are the fitted mask's).
    pub mask: TriMesh,
    /// The fit.
    pub fit: ScanFit,
    /// The scan's texture carried onto the mask's UVs, when the scan has one.
    pub texture: Option<image::RgbaImage>,
}

/// Reads the generic face, the scan and its landmarks, and fits.
pub fn fit_face_files(
    src: &dyn AssetSource,
    face: &Path,
    scan: &Path,
    landmarks: &Path,
) -> Result<FaceFitOutcome, LoadError> {
    let face_path = source::normalize(face);
    let LoadedFace { model, params, .. } = super::face::load_face(src, &face_path)?;
    let text = src.read(&face_path)?;
    let file: FaceFile = super::parse_ron(&face_path, &text)?;
    let mask_path = source::resolve(&face_path, &file.mask);
    let mask = obj::parse_obj(&mask_path, &src.read(&mask_path)?)?;
    let fit = fit_scan(src, &model, &params, scan, landmarks)?;
    let scan_text = src.read(scan)?;
    let texture = match scan_texture(src, scan, &scan_text)? {
        Some(image) => {
            let head = obj::parse_obj(scan, &scan_text)?;
            if head.corner_uvs.len() != head.triangles.len() {
                return Err(LoadError::file(
                    scan,
                    "the scan names a texture but not every face corner has a texture coordinate (`f v/vt`): expected UVs for the texture",
                ));
            }
            let generic = file
                .texture
                .as_ref()
                .and_then(|t| src.read_image(&source::resolve(&face_path, t)).ok());
            Some(bake(
                &fit,
                &model.triangles,
                &mask.uvs,
                &head,
                &image,
                generic.as_ref(),
            ))
        }
        None => None,
    };
    Ok(FaceFitOutcome {
        file,
        face_path,
        mask,
        fit,
        texture,
    })
}

/// The scan's texture: its OBJ's first `mtllib`, that file's first `map_Kd` (relative to
/// it). `None` when the OBJ names no material library or the library no texture.
fn scan_texture(
    src: &dyn AssetSource,
    scan: &Path,
    text: &str,
) -> Result<Option<image::RgbaImage>, LoadError> {
    let Some(lib) = text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("mtllib "))
        .map(str::trim)
        .find(|l| !l.is_empty())
    else {
        return Ok(None);
    };
    let mtl = source::resolve(scan, lib);
    let mtl_text = src.read(&mtl)?;
    let Some(map) = mtl_text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("map_Kd"))
        // Options (`-s 1 1 1` …) come first: the file is the last word.
        .filter_map(|rest| rest.split_whitespace().last())
        .next()
    else {
        return Ok(None);
    };
    src.read_image(&source::resolve(&mtl, map)).map(Some)
}

/// The scan's texture carried onto the mask's UV layout: each texel of a mask triangle
/// takes the colour of the scan's surface nearest its point on the fitted mask. Texels no
/// mask triangle covers, or whose point finds no scan, keep the generic texture's colour
/// (or the nearest baked one when there is none).
fn bake(
    fit: &ScanFit,
    triangles: &[[u32; 3]],
    uvs: &[glam::Vec2],
    head: &TriMesh,
    image: &image::RgbaImage,
    generic: Option<&image::RgbaImage>,
) -> image::RgbaImage {
    use glam::{Vec2, Vec3A};
    let (w, h) = generic.map_or((512, 512), |g| (g.width(), g.height()));
    let mut out = generic
        .cloned()
        .unwrap_or_else(|| image::RgbaImage::new(w, h));
    let Some(index) =
        crate::face::scan::ScanIndex::new(&head.positions, &head.triangles, fit.to_face)
    else {
        // The fit indexed the same scan, so this does not happen; keep the generic look.
        return out;
    };
    let sample = |uv: Vec2| -> [u8; 4] {
        let (sw, sh) = (image.width().max(1), image.height().max(1));
        let x = (uv.x.rem_euclid(1.0) * sw as f32 - 0.5).max(0.0);
        let y = ((1.0 - uv.y).rem_euclid(1.0) * sh as f32 - 0.5).max(0.0);
        let (x0, y0) = ((x as u32).min(sw - 1), (y as u32).min(sh - 1));
        let (x1, y1) = ((x0 + 1).min(sw - 1), (y0 + 1).min(sh - 1));
        let (fx, fy) = (x - x0 as f32, y - y0 as f32);
        let px = |x: u32, y: u32| image.get_pixel(x, y).0.map(f32::from);
        let (a, b, c, d) = (px(x0, y0), px(x1, y0), px(x0, y1), px(x1, y1));
        std::array::from_fn(|k| {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bottom = c[k] + (d[k] - c[k]) * fx;
            (top + (bottom - top) * fy).round().clamp(0.0, 255.0) as u8
        })
    };
    for t in triangles {
        let (Some(&u0), Some(&u1), Some(&u2)) = (
            uvs.get(t[0] as usize),
            uvs.get(t[1] as usize),
            uvs.get(t[2] as usize),
        ) else {
            continue;
        };
        // The face's textures are drawn with v down (the renderer samples the mask's UVs
        // as they are); the scan's, as OBJ files have it, with v up (see `sample`).
        let px = |u: Vec2| Vec2::new(u.x * w as f32, u.y * h as f32);
        let (a, b, c) = (px(u0), px(u1), px(u2));
        let area = (b - a).perp_dot(c - a);
        if area.abs() < 1e-9 {
            continue;
        }
        let lo = a.min(b).min(c).floor().max(Vec2::ZERO);
        let hi = a.max(b).max(c).ceil().min(Vec2::new(w as f32, h as f32));
        let p = t.map(|i| Vec3A::from(fit.positions[i as usize]));
        for y in lo.y as u32..hi.y as u32 {
            for x in lo.x as u32..hi.x as u32 {
                let q = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                let wa = (b - q).perp_dot(c - q) / area;
                let wb = (c - q).perp_dot(a - q) / area;
                let wc = 1.0 - wa - wb;
                if wa < -1e-4 || wb < -1e-4 || wc < -1e-4 {
                    continue;
                }
                let point = p[0] * wa + p[1] * wb + p[2] * wc;
                let Some((tri, bw, _)) = index.nearest(point, crate::face::scan::REACH_M) else {
                    continue;
                };
                let Some(cu) = head.corner_uvs.get(tri) else {
                    continue;
                };
                let uv = cu[0] * bw[0] + cu[1] * bw[1] + cu[2] * bw[2];
                out.put_pixel(x, y, image::Rgba(sample(uv)));
            }
        }
    }
    out
}

/// Fits `model` to the scan and landmarks files (as a scene's `face.scan` does).
pub fn fit_scan(
    src: &dyn AssetSource,
    model: &crate::face::FaceModel,
    params: &crate::face::FaceParams,
    scan: &Path,
    landmarks: &Path,
) -> Result<ScanFit, LoadError> {
    let head = obj::parse_obj(scan, &src.read(scan)?)?;
    if head.triangles.is_empty() {
        return Err(LoadError::file(
            scan,
            "no faces: expected a head scan's triangle mesh",
        ));
    }
    let points = super::landmarks::parse_scan_landmarks(landmarks, &src.read(landmarks)?)?;
    let fps = super::landmarks::ibug_feature_points(&points);
    let fit = fit_to_scan(model, params, &head.positions, &head.triangles, &fps).map_err(|e| match e {
        ScanFitError::Landmarks => LoadError::file(
            landmarks,
            "the eye corners and nose of the landmarks lie in one place: expected a face's 68 landmarks",
        ),
        ScanFitError::TooLarge => LoadError::file(
            scan,
            format!("the scan's triangles are too large to index (more than {MAX_GRID_ENTRIES} grid cells between them): expected a head scan's fine mesh"),
        ),
    })?;
    if fit.report.reached * 2 < model.positions.len() {
        return Err(LoadError::file(
            scan,
            format!(
                "only {} of the mask's {} vertices found the scan within {} mm of where the landmarks put them: expected the landmarks on the scan's surface (in its coordinates)",
                fit.report.reached,
                model.positions.len(),
                crate::face::scan::REACH_M * 1000.0
            ),
        ));
    }
    Ok(fit)
}

/// The files `drape fit-face` writes (and `skin.png`, the scan's texture on the mask's UVs,
/// when the scan has a texture).
pub const FACE_FIT_FILES: [&str; 2] = ["face.ron", "mask.obj"];

/// Writes the fitted face into `dir` (created): `mask.obj` (the fitted mask, the generic
/// one's triangles and UVs) and `face.ron` (the generic face's description with that
/// mask, the fitted skull and jaw ellipsoids and jaw pivot, `fitted: true`, and its parts
/// and texture named where they are). Files already there are an error unless `force`.
pub fn write_face_fit(
    dir: &Path,
    outcome: &FaceFitOutcome,
    force: bool,
) -> Result<Vec<PathBuf>, WriteError> {
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| WriteError::Write { path, source }
    };
    let mut names = FACE_FIT_FILES.to_vec();
    if outcome.texture.is_some() {
        names.push("skin.png");
    }
    super::fit::prepare_out(dir, &names, force)?;
    let fit = &outcome.fit;
    let mut mask = outcome.mask.clone();
    mask.positions.clone_from(&fit.positions);
    let mut file = outcome.file.clone();
    file.mask = "mask.obj".into();
    let beside = |r: &str| relative_ref(dir, &source::resolve(&outcome.face_path, r));
    file.parts = file.parts.as_deref().map(beside);
    file.texture = file.texture.as_deref().map(beside);
    let carry = |old: &[FaceEllipsoid], new: &[crate::geometry::Ellipsoid]| -> Vec<FaceEllipsoid> {
        old.iter()
            .zip(new)
            .map(|(o, e)| FaceEllipsoid {
                name: o.name.clone(),
                center: e.center.into(),
                rotation: e.rotation,
                radii: e.radii.into(),
            })
            .collect()
    };
    file.skull = carry(&outcome.file.skull, &fit.skull);
    file.jaw = carry(&outcome.file.jaw, &fit.jaw);
    file.jaw_pivot = fit.jaw_pivot;
    file.fitted = true;
    if outcome.texture.is_some() {
        file.texture = Some("skin.png".into());
    }
    let ron = super::to_ron(&file).map_err(|e| WriteError::Ron(e.to_string()))?;
    let header = format!(
        "the generic mask of {} fitted to a head scan",
        outcome.face_path.display()
    );
    let texts = [ron, obj::write_obj(&mask, &[], &header)];
    let mut written = Vec::new();
    for (name, text) in FACE_FIT_FILES.iter().zip(&texts) {
        let path = dir.join(name);
        std::fs::write(&path, text).map_err(io(&path))?;
        written.push(path);
    }
    if let Some(image) = &outcome.texture {
        let path = dir.join("skin.png");
        image.save(&path).map_err(|e| WriteError::Write {
            path: path.clone(),
            source: std::io::Error::other(e.to_string()),
        })?;
        written.push(path);
    }
    Ok(written)
}
