//! `drape fit-face`'s files: a head scan (OBJ) and its 68 landmarks in; the generic face
//! fitted to it ([`crate::face::scan`]) out, as a face file a scene uses like the generic
//! one (`fitted: true`: tracks move it by their motion and keep its shape).

use std::path::{Path, PathBuf};

use super::face::{FaceEllipsoid, FaceFile, LoadedFace};
use super::fit::{relative_ref, WriteError};
use super::{obj, source, AssetSource, LoadError};
use crate::face::scan::{fit_to_scan, ScanFit};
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
    Ok(FaceFitOutcome {
        file,
        face_path,
        mask,
        fit,
    })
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
    let fit = fit_to_scan(model, params, &head.positions, &head.triangles, &fps).ok_or_else(|| {
        LoadError::file(
            landmarks,
            "the eye corners and nose of the landmarks lie in one place: expected a face's 68 landmarks",
        )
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

/// The files `drape fit-face` writes.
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
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    if !force {
        let taken: Vec<String> = FACE_FIT_FILES
            .iter()
            .map(|n| dir.join(n))
            .filter(|p| p.exists())
            .map(|p| p.display().to_string())
            .collect();
        if !taken.is_empty() {
            return Err(WriteError::Exists(taken.join(", ")));
        }
    }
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
    Ok(written)
}
