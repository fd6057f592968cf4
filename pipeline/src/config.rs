//! The build configuration: TOML with one table per stage, read raw (unknown keys rejected),
//! then resolved and validated once. Only the resolved form is ever hashed.

use std::path::Path;

use cofls_stages::bev::BevConfig;
use cofls_stages::expand::ExpandConfig;
use cofls_stages::field::FieldConfig;
use cofls_stages::geodesic::GeodesicConfig;
use cofls_stages::ingest::IngestConfig;
use cofls_stages::targets::TargetsConfig;
use serde::{Deserialize, Serialize};

use crate::error::PipelineError;

/// How the dataset is cut and when a build fails. `episodes_per_shard` shapes the shards (and so
/// the inputs of every key); `max_reject_fraction` only decides success.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    pub episodes_per_shard: usize,
    /// Largest fraction of the episodes, and of the frames, that may be rejected before the build
    /// fails (1.0 = never fail on rejects; `build --keep-going` writes the dataset anyway).
    /// Candidate rejects never count: dropping candidates is part of expansion. The default, 0.05, is far above what a healthy bundle
    /// loses (the synthetic and carved real bundles lose none; a Habitat export loses the odd
    /// episode to sliding) and far below what a broken export or sensor setting does.
    pub max_reject_fraction: f64,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        Self { episodes_per_shard: 4, max_reject_fraction: 0.05 }
    }
}

/// Physical write options: they change file bytes, never the data; part of every stage's key
/// (see `build::config_hashes`), so that a rebuild writes the bytes a clean build would.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OutputConfig {
    pub row_group_rows: usize,
    /// Level 1 writes about 20 % faster than 3 for files 1 % larger (the rasters dominate, and
    /// compress about equally at both).
    pub zstd_level: i32,
}

impl Default for OutputConfig {
    fn default() -> Self {
        Self { row_group_rows: 512, zstd_level: 1 }
    }
}

/// The raw file: every table optional, every key optional, unknown keys rejected.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub pipeline: PipelineConfig,
    pub output: OutputConfig,
    pub ingest: IngestConfig,
    pub expand: ExpandConfig,
    pub bev: BevConfig,
    pub geodesic: GeodesicConfig,
    pub field: FieldConfig,
    pub targets: TargetsConfig,
    /// `field.v_norm` is not given and follows `bev.x_max_m` (SPEC: v_norm = x_max), which
    /// [`Config::resolve`] applies. Not a key: whether the file sets `v_norm`.
    #[serde(skip)]
    pub v_norm_follows_x_max: bool,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            pipeline: PipelineConfig::default(),
            output: OutputConfig::default(),
            ingest: IngestConfig::default(),
            expand: ExpandConfig::default(),
            bev: BevConfig::default(),
            geodesic: GeodesicConfig::default(),
            field: FieldConfig::default(),
            targets: TargetsConfig::default(),
            v_norm_follows_x_max: true,
        }
    }
}

/// A validated configuration. Only this form is hashed.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedConfig(Config);

impl ResolvedConfig {
    pub fn get(&self) -> &Config {
        &self.0
    }

    /// The complete resolved config as TOML (what `cofls config` prints). A `field.v_norm` that
    /// follows `bev.x_max_m` is printed as a comment, so that a copy of the output whose
    /// `x_max_m` is edited still has v_norm follow it (as the file without the key did).
    pub fn to_toml(&self) -> String {
        let header = "# cofls build configuration: every key with its resolved value.\n\
                      # Copy this file, edit it, and pass it with `cofls build --config FILE`.\n\n";
        let text = toml::to_string(&self.0).unwrap_or_default();
        let c = &self.0;
        let text = if c.v_norm_follows_x_max {
            let note = format!("# v_norm = {:?} follows bev.x_max_m while this key is absent (set it to pin it)", c.field.v_norm);
            comment_out(&text, "field", "v_norm", &note)
        } else {
            text
        };
        format!("{header}{text}")
    }

    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(&self.0).unwrap_or(serde_json::Value::Null)
    }
}

impl Config {
    /// Parses a raw file. A `field.v_norm` the file does not set follows `bev.x_max_m` (SPEC:
    /// v_norm = x_max; applied by [`Config::resolve`]), so changing the raster's extent keeps
    /// stored speeds in its units.
    pub fn parse_toml(text: &str) -> Result<Config, String> {
        let mut config: Config = toml::from_str(text).map_err(|e| e.to_string())?;
        let table: toml::Table = text.parse().map_err(|e: toml::de::Error| e.to_string())?;
        config.v_norm_follows_x_max = table.get("field").and_then(|f| f.get("v_norm")).is_none();
        Ok(config)
    }

