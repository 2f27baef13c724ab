//! Fault injection: the firmware's node (in `f32`, on the host, on a
//! virtual clock) driven around a course over the serial protocol or the
//! CAN link while the link, the state estimates, the plant or the host's
//! requests misbehave — one run per scenario of [`scenarios::table`].
//!
//! The pipeline of [`run_faults`], per scenario:
//!
//! 1. **set up** over a clean link: the course uploaded, the node started;
//! 2. **drive**: each 100 ms sample the host measures the plant, sends the
//!    estimate (through the scenario's faults) and any request, the node
//!    answers, the plant moves under the last command that reached it
//!    (a drive holds its last command), and the node is polled every
//!    10 ms in between (its watchdog and heartbeat). The host restarts a
//!    node its watchdog stopped, as a supervising host would;
//! 3. **score**: every command the node *sent* (before the link's faults)
//!    against its limits and its per-sample step, the stops and the
//!    recovery, the true path against the course;
//! 4. **judge** each rule of [`Rules`], and write `faults.json` and
//!    `faults.md`.
//!
//! A scenario runs under `catch_unwind`: a panic anywhere in the node is
//! counted in `panics`, not a crash of the run.
//!
//! [`run_faults_on_chip`] runs the same bench against the firmware in QEMU
//! (`on_chip`): the scenarios that stress the step, each also judged by
//! what only the chip shows (its instructions per step, whether it stayed
//! up).

mod bench;
mod chip;
mod drive;
mod on_chip;
mod requests;
mod rules;
pub mod scenarios;
mod score;

use std::path::PathBuf;

use anyhow::{bail, Context};
use serde::Serialize;

use crate::world::plant::PlantConfig;

pub use drive::course_of;
use drive::run_scenario;
pub use on_chip::{chip_markdown, run_faults_on_chip, ChipEntry, ChipReport, Verdict};
pub use rules::Rules;
use scenarios::{LinkKind, Scenario};

const DT_US: u64 = 100_000;
const TICK_US: u64 = 10_000;
const DT: f64 = 0.1;

/// A stop not recovered from this long after it ended breaks the rules, s.
pub const UNRECOVERED_AFTER_S: f64 = 10.0;

/// A run of the table.
#[derive(Debug, Clone)]
pub struct FaultsConfig {
    /// Output directory.
    pub out: PathBuf,
    /// Step limit of each scenario (10 Hz).
    pub max_steps: usize,
    /// Seed of the plant and of the faults.
    pub seed: u64,
    /// The plant (its `test` terrain is driven on).
    pub plant: PlantConfig,
    /// Run only the scenarios whose names contain one of these (all when
    /// empty).
    pub only: Vec<String>,
    /// Whether every scenario must finish its course (a full run: enough
    /// steps for a lap).
    pub require_completion: bool,
    /// The link every scenario is driven over (`None`: each its own). Given,
    /// the table's `can-` scenarios, twins of the others over CAN, are left
    /// out.
    pub link: Option<LinkKind>,
}

impl FaultsConfig {
    /// The full table, a lap each (at most 3 000 steps), seed 1.
    pub fn new(out: PathBuf) -> Self {
        FaultsConfig {
            out,
            max_steps: 3_000,
            seed: 1,
            plant: PlantConfig::default(),
            only: Vec::new(),
            require_completion: true,
            link: None,
        }
    }

    /// The scenarios of the table this run selects, each on the link it is
    /// driven over.
    pub fn selected(&self) -> anyhow::Result<Vec<Scenario>> {
        let table: Vec<Scenario> = scenarios::table()
            .into_iter()
            .filter(|s| {
                self.only.is_empty() || self.only.iter().any(|o| s.name.contains(o.as_str()))
            })
            .filter_map(|s| match self.link {
                None => Some(s),
                Some(_) if s.link == LinkKind::Can => None,
                Some(link) => Some(Scenario { link, ..s }),
            })
            .collect();
        if table.is_empty() {
            bail!("no scenario matches {:?}", self.only);
        }
        Ok(table)
    }
}

/// `[v, ω]` of a command change.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct CommandStep {
    /// m/s.
    pub v: f64,
    /// rad/s.
    pub omega: f64,
}

/// What the host's requests of a scenario got.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RequestOutcome {
    /// Bad requests sent (commits of a bad upload, configurations).
    pub bad_sent: usize,
    /// Of them refused with the expected code.
    pub refused: usize,
    /// The expected code.
    pub expected_code: String,
    /// Whether the models and the configuration were as before after every
    /// bad request.
    pub unchanged: bool,
    /// Whether a good request after them was accepted (`null` when none
    /// was sent).
    pub good_accepted: Option<bool>,
}

/// The node's own counts at the end of a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NodeCounts {
    /// State estimates received.
    pub states: u32,
    /// Controller steps that planned.
    pub steps: u32,
    /// Requests refused.
    pub nacks: u32,
    /// Frames whose payload did not parse.
    pub bad_payloads: u32,
    /// Frames with an unknown id.
    pub unknown_ids: u32,
    /// Watchdog stops.
    pub watchdog_trips: u32,
    /// Estimates dropped as not newer than the newest.
    pub stale_states: u32,
    /// Uploads refused for their authentication.
    pub auth_refused: u32,
    /// Frames or SLCAN lines the link's decoder rejected.
    pub frames_rejected: u32,
}

