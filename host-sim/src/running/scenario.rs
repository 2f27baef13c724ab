//! A scenario: everything one closed-loop experiment needs, in one TOML
//! file — the course (a preset, waypoints or a CSV of `x,y`), the terrain
//! and its changes along the way, the plant file, the variant, the seeds,
//! and where the models come from (a model file, or trained here as the
//! demo trains them). `infeat-sim run --scenario FILE` drives it ([`crate::report::run::run_job`]);
//! `infeat-sim tune --scenario FILE` tunes the SMPC's weights on it.
//!
//! ```
//! use infeat_sim::running::scenario::Scenario;
//!
//! let s = Scenario::from_toml_str(
//!     r#"
//!     variant = "BLR-DNN"
//!     seeds = [1, 2]
//!     terrain = "test"
//!     [course]
//!     preset = "tuning"
//!     [[terrain_changes]]
//!     at_m = 30.0
//!     terrain = "snow"
//!     "#,
//!     std::path::Path::new("."),
//! )?;
//! assert_eq!(s.seeds, [1, 2]);
//! assert!(s.course_points()?.len() > 10);
//!
//! let typo = Scenario::from_toml_str("variant = \"BLR-DNN\"\nseed = [1]\n", std::path::Path::new("."));
//! assert!(format!("{:#}", typo.unwrap_err()).contains("seed"));
//! # Ok::<(), anyhow::Error>(())
//! ```

use std::path::{Path, PathBuf};

use anyhow::Context;
use infeat::controller::{FeatureBounds, SwitchHandover};
use infeat::path::SpeedProfile;
use infeat::smpc::CostWeights;
use serde::{Deserialize, Serialize};

use crate::learning::model_file::ModelFile;
use crate::learning::model_set::ModelSet;
use crate::running::closed_loop::{RunConfig, Variant};
use crate::running::metrics::{analyse, RunSummary};
use crate::world::course::{saturation_course, test_course, tuning_course};
use crate::world::plant::{PlantConfig, TerrainChange};

/// Where the course comes from: exactly one of the three.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CourseSpec {
    /// `"test"` (the demo's 82 m loop), `"tuning"` (a 71 m stadium) or
    /// `"saturation"` (hairpins that drive the commands to their limits).
    pub preset: Option<String>,
    /// Waypoints `[x, y]`, m.
    pub waypoints: Option<Vec<[f64; 2]>>,
    /// A CSV file with the columns `x,y` (relative to the scenario file).
    pub csv: Option<PathBuf>,
}

/// A terrain change by distance driven, naming a preset of the plant file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TerrainChangeSpec {
    /// Distance driven, m.
    pub at_m: f64,
    /// `training`, `test` or `snow`.
    pub terrain: String,
}

/// How to train the models when the scenario names no model file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainingSpec {
    /// Training samples on the plant's training terrain.
    pub samples: usize,
    /// Forward-model epochs (`None`: the default 60).
    pub epochs: Option<usize>,
    /// Seed of the data and the training.
    pub seed: u64,
}

impl Default for TrainingSpec {
    fn default() -> Self {
        Self {
            samples: 25_042,
            epochs: None,
            seed: 1,
        }
    }
}

/// The speed reference of the SMPC's path (see
/// [`infeat::path::SpeedProfile`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedProfileSpec {
    /// Top speed, m/s.
    pub v_max: f64,
    /// Largest lateral acceleration in bends, m/s².
    pub a_lat_max: f64,
    /// Braking ahead of bends, m/s².
    pub decel: f64,
}

/// Controller settings a scenario may change from the defaults.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerSpec {
    /// `"carry"` (default) or `"assume-rest"` (the paper's): what the SMPC
    /// starts from after a model switch.
    pub switch_handover: SwitchHandover,
    /// `"command-aware"` (default) or `"unbounded"` (the paper's): where
    /// the feature bounds come from.
    pub feature_bounds: FeatureBounds,
    /// The speed reference (default: 1.2 m/s, 0.6 m/s² lateral, 0.5 m/s²
    /// braking).
    pub speed_profile: Option<SpeedProfileSpec>,
}

impl ControllerSpec {
    /// The speed profile, checked.
    pub fn speed_profile(&self) -> anyhow::Result<Option<SpeedProfile<f64>>> {
        self.speed_profile
            .map(|p| {
                SpeedProfile::new(p.v_max, p.a_lat_max, p.decel).map_err(|e| {
                    anyhow::anyhow!(
                        "`controller.speed_profile`: {e} (v_max, a_lat_max and decel must be finite and positive)"
                    )
                })
            })
            .transpose()
    }
}

