//! `bundle.json`: what produced the bundle and the sensor and agent it was replayed with.

use serde::{Deserialize, Serialize};

/// The format string every bundle carries; a reader refuses any other.
pub const BUNDLE_FORMAT: &str = "cofls-replay-bundle/1";

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Source {
    Habitat,
    Synth,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dataset {
    R2r,
    Rxr,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensor {
    pub hfov_deg: f64,
    /// RGB image size as [width, height].
    pub rgb: [u32; 2],
    /// Depth (and semantic) image size as [width, height].
    pub depth: [u32; 2],
    pub camera_height_m: f64,
    pub depth_min_m: f64,
    pub depth_max_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Agent {
    pub radius_m: f64,
    pub height_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionSpec {
    pub forward_step_m: f64,
    pub turn_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BundleMeta {
    pub format: String,
    pub source: Source,
    pub dataset: Dataset,
    pub sensor: Sensor,
    pub agent: Agent,
    pub actions: ActionSpec,
}

impl BundleMeta {
    /// The R2R-CE defaults: 90 degree HFOV, 224x224 RGB-D, camera 1.25 m, 0.25 m / 15 degrees.
    pub fn r2r_default(source: Source) -> Self {
        Self {
            format: BUNDLE_FORMAT.to_string(),
            source,
            dataset: Dataset::R2r,
            sensor: Sensor {
                hfov_deg: 90.0,
                rgb: [224, 224],
                depth: [224, 224],
                camera_height_m: 1.25,
                depth_min_m: 0.0,
                depth_max_m: 10.0,
            },
            agent: Agent { radius_m: 0.18, height_m: 1.5 },
            actions: ActionSpec { forward_step_m: 0.25, turn_deg: 15.0 },
        }
    }

    /// Checks the values a reader relies on; returns a message for the first problem.
    pub fn validate(&self) -> Result<(), String> {
        if self.format != BUNDLE_FORMAT {
            return Err(format!("format is {:?}, expected {BUNDLE_FORMAT:?}", self.format));
        }
        let s = &self.sensor;
        if !(s.hfov_deg > 0.0 && s.hfov_deg < 180.0) {
            return Err(format!("sensor.hfov_deg {} is not in (0, 180)", s.hfov_deg));
        }
        if s.rgb.contains(&0) || s.depth.contains(&0) {
            return Err("sensor image sizes must be positive".into());
        }
        if !(s.depth_max_m > s.depth_min_m && s.depth_min_m >= 0.0) {
            return Err("sensor depth range must satisfy 0 <= depth_min_m < depth_max_m".into());
        }
        if !(s.camera_height_m.is_finite() && s.camera_height_m > 0.0) {
            return Err("sensor.camera_height_m must be positive".into());
        }
        if !(self.agent.radius_m >= 0.0 && self.actions.forward_step_m > 0.0 && self.actions.turn_deg > 0.0) {
            return Err("agent radius, forward step and turn angle must be positive".into());
        }
        Ok(())
    }
}