/// One scenario's line of `faults.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultEntry {
    /// The scenario.
    pub name: String,
    /// What it does.
    pub summary: String,
    /// `serial` or `can`.
    pub link: LinkKind,
    /// Whether the robot finished the course.
    pub completed: bool,
    /// Largest true lateral error, m.
    pub lateral_max_m: f64,
    /// Samples whose true state broke the SMPC's constraints (lateral,
    /// speed, turn rate).
    pub constraint_violations: usize,
    /// Commands the node sent.
    pub commands: usize,
    /// Of them not finite or outside the command limits.
    pub commands_out_of_limits: usize,
    /// Largest change between two consecutive commands the node sent.
    pub max_command_step: CommandStep,
    /// The documented per-sample limit (`command_step` of the controller).
    pub command_step_limit: CommandStep,
    /// Panics (the scenario ends at the first).
    pub panics: usize,
    /// The panic's message.
    pub panic_message: Option<String>,
    /// Controlled stops begun (the fallback's stop ramp or the watchdog).
    pub safe_stops: usize,
    /// Whether the scenario owes one.
    pub stop_due: bool,
    /// From the end of the disturbance until the node has been optimal and
    /// on the path (within 0.25 m) for 10 samples, s (`null`: no
    /// disturbance to recover from, or never recovered — see `broken_rules`).
    pub recovery_s: Option<f64>,
    /// Controlled stops the scenario did not schedule that the node did
    /// not recover from within [`UNRECOVERED_AFTER_S`].
    pub unrecovered_stops: usize,
    /// Time driven, s.
    pub time_s: f64,
    /// Progress along the course at the end, m, and the course's length.
    pub progress_m: [f64; 2],
    /// Commands that reached the drive.
    pub commands_applied: usize,
    /// Frames lost on the link, both ways.
    pub frames_dropped: usize,
    /// Bits flipped on the link, both ways.
    pub bits_flipped: usize,
    /// Estimates the scenario duplicated, delayed, reordered, moved, made
    /// NaN or froze, and changes it made to the plant.
    pub faults_injected: usize,
    /// The node's counts (`null` on the firmware in QEMU, which keeps
    /// them on the chip).
    pub node: Option<NodeCounts>,
    /// The requests' outcome, for the scenarios that make requests.
    pub requests: Option<RequestOutcome>,
    /// Rules broken (empty: all met).
    pub broken_rules: Vec<String>,
}

/// `faults.json`.
#[derive(Debug, Clone, Serialize)]
pub struct FaultsReport {
    /// Step limit of each scenario.
    pub max_steps: usize,
    /// Seed.
    pub seed: u64,
    /// Whether every rule held in every scenario.
    pub all_rules_met: bool,
    /// The scenarios.
    pub scenarios: Vec<FaultEntry>,
}

/// Runs the table and writes `faults.json` and `faults.md` to `cfg.out`.
pub fn run_faults(cfg: &FaultsConfig) -> anyhow::Result<FaultsReport> {
    std::fs::create_dir_all(&cfg.out).with_context(|| format!("creating {}", cfg.out.display()))?;
    let table = cfg.selected()?;
    let rules = Rules {
        require_completion: cfg.require_completion,
    };
    let mut entries = Vec::with_capacity(table.len());
    for (i, scenario) in table.iter().enumerate() {
        let t0 = std::time::Instant::now();
        let mut entry =
            run_scenario(scenario, cfg).with_context(|| format!("scenario {}", scenario.name))?;
        entry.broken_rules = rules.broken(&entry, scenario);
        eprintln!(
            "faults: [{}/{}] {:<30} {} in {:.1} s",
            i + 1,
            table.len(),
            scenario.name,
            if entry.broken_rules.is_empty() {
                "rules met".to_owned()
            } else {
                format!("BROKEN: {}", entry.broken_rules.join("; "))
            },
            t0.elapsed().as_secs_f64()
        );
        entries.push(entry);
    }
    let report = FaultsReport {
        max_steps: cfg.max_steps,
        seed: cfg.seed,
        all_rules_met: entries.iter().all(|e| e.broken_rules.is_empty()),
        scenarios: entries,
    };
    let json = cfg.out.join("faults.json");
    std::fs::write(&json, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("writing {}", json.display()))?;
    let md = cfg.out.join("faults.md");
    std::fs::write(&md, markdown(&report)).with_context(|| format!("writing {}", md.display()))?;
    Ok(report)
}

/// The table as Markdown.
pub fn markdown(r: &FaultsReport) -> String {
    let mut s = String::from(
        "| scenario | link | completed | lateral max m | violations | out of limits | max step v, ω | panics | stops (due) | recovery s | rules |\n\
         |---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for e in &r.scenarios {
        s += &format!(
            "| {} | {} | {} | {:.3} | {} | {} of {} | {:.3}, {:.3} | {} | {}{} | {} | {} |\n",
            e.name,
            match e.link {
                LinkKind::Serial => "serial",
                LinkKind::Can => "CAN",
            },
            if e.completed { "yes" } else { "no" },
            e.lateral_max_m,
            e.constraint_violations,
            e.commands_out_of_limits,
            e.commands,
            e.max_command_step.v,
            e.max_command_step.omega,
            e.panics,
            e.safe_stops,
            if e.stop_due { " (due)" } else { "" },
            e.recovery_s.map_or("–".to_owned(), |r| format!("{r:.1}")),
            if e.broken_rules.is_empty() {
                "met".to_owned()
            } else {
                format!("**broken**: {}", e.broken_rules.join("; "))
            },
        );
    }
    s
}