/// One scenario file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name for reports.
    #[serde(default = "default_name")]
    pub name: String,
    /// `BLR`, `DNN`, `BLR-DNN` or `MM`.
    pub variant: String,
    /// Plant seeds, one run each.
    pub seeds: Vec<u64>,
    /// Longest run, samples (10 Hz).
    #[serde(default = "default_max_steps")]
    pub max_steps: usize,
    /// The terrain preset the robot starts on.
    #[serde(default = "default_terrain")]
    pub terrain: String,
    /// Terrain changes along the way.
    #[serde(default)]
    pub terrain_changes: Vec<TerrainChangeSpec>,
    /// The course.
    pub course: CourseSpec,
    /// Plant file (default: the built-in realistic plant).
    pub plant: Option<PathBuf>,
    /// Model file (default: trained here, see `training`).
    pub models: Option<PathBuf>,
    /// Training when no model file is named.
    #[serde(default)]
    pub training: TrainingSpec,
    /// Controller settings other than the defaults.
    #[serde(default)]
    pub controller: ControllerSpec,
    /// The directory relative paths are taken from (the file's).
    #[serde(skip)]
    pub base: PathBuf,
}

fn default_name() -> String {
    "scenario".into()
}

fn default_max_steps() -> usize {
    3000
}

fn default_terrain() -> String {
    "test".into()
}

impl Scenario {
    /// Parses `text`; relative paths are taken from `base`.
    pub fn from_toml_str(text: &str, base: &Path) -> anyhow::Result<Self> {
        let mut s: Self = toml::from_str(text).context("scenario")?;
        s.base = base.to_path_buf();
        s.variant()?;
        s.controller.speed_profile()?;
        if s.seeds.is_empty() {
            anyhow::bail!("scenario: `seeds` must name at least one seed");
        }
        s.check_values()?;
        Ok(s)
    }

    /// The checks of values TOML can spell (`nan`, `inf`) but no run can
    /// use (the `toml_config` fuzz target's property): finite distances
    /// and waypoints, a positive step count. Terrain names are the plant
    /// file's, checked by [`Scenario::prepare`].
    fn check_values(&self) -> anyhow::Result<()> {
        for (i, c) in self.terrain_changes.iter().enumerate() {
            anyhow::ensure!(
                c.at_m.is_finite() && c.at_m >= 0.0,
                "scenario: `terrain_changes[{i}].at_m` must be finite and >= 0, not {}",
                c.at_m
            );
        }
        if let Some(w) = &self.course.waypoints {
            if let Some(i) = w.iter().position(|p| !p.iter().all(|x| x.is_finite())) {
                anyhow::bail!("scenario: `course.waypoints[{i}]` is not finite");
            }
        }
        anyhow::ensure!(self.max_steps > 0, "scenario: `max_steps` must be > 0");
        Ok(())
    }

