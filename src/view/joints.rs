//! The joint editor of a fitted body: the joints `drape fit` placed, shown over the body at
//! rest, dragged where they belong, and the ellipsoids fitted again to them.
//!
//! A joint moves in the plane through it that faces the camera, so it stays under the
//! cursor and keeps its depth; orbiting between drags moves it in depth.

use std::path::{Path, PathBuf};

use glam::Vec3;

use crate::render::Camera;
use crate::rig::fit::JOINTS;
use crate::scene::{LoadedScene, MeshKind, MeshTransform};

use super::camera::{project_point, view_ray};

/// How near the cursor a joint must be to be grabbed, in points.
pub const GRAB_RADIUS: f32 = 14.0;

/// The joints of a fitted body being edited.
#[derive(Clone, Debug)]
pub struct JointEdit {
    /// The body mesh the scene's skin is (what a refit reads).
    pub body: PathBuf,
    /// How the body file becomes scene space (the skin's transform in the scene).
    pub transform: MeshTransform,
    /// The fit's folder: its scene, skeleton, skin map and joint file.
    pub dir: PathBuf,
    /// Each joint of [`JOINTS`] where it stands now: scene space, rest pose, metres.
    pub joints: [Vec3; JOINTS.len()],
    /// Where the scene's skeleton has them (what Revert goes back to).
    pub fitted: [Vec3; JOINTS.len()],
    /// Whether the view shows the character at rest and left drag moves joints.
    pub enabled: bool,
    /// The joint being dragged.
    pub grabbed: Option<usize>,
}

impl JointEdit {
    /// The editor for a scene that `drape fit` wrote (a `joints.json` beside it, its skeleton
    /// `skeleton.ron` beside it with every joint of [`JOINTS`], and a skin); `None` for any
    /// other scene, whose skeleton file the editor must not overwrite.
    pub fn for_scene(scene: &LoadedScene) -> Option<Self> {
        let dir = scene.path.parent()?.to_path_buf();
        if !dir.join("joints.json").is_file()
            || Path::new(&scene.file.character.skeleton) != Path::new("skeleton.ron")
        {
            return None;
        }
        let skin = scene
            .file
            .character
            .meshes
            .iter()
            .find(|m| m.kind == MeshKind::Skin)?;
        let sk = &scene.world.body.skeleton;
        let mut joints = [Vec3::ZERO; JOINTS.len()];
        for (p, (name, _)) in joints.iter_mut().zip(JOINTS.iter()) {
            let j = sk.find(name)? as usize;
            *p = sk.rest_world.get(j)?.translation.into();
        }
        Some(Self {
            body: dir.join(&skin.obj),
            transform: skin.transform.clone().unwrap_or_default(),
            dir,
            joints,
            fitted: joints,
            enabled: false,
            grabbed: None,
        })
    }

    /// Whether any joint stands elsewhere than the scene's skeleton has it.
    pub fn moved(&self) -> bool {
        self.joints != self.fitted
    }

    /// The joint whose image lies nearest `(x, y)` (pixels from the view's top-left, in a
    /// `width`×`height` view), within `radius` pixels.
    pub fn nearest(
        &self,
        camera: &Camera,
        x: f32,
        y: f32,
        width: f32,
        height: f32,
        radius: f32,
    ) -> Option<usize> {
        let mut best: Option<(usize, f32)> = None;
        for (k, p) in self.joints.iter().enumerate() {
            let Some((px, py)) = project_point(camera, *p, width, height) else {
                continue;
            };
            let d = (px - x).hypot(py - y);
            if d <= radius && best.is_none_or(|(_, b)| d < b) {
                best = Some((k, d));
            }
        }
        best.map(|(k, _)| k)
    }

    /// Moves joint `k` under the cursor at `(x, y)`: onto the cursor's ray, in the plane
    /// through the joint that faces the camera. Returns whether it moved.
    pub fn drag_to(
        &mut self,
        k: usize,
        camera: &Camera,
        x: f32,
        y: f32,
        width: f32,
        height: f32,
    ) -> bool {
        let Some(&p) = self.joints.get(k) else {
            return false;
        };
        let Some(n) = (camera.target - camera.eye).try_normalize() else {
            return false;
        };
        let Some((o, d)) = view_ray(camera, x, y, width, height) else {
            return false;
        };
        let along = d.dot(n);
        if along.abs() < 1e-6 {
            return false;
        }
        let t = (p - o).dot(n) / along;
        let q = o + d * t;
        if !q.is_finite() || t <= 0.0 {
            return false;
        }
        self.joints[k] = q;
        true
    }
}
