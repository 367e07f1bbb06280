//! Garment presets: a starting behaviour map for a garment from where its vertices sit on the
//! body, so that a user's own skirt or shirt moves like one before anything is painted.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use super::Behaviour;
use crate::rig::Body;

/// What kind of garment a mesh is, for its starting behaviour map.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum GarmentPreset {
    /// Trousers or tights: sticky everywhere (the paper's pants).
    Pants,
    /// A shirt or blouse: free, held at the collar and the shoulders (above the shoulder
    /// joints).
    Shirt,
    /// A skirt: a sticky waistband (above the hip joints, and at least its top 6 cm), free
    /// below (the paper's skirt).
    Skirt,
    /// A dress: a sticky fitted bodice (above the waist and within 3 cm of the body), free
    /// elsewhere.
    Dress,
}

/// How far (metres) below the shoulder joints a shirt is still held.
const SHOULDER_BAND_M: f32 = 0.015;
/// The least waistband (metres) a skirt is held by, however low it sits.
const WAISTBAND_M: f32 = 0.06;
/// A dress's bodice is sticky where it lies this close (metres) to an ellipsoid.
const BODICE_FIT_M: f32 = 0.03;

/// Mean rest height of the named joints that the skeleton has.
fn joint_height(body: &Body, names: &[&str]) -> Option<f32> {
    let ys: Vec<f32> = names
        .iter()
        .filter_map(|n| body.skeleton.find(n))
        .map(|j| body.skeleton.rest_world[j as usize].translation.y)
        .collect();
    (!ys.is_empty()).then(|| ys.iter().sum::<f32>() / ys.len() as f32)
}

/// The preset's behaviour for every vertex of a garment in the body's rest pose. Heights
/// come from the character's joints by name (`upperarm_l`, `thigh_l`, `spine`…); a skeleton
/// without them falls back to shares of the garment's own height.
pub fn preset_behaviour(preset: GarmentPreset, positions: &[Vec3], body: &Body) -> Vec<Behaviour> {
    let (lo, hi) = positions
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        });
    let height = (hi - lo).max(0.0);
    let sticky_above = |y: f32| -> Vec<Behaviour> {
        positions
            .iter()
            .map(|p| {
                if p.y >= y {
                    Behaviour::Sticky
                } else {
                    Behaviour::Free
                }
            })
            .collect()
    };
    match preset {
        GarmentPreset::Pants => vec![Behaviour::Sticky; positions.len()],
        GarmentPreset::Shirt => {
            let y = joint_height(body, &["upperarm_l", "upperarm_r"])
                .map_or(hi - 0.1 * height, |s| s - SHOULDER_BAND_M);
            sticky_above(y)
        }
        GarmentPreset::Skirt => {
            let y = joint_height(body, &["thigh_l", "thigh_r"])
                .map_or(hi - 0.18 * height, |hip| hip.min(hi - WAISTBAND_M));
            sticky_above(y)
        }
        GarmentPreset::Dress => {
            let waist = joint_height(body, &["spine"]).unwrap_or(hi - 0.4 * height);
            let rest = body.rest_ellipsoids();
            positions
                .iter()
                .map(|p| {
                    let near = rest
                        .iter()
                        .map(|e| e.fast_distance((*p).into()))
                        .fold(f32::INFINITY, f32::min);
                    if p.y >= waist && near <= BODICE_FIT_M {
                        Behaviour::Sticky
                    } else {
                        Behaviour::Free
                    }
                })
                .collect()
        }
    }
}