    pub fn resolve(mut self) -> Result<ResolvedConfig, String> {
        // The one place the follow rule is applied, whether the config was parsed or built.
        if self.v_norm_follows_x_max {
            self.field.v_norm = self.bev.x_max_m;
        }
        let p = &self.pipeline;
        if p.episodes_per_shard == 0 {
            return Err("pipeline.episodes_per_shard must be at least 1".into());
        }
        if !(0.0..=1.0).contains(&p.max_reject_fraction) {
            return Err("pipeline.max_reject_fraction must be in [0, 1]".into());
        }
        if self.output.row_group_rows == 0 || !(1..=22).contains(&self.output.zstd_level) {
            return Err("output.row_group_rows must be >= 1 and output.zstd_level in 1..=22".into());
        }
        self.ingest.validate()?;
        self.expand.validate()?;
        self.bev.validate()?;
        self.geodesic.validate()?;
        self.field.validate()?;
        self.targets.validate()?;
        Ok(ResolvedConfig(self))
    }
}

/// `text` with the line of `key` in `[table]` replaced by `note` (unchanged if there is none).
fn comment_out(text: &str, table: &str, key: &str, note: &str) -> String {
    let mut in_table = false;
    let lines = text.lines().map(|line| {
        if line.starts_with('[') {
            in_table = line == format!("[{table}]");
        }
        let is_key = in_table && line.split_once('=').is_some_and(|(k, _)| k.trim() == key);
        if is_key {
            note.to_string()
        } else {
            line.to_string()
        }
    });
    lines.map(|l| l + "\n").collect()
}

/// Reads, parses and resolves a config file; `None` gives the defaults.
pub fn load_config(path: Option<&Path>) -> Result<ResolvedConfig, PipelineError> {
    let raw = match path {
        None => Config::default(),
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|e| PipelineError::config(format!("cannot read ({e})"), p))?;
            Config::parse_toml(&text).map_err(|m| PipelineError::config(m, p))?
        }
    };
    raw.resolve().map_err(|m| PipelineError::config(m, path.unwrap_or(Path::new("<defaults>"))))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v_norm_of(toml: &str) -> f64 {
        Config::parse_toml(toml).unwrap().resolve().unwrap().get().field.v_norm
    }

    #[test]
    fn printed_defaults_parse_back_to_the_same_config() {
        let resolved = Config::default().resolve().unwrap();
        let text = resolved.to_toml();
        for table in ["[pipeline]", "[output]", "[ingest]", "[expand]", "[expand.families]", "[bev]", "[geodesic]", "[field]", "[targets]"]
        {
            assert!(text.contains(table), "{table} missing from\n{text}");
        }
        assert_eq!(Config::parse_toml(&text).unwrap().resolve().unwrap(), resolved);
    }

    /// Regression: `cofls config` printed `v_norm = 5.0`, so a copy of its output with only
    /// `x_max_m` edited kept v_norm at 5 instead of following the raster's extent.
    #[test]
    fn printed_v_norm_follows_an_edited_x_max_unless_pinned() {
        let printed = Config::default().resolve().unwrap().to_toml();
        assert!(printed.contains("# v_norm = 5.0 follows bev.x_max_m"), "{printed}");
        let edited = printed.replace("x_max_m = 5.0", "x_max_m = 3.0");
        assert_ne!(edited, printed);
        assert_eq!(v_norm_of(&edited), 3.0);
        // Pinned, also to the value it would follow (a review finding: that one was commented out).
        for v in ["4.0", "5.0"] {
            let pinned = Config::parse_toml(&format!("[field]\nv_norm = {v}\n")).unwrap().resolve().unwrap().to_toml();
            assert!(pinned.contains(&format!("\nv_norm = {v}\n")), "{pinned}");
            let edited = pinned.replace("x_max_m = 5.0", "x_max_m = 3.0");
            assert_eq!(v_norm_of(&edited).to_string(), v.trim_end_matches(".0"));
        }
        // Set in code: resolution applies the rule.
        let mut c = Config::default();
        c.bev.x_max_m = 4.0;
        assert_eq!(c.resolve().unwrap().get().field.v_norm, 4.0);
    }

    #[test]
    fn unknown_keys_and_bad_values_are_rejected() {
        let e = Config::parse_toml("[field]\nescape_sped = 2.0\n").unwrap_err();
        assert!(e.contains("escape_sped"), "{e}");
        assert!(Config::parse_toml("[fields]\n").is_err());
        let partial = Config::parse_toml("[field]\nescape_speed = 2.0\n").unwrap();
        assert_eq!(partial.field.escape_speed, 2.0);
        assert_eq!(partial.field.v_norm, 5.0);
        assert!(Config::parse_toml("[bev]\nres_m = 0.0\n").unwrap().resolve().is_err());
        // v_norm follows x_max unless set.
        assert_eq!(v_norm_of("[bev]\nx_max_m = 3.0\n"), 3.0);
        assert_eq!(v_norm_of("[bev]\nx_max_m = 3.0\n[field]\nv_norm = 5.0\n"), 5.0);
        assert!(Config::parse_toml("[pipeline]\nepisodes_per_shard = 0\n").unwrap().resolve().is_err());
    }
}