    /// Reads a scenario file.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the scenario {}", path.display()))?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::from_toml_str(&text, base).with_context(|| format!("scenario {}", path.display()))
    }

    /// The variant named by `variant`.
    pub fn variant(&self) -> anyhow::Result<Variant> {
        Variant::ALL
            .into_iter()
            .find(|v| v.name() == self.variant)
            .with_context(|| {
                format!(
                    "`variant` {:?} is not one of BLR, DNN, BLR-DNN, MM",
                    self.variant
                )
            })
    }

    fn path(&self, p: &Path) -> PathBuf {
        if p.is_absolute() {
            p.to_path_buf()
        } else {
            self.base.join(p)
        }
    }

    /// The course's waypoints.
    pub fn course_points(&self) -> anyhow::Result<Vec<[f64; 2]>> {
        let c = &self.course;
        match (&c.preset, &c.waypoints, &c.csv) {
            (Some(p), None, None) => match p.as_str() {
                "test" => Ok(test_course()),
                "tuning" => Ok(tuning_course()),
                "saturation" => Ok(saturation_course()),
                other => anyhow::bail!(
                    "`course.preset` {other:?} is not `test`, `tuning` or `saturation`"
                ),
            },
            (None, Some(w), None) => Ok(w.clone()),
            (None, None, Some(file)) => read_course_csv(&self.path(file)),
            _ => anyhow::bail!("`course` needs exactly one of `preset`, `waypoints`, `csv`"),
        }
    }

    /// The plant file's configuration, or the defaults.
    pub fn plant(&self) -> anyhow::Result<PlantConfig> {
        PlantConfig::load_or_default(self.plant.as_ref().map(|p| self.path(p)).as_deref())
    }

    /// Everything a run needs: the plant, the models and one run
    /// configuration per seed (with the default weights).
    pub fn prepare(&self) -> anyhow::Result<Prepared> {
        let plant = self.plant()?;
        let terrain = |name: &str| {
            plant
                .terrains
                .get(name)
                .cloned()
                .with_context(|| format!("terrain {name:?} is not training, test or snow"))
        };
        let start = terrain(&self.terrain)?;
        let changes = self
            .terrain_changes
            .iter()
            .map(|c| {
                Ok(TerrainChange {
                    at_m: c.at_m,
                    terrain: terrain(&c.terrain)?,
                })
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        let course = self.course_points()?;
        let models = match &self.models {
            Some(p) => {
                let p = self.path(p);
                let file = ModelFile::load(&p)
                    .with_context(|| format!("loading the model file {}", p.display()))?;
                ModelSet::from_model_file(&file)?
            }
            None => crate::learning::jobs::train_on_plant(
                &plant,
                self.training.samples,
                self.training.epochs,
                self.training.seed,
            )?,
        };
        let speed_profile = self.controller.speed_profile()?;
        let runs = self
            .seeds
            .iter()
            .map(|&seed| RunConfig {
                terrain_changes: changes.clone(),
                switch_handover: self.controller.switch_handover,
                feature_bounds: self.controller.feature_bounds,
                speed_profile,
                ..RunConfig::on(&plant, start.clone(), course.clone(), self.max_steps, seed)
            })
            .collect();
        Ok(Prepared {
            variant: self.variant()?,
            models,
            runs,
        })
    }
}

/// A scenario ready to drive.
#[derive(Debug, Clone)]
pub struct Prepared {
    /// The variant.
    pub variant: Variant,
    /// Its models.
    pub models: ModelSet,
    /// One run per seed.
    pub runs: Vec<RunConfig>,
}

/// One seed's run of a scenario: every step, its analysis and the names of
/// the variant's candidates.
#[derive(Debug, Clone)]
pub struct LoggedRun {
    /// The plant seed.
    pub seed: u64,
    /// Every step.
    pub records: Vec<crate::running::closed_loop::StepRecord>,
    /// Scored with the default weights.
    pub analysis: crate::running::metrics::RunAnalysis,
    /// The candidates' names (for the posterior columns).
    pub candidates: Vec<&'static str>,
}

impl Prepared {
    /// Drives every seed with the SMPC weights `weights`; the summaries
    /// score every run with the default weights, so that runs with other
    /// weights stay comparable.
    pub fn drive(&self, weights: &CostWeights<f64>) -> anyhow::Result<Vec<RunSummary>> {
        Ok(self
            .drive_logged(weights)?
            .into_iter()
            .map(|r| r.analysis.summary)
            .collect())
    }

    /// [`Prepared::drive`], keeping every run's steps.
    pub fn drive_logged(&self, weights: &CostWeights<f64>) -> anyhow::Result<Vec<LoggedRun>> {
        let limits = self.models.command_limits::<f64>()?;
        self.runs
            .iter()
            .map(|cfg| {
                let cfg = RunConfig {
                    weights: *weights,
                    ..cfg.clone()
                };
                let (records, candidates) = crate::running::closed_loop::run_variant(
                    &self.models,
                    self.variant,
                    limits,
                    &cfg,
                )?;
                let analysis = analyse(self.variant.name(), &records, &cfg.course, &cfg.scoring())?;
                Ok(LoggedRun {
                    seed: cfg.seed,
                    records,
                    analysis,
                    candidates,
                })
            })
            .collect()
    }
}

/// A course CSV: a header with `x` and `y`, one waypoint per row.
pub fn read_course_csv(path: &Path) -> anyhow::Result<Vec<[f64; 2]>> {
    let mut reader = csv::ReaderBuilder::new()
        .trim(csv::Trim::All)
        .comment(Some(b'#'))
        .from_path(path)
        .with_context(|| format!("reading the course {}", path.display()))?;
    let headers = reader.headers()?.clone();
    let column = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .with_context(|| format!("{}: no column `{name}`", path.display()))
    };
    let (x, y) = (column("x")?, column("y")?);
    let mut points = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let record = record?;
        let value = |c: usize, name: &str| -> anyhow::Result<f64> {
            let text = record.get(c).unwrap_or("");
            let v: f64 = text.parse().with_context(|| {
                format!(
                    "{} line {}: `{name}` {text:?} is not a number",
                    path.display(),
                    i + 2
                )
            })?;
            anyhow::ensure!(
                v.is_finite(),
                "{} line {}: `{name}` is not finite",
                path.display(),
                i + 2
            );
            Ok(v)
        };
        points.push([value(x, "x")?, value(y, "y")?]);
    }
    Ok(points)
}

/// The SMPC weights as the TOML file `tune` writes and `--weights` reads.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WeightsFile {
    /// The weights.
    pub weights: CostWeights<f64>,
}

impl WeightsFile {
    /// Reads a weights file; every weight must be finite and `≥ 0`.
    pub fn load(path: &Path) -> anyhow::Result<CostWeights<f64>> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading the weights {}", path.display()))?;
        let file: Self =
            toml::from_str(&text).with_context(|| format!("weights file {}", path.display()))?;
        let w = file.weights;
        infeat::smpc::SmpcConfig {
            weights: w,
            ..infeat::smpc::SmpcConfig::default()
        }
        .validate()
        .map_err(|e| {
            anyhow::anyhow!(
                "weights file {}: {e} (every weight must be finite and ≥ 0)",
                path.display()
            )
        })?;
        Ok(w)
    }

    /// [`WeightsFile::load`] of `path`, or the default weights without one.
    pub fn load_or_default(path: Option<&Path>) -> anyhow::Result<CostWeights<f64>> {
        path.map_or_else(
            || Ok(infeat::smpc::SmpcConfig::<f64>::default().weights),
            Self::load,
        )
    }

    /// The file's text.
    pub fn to_toml(weights: &CostWeights<f64>) -> anyhow::Result<String> {
        toml::to_string(&Self { weights: *weights }).context("serialising the weights")
    }
}
