//! The plant's parameters as one TOML file: `infeat-sim config` prints the
//! defaults, `--plant FILE.toml` overrides any of them.
//!
//! A file names only what it changes; everything else keeps its default:
//!
//! ```
//! use infeat_sim::world::plant::PlantConfig;
//!
//! let config = PlantConfig::from_toml_str(
//!     "[vehicle]\nlatency_samples = 2\n\n[terrains.test.ground]\ntraction = 0.5\n",
//! )?;
//! assert_eq!(config.vehicle.latency_samples, 2);
//! assert_eq!(config.terrains.test.ground.traction, 0.5);
//! assert_eq!(config.terrains.test.ground.rolling, PlantConfig::default().terrains.test.ground.rolling);
//!
//! let typo = PlantConfig::from_toml_str("[vehicle]\nlatency = 2\n").unwrap_err();
//! assert!(typo.to_string().contains("vehicle.latency"));
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use toml::Value;

use super::{MeasurementNoise, Terrain, Vehicle};

/// The three terrain presets, as the plant file sets them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Terrains {
    /// Where the training data are collected ([`Terrain::training`]).
    pub training: Terrain,
    /// Where the closed loop is tested ([`Terrain::test`]).
    pub test: Terrain,
    /// Low traction ([`Terrain::snow`]).
    pub snow: Terrain,
}

impl Terrains {
    /// A preset by name (`training`, `test` or `snow`).
    pub fn get(&self, name: &str) -> Option<&Terrain> {
        match name {
            "training" => Some(&self.training),
            "test" => Some(&self.test),
            "snow" => Some(&self.snow),
            _ => None,
        }
    }
}

impl Default for Terrains {
    fn default() -> Self {
        Self {
            training: Terrain::training(),
            test: Terrain::test(),
            snow: Terrain::snow(),
        }
    }
}

/// Every parameter of the simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantConfig {
    /// Drive model, geometry, speed loops, latency.
    pub vehicle: Vehicle,
    /// The localisation's noise, outliers and dropouts.
    pub sensing: MeasurementNoise,
    /// The terrain presets.
    pub terrains: Terrains,
}

impl Default for PlantConfig {
    /// The realistic plant: [`Vehicle::default`] (skid-steer, one sample of
    /// latency), [`MeasurementNoise::default`] (visual odometry) and the
    /// three presets.
    fn default() -> Self {
        Self {
            vehicle: Vehicle::default(),
            sensing: MeasurementNoise::default(),
            terrains: Terrains::default(),
        }
    }
}

impl PlantConfig {
    /// The paper's premise: [`Vehicle::premise`] and the quiet estimator
    /// ([`MeasurementNoise::quiet`]).
    pub fn premise() -> Self {
        Self {
            vehicle: Vehicle::premise(),
            sensing: MeasurementNoise::quiet(),
            terrains: Terrains::default(),
        }
    }

    /// The defaults with the keys of `text` (TOML) set; an unknown key or
    /// a value of the wrong type is an error that names the key, and every
    /// value is range-checked.
    pub fn from_toml_str(text: &str) -> anyhow::Result<Self> {
        let overrides: Value = toml::from_str(text).context("not valid TOML")?;
        let mut merged = Value::try_from(Self::default()).context("serialising the defaults")?;
        merge(&mut merged, &overrides, "")?;
        let config: Self = merged
            .try_into()
            .context("the merged plant configuration")?;
        config.validate()?;
        Ok(config)
    }

    /// [`PlantConfig::from_toml_str`] of a file.
    pub fn load(path: impl AsRef<Path>) -> anyhow::Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the plant file {}", path.display()))?;
        Self::from_toml_str(&text).with_context(|| format!("plant file {}", path.display()))
    }

    /// [`PlantConfig::load`] of `path`, or the defaults without one.
    pub fn load_or_default(path: Option<&Path>) -> anyhow::Result<Self> {
        path.map_or_else(|| Ok(Self::default()), Self::load)
    }

    /// The configuration as TOML (what `infeat-sim config` prints).
    pub fn to_toml(&self) -> anyhow::Result<String> {
        toml::to_string(self).context("serialising the plant configuration")
    }

    /// Range-checks every part.
    pub fn validate(&self) -> anyhow::Result<()> {
        self.vehicle.validate()?;
        self.sensing.check()?;
        for t in [
            &self.terrains.training,
            &self.terrains.test,
            &self.terrains.snow,
        ] {
            t.validate()?;
        }
        Ok(())
    }
}

/// Sets the keys of `over` in `base`, refusing keys `base` does not have
/// and values of another type (an integer is taken where a float is due).
fn merge(base: &mut Value, over: &Value, path: &str) -> anyhow::Result<()> {
    let key = |k: &str| {
        if path.is_empty() {
            k.to_owned()
        } else {
            format!("{path}.{k}")
        }
    };
    match (base, over) {
        (Value::Table(b), Value::Table(o)) => {
            for (k, v) in o {
                let Some(slot) = b.get_mut(k) else {
                    let mut known: Vec<&str> = b.keys().map(String::as_str).collect();
                    known.sort_unstable();
                    anyhow::bail!(
                        "unknown key `{}` (expected one of: {})",
                        key(k),
                        known.join(", ")
                    );
                };
                merge(slot, v, &key(k))?;
            }
            Ok(())
        }
        (b @ Value::Float(_), Value::Integer(i)) => {
            *b = Value::Float(*i as f64);
            Ok(())
        }
        (Value::Array(b), Value::Array(o)) if b.len() == o.len() => {
            for (i, (b, o)) in b.iter_mut().zip(o).enumerate() {
                merge(b, o, &format!("{path}[{i}]"))?;
            }
            Ok(())
        }
        (Value::Array(b), Value::Array(o)) => {
            anyhow::bail!("`{path}` must have {} entries, not {}", b.len(), o.len())
        }
        (b, o) if std::mem::discriminant(b) == std::mem::discriminant(o) => {
            *b = o.clone();
            Ok(())
        }
        (b, o) => anyhow::bail!("`{path}` must be {}, not {}", kind(b), kind(o)),
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::String(_) => "a string",
        Value::Integer(_) => "an integer",
        Value::Float(_) => "a number",
        Value::Boolean(_) => "a boolean",
        Value::Datetime(_) => "a date",
        Value::Array(_) => "an array",
        Value::Table(_) => "a table",
    }
}
