//! `semantic.json`: the scene's objects (mpcat40 category, region, AABB) and regions (MP3D region
//! category, AABB). As in Matterport semantic meshes, floors and walls are objects too.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::{BundleError, ReasonCode};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Aabb {
    pub center: [f64; 3],
    pub size: [f64; 3],
}

impl Aabb {
    pub fn min(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| self.center[i] - 0.5 * self.size[i])
    }
    pub fn max(&self) -> [f64; 3] {
        [0, 1, 2].map(|i| self.center[i] + 0.5 * self.size[i])
    }
    /// Whether the XZ footprint contains (x, z).
    pub fn contains_xz(&self, x: f64, z: f64) -> bool {
        let (lo, hi) = (self.min(), self.max());
        x >= lo[0] && x <= hi[0] && z >= lo[2] && z <= hi[2]
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SemanticObject {
    /// The id written into semantic images (1..=65535; 0 means no object).
    pub id: u32,
    /// mpcat40 category name, e.g. "chair", "floor", "wall".
    pub category: String,
    /// Id of the region the object belongs to, if any.
    pub region: Option<u32>,
    pub aabb: Aabb,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SemanticRegion {
    pub id: u32,
    /// Matterport3D region name, e.g. "kitchen", "family room/lounge".
    pub category: String,
    pub aabb: Aabb,
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSemantics {
    pub objects: Vec<SemanticObject>,
    pub regions: Vec<SemanticRegion>,
}

impl SceneSemantics {
    /// Checks ids: objects unique and in 1..=65535, regions unique, object regions exist.
    pub fn validate(&self) -> Result<(), String> {
        let mut obj_ids: Vec<u32> = self.objects.iter().map(|o| o.id).collect();
        obj_ids.sort_unstable();
        if obj_ids.windows(2).any(|w| w[0] == w[1]) {
            return Err("duplicate object id".into());
        }
        if obj_ids.first().is_some_and(|&i| i == 0) || obj_ids.last().is_some_and(|&i| i > 65535) {
            return Err("object ids must be in 1..=65535".into());
        }
        let mut reg_ids: Vec<u32> = self.regions.iter().map(|r| r.id).collect();
        reg_ids.sort_unstable();
        if reg_ids.windows(2).any(|w| w[0] == w[1]) {
            return Err("duplicate region id".into());
        }
        if let Some(o) = self.objects.iter().find(|o| o.region.is_some_and(|r| reg_ids.binary_search(&r).is_err())) {
            return Err(format!("object {} refers to unknown region {:?}", o.id, o.region));
        }
        Ok(())
    }
}

pub fn read_semantics(path: &Path) -> Result<SceneSemantics, BundleError> {
    let reason = ReasonCode::SemanticUnreadable;
    let bytes = std::fs::read(path).map_err(|e| BundleError::new(reason, format!("cannot read ({e})"), path))?;
    let sem: SceneSemantics =
        serde_json::from_slice(&bytes).map_err(|e| BundleError::new(reason, format!("malformed semantic.json ({e})"), path))?;
    sem.validate().map_err(|m| BundleError::new(reason, m, path))?;
    Ok(sem)
}
