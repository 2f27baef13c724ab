//! The fault table against the firmware in QEMU: each scenario that can
//! run there is driven by the same bench, judged by the same [`Rules`],
//! and also held to what only the chip shows — its instructions per step
//! (from the node's telemetry, as the HIL reads them), its deadline, and
//! whether it stayed up and answered every estimate. One boot of QEMU per
//! scenario, as the in-process table makes one node per scenario.
//!
//! Writes `faults-qemu.json` and `faults-qemu.md`, and per scenario its
//! log (`NAME.csv`, as in-process) and `NAME.steps.csv` (each step's
//! instructions, as the HIL's `steps.csv`).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path as FsPath;
use std::time::{Duration, Instant};

use anyhow::Context;
use infeat::protocol::message::{HostMessage, Mode};
use serde::Serialize;

use crate::running::closed_loop::StepRecord;
use crate::wire::firmware::{build_firmware, write_steps_csv, StepFigures, BOARD, MAX_LIMIT};
use crate::wire::session::Booted;

use super::bench::{Bench, Heard};
use super::chip::Chip;
use super::drive::{drive_on, panic_message, panicked, run_scenario};
use super::scenarios::{on_chip, stresses_the_step, LinkKind, Scenario};
use super::{FaultEntry, FaultsConfig, Rules};

/// A scenario's outcome on the chip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Verdict {
    /// Every rule held.
    Pass,
    /// A rule broke.
    Fail,
    /// Not run on the chip (`not_run` says why).
    NotRun,
}

/// One scenario's line of `faults-qemu.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ChipEntry {
    /// The scenario.
    pub name: String,
    /// What it does.
    pub summary: String,
    /// The link it was driven over.
    pub link: LinkKind,
    /// The table's rules and the chip's (the firmware stayed up and
    /// answered every estimate).
    pub verdict: Verdict,
    /// Why it was not run on the chip (`null`: it ran).
    pub not_run: Option<String>,
    /// Rules broken (empty: all met).
    pub broken_rules: Vec<String>,
    /// Samples driven.
    pub steps: usize,
    /// Instructions per step over every step the node timed (any mode):
    /// count, percentiles, deadline misses (`null`: none timed).
    pub instructions: Option<StepFigures>,
    /// The largest step within [`MAX_LIMIT`] (8 M instructions).
    pub max_within_limit: Option<bool>,
    /// Estimates the firmware did not answer.
    pub unanswered: usize,
    /// Whether the firmware stayed up: no reset (none of the table's
    /// faults has a reset as its documented response), and it answered
    /// the stop at the end.
    pub firmware_up: bool,
    /// What ended the link, if it ended.
    pub down_reason: Option<String>,
    /// The control loop's stack peak the firmware reported at the stop,
    /// bytes.
    pub stack_peak_run_bytes: Option<u64>,
    /// Whether the firmware did what the in-process node did on the same
    /// scenario: the same commands (count, limits, steps, stops), the same
    /// recovery, requests and path (lateral maximum and progress, exactly).
    pub agrees_with_in_process: Option<bool>,
    /// The in-process node's largest lateral error on it, m.
    pub in_process_lateral_max_m: Option<f64>,
    /// Host time the scenario took, s.
    pub host_s: f64,
    /// The scenario's entry as the in-process table scores it (its node
    /// counts `null`: they stay on the chip).
    pub entry: Option<FaultEntry>,
}

/// `faults-qemu.json`.
#[derive(Debug, Clone, Serialize)]
pub struct ChipReport {
    /// `"qemu"`.
    pub target: String,
    /// The board QEMU models.
    pub board: String,
    /// The link every scenario was driven over (`null`: each its own).
    pub link: Option<LinkKind>,
    /// Step limit of each scenario.
    pub max_steps: usize,
    /// Seed.
    pub seed: u64,
    /// Whether every scenario that ran met every rule.
    pub all_rules_met: bool,
    /// The largest step over every scenario that ran, instructions.
    pub instructions_per_step_max: Option<f64>,
    /// The limit every step is held to, instructions.
    pub max_limit: f64,
    /// Whether every step of every scenario was within it.
    pub max_limit_met: Option<bool>,
    /// The scenarios, those not run included.
    pub scenarios: Vec<ChipEntry>,
}

/// Runs the table's scenarios against the firmware in QEMU (built from
/// `firmware_dir`): those that stress the step when `cfg.only` is empty,
/// else those it names; the others of the selection are listed as not run,
/// with the reason.
pub fn run_faults_on_chip(cfg: &FaultsConfig, firmware_dir: &FsPath) -> anyhow::Result<ChipReport> {
    std::fs::create_dir_all(&cfg.out).with_context(|| format!("creating {}", cfg.out.display()))?;
    let table = cfg.selected()?;
    let elf = build_firmware(firmware_dir)?;
    let rules = Rules {
        require_completion: cfg.require_completion,
    };
    let mut entries = Vec::with_capacity(table.len());
    for (i, s) in table.iter().enumerate() {
        let why_not = match on_chip(s) {
            Err(why) => Some(why.to_owned()),
            Ok(()) if cfg.only.is_empty() && !stresses_the_step(s) => Some(
                "not a stress of the step: run in-process only by default \
                 (`--only NAME` runs it on the chip)"
                    .to_owned(),
            ),
            Ok(()) => None,
        };
        let entry = match why_not {
            Some(why) => not_run(s, why),
            None => {
                run_one(s, cfg, &elf, &rules).with_context(|| format!("scenario {}", s.name))?
            }
        };
        eprintln!(
            "faults (qemu): [{}/{}] {}",
            i + 1,
            table.len(),
            progress(&entry)
        );
        entries.push(entry);
    }
    let ran: Vec<&ChipEntry> = entries.iter().filter(|e| e.not_run.is_none()).collect();
    let max = ran
        .iter()
        .filter_map(|e| e.instructions.map(|f| f.max))
        .reduce(f64::max);
    let report = ChipReport {
        target: "qemu".into(),
        board: BOARD.into(),
        link: cfg.link,
        max_steps: cfg.max_steps,
        seed: cfg.seed,
        all_rules_met: ran.iter().all(|e| e.verdict == Verdict::Pass),
        instructions_per_step_max: max,
        max_limit: MAX_LIMIT,
        max_limit_met: max.map(|m| m <= MAX_LIMIT),
        scenarios: entries,
    };
    let json = cfg.out.join("faults-qemu.json");
    std::fs::write(&json, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("writing {}", json.display()))?;
    let md = cfg.out.join("faults-qemu.md");
    std::fs::write(&md, chip_markdown(&report))
        .with_context(|| format!("writing {}", md.display()))?;
    Ok(report)
}

fn not_run(s: &Scenario, why: String) -> ChipEntry {
    ChipEntry {
        name: s.name.into(),
        summary: s.summary.into(),
        link: s.link,
        verdict: Verdict::NotRun,
        not_run: Some(why),
        broken_rules: Vec::new(),
        steps: 0,
        instructions: None,
        max_within_limit: None,
        unanswered: 0,
        firmware_up: true,
        down_reason: None,
        stack_peak_run_bytes: None,
        agrees_with_in_process: None,
        in_process_lateral_max_m: None,
        host_s: 0.0,
        entry: None,
    }
}

/// What the drive left of the firmware.
struct Ending {
    records: Vec<StepRecord>,
    unanswered: usize,
    up: bool,
    down_reason: Option<String>,
    stack_peak: Option<u64>,
    per_ns: f64,
}

/// One scenario on a fresh boot of the firmware.
fn run_one(
    s: &Scenario,
    cfg: &FaultsConfig,
    elf: &FsPath,
    rules: &Rules,
) -> anyhow::Result<ChipEntry> {
    let t0 = Instant::now();
    // In-process first: the chip's log then replaces its `NAME.csv`.
    let reference = run_scenario(s, cfg)?;
    let fw = Booted::boot(elf, s.link == LinkKind::Can)?;
    let mut bench = Bench::on_chip(Chip::new(fw), s.link, s.link_faults, cfg.seed);
    let driven = catch_unwind(AssertUnwindSafe(|| drive_on(&mut bench, s, cfg)));
    // A scenario the firmware could not be driven through (no answer in
    // the set-up, say) fails, and the table goes on.
    let mut not_driven = None;
    let (mut entry, records) = match driven {
        Ok(Ok(r)) => r,
        Ok(Err(e)) => {
            not_driven = Some(format!("not driven: {e:#}"));
            let mut entry = panicked(s, String::new());
            (entry.panics, entry.panic_message) = (0, None);
            (entry, Vec::new())
        }
        Err(p) => (panicked(s, panic_message(p.as_ref())), Vec::new()),
    };
    let end = finish(&mut bench, records)?;
    entry.broken_rules = rules.broken(&entry, s);
    entry.broken_rules.extend(not_driven);
    if !end.up {
        entry.broken_rules.push(format!(
            "the firmware went down: {}",
            end.down_reason
                .as_deref()
                .unwrap_or("it did not answer the stop")
        ));
    }
    if end.unanswered > 0 {
        entry
            .broken_rules
            .push(format!("{} estimates unanswered", end.unanswered));
    }
    let instructions = StepFigures::of(end.per_ns, &end.records);
    write_steps_csv(
        &cfg.out.join(format!("{}.steps.csv", s.name)),
        end.per_ns,
        &end.records,
    )?;
    Ok(ChipEntry {
        name: s.name.into(),
        summary: s.summary.into(),
        link: s.link,
        verdict: if entry.broken_rules.is_empty() {
            Verdict::Pass
        } else {
            Verdict::Fail
        },
        not_run: None,
        broken_rules: entry.broken_rules.clone(),
        steps: end.records.len(),
        instructions,
        max_within_limit: instructions.map(|f| f.max <= MAX_LIMIT),
        unanswered: end.unanswered,
        firmware_up: end.up,
        down_reason: end.down_reason,
        stack_peak_run_bytes: end.stack_peak,
        agrees_with_in_process: Some(same_run(&entry, &reference)),
        in_process_lateral_max_m: Some(reference.lateral_max_m),
        host_s: t0.elapsed().as_secs_f64(),
        entry: Some(entry),
    })
}

/// Whether two entries of a scenario record the same run of the node.
fn same_run(a: &FaultEntry, b: &FaultEntry) -> bool {
    a.completed == b.completed
        && a.lateral_max_m == b.lateral_max_m
        && a.constraint_violations == b.constraint_violations
        && a.commands == b.commands
        && a.commands_out_of_limits == b.commands_out_of_limits
        && a.max_command_step == b.max_command_step
        && a.panics == b.panics
        && a.safe_stops == b.safe_stops
        && a.recovery_s == b.recovery_s
        && a.time_s == b.time_s
        && a.progress_m == b.progress_m
        && a.commands_applied == b.commands_applied
        && a.requests == b.requests
}

/// Stops the node, and reads whether the firmware answered and is still
/// up, and the stack peak it reports on leaving the start.
fn finish(b: &mut Bench, records: Vec<StepRecord>) -> anyhow::Result<Ending> {
    let mut answered_stop = false;
    if !b.is_down() {
        b.heard.clear();
        b.send_clean(&HostMessage::Mode(Mode::Stop));
        b.await_reply();
        b.tick();
        answered_stop = b.heard.iter().any(|h| matches!(h, Heard::Ack { .. }));
    }
    let chip = b.chip().context("the bench's node is not the chip")?;
    let stack_peak = answered_stop
        .then(|| {
            chip.fw
                .line("infeat-firmware: report", Duration::from_secs(10))
                .ok()
        })
        .flatten()
        .and_then(|l| {
            l.split_whitespace()
                .find_map(|kv| kv.strip_prefix("stack_peak_bytes="))
                .and_then(|v| v.parse().ok())
        });
    let up = chip.fw.up() && chip.down.is_none() && answered_stop;
    Ok(Ending {
        records,
        unanswered: chip.unanswered,
        up,
        down_reason: chip.down.clone(),
        stack_peak,
        per_ns: chip.fw.per_ns,
    })
}

fn mega(x: f64) -> String {
    format!("{:.2} M", x / 1e6)
}

/// A scenario's progress line.
fn progress(e: &ChipEntry) -> String {
    let link = match e.link {
        LinkKind::Serial => "serial",
        LinkKind::Can => "CAN",
    };
    match (&e.not_run, e.instructions) {
        (Some(why), _) => format!("{:<30} {link:<6} not run: {why}", e.name),
        (None, f) => format!(
            "{:<30} {link:<6} {}, {} steps, max {} instructions per step ({} 8 M), {} deadline misses, firmware {}, in {:.1} s",
            e.name,
            if e.broken_rules.is_empty() {
                "rules met".to_owned()
            } else {
                format!("BROKEN: {}", e.broken_rules.join("; "))
            },
            e.steps,
            f.map_or("–".into(), |f| mega(f.max)),
            if e.max_within_limit == Some(true) { "within" } else { "over" },
            f.map_or(0, |f| f.deadline_misses),
            if e.firmware_up { "up" } else { "DOWN" },
            e.host_s
        ),
    }
}

/// The table as Markdown.
pub fn chip_markdown(r: &ChipReport) -> String {
    let mut s = format!(
        "Fault scenarios against the firmware in QEMU ({}), {} steps at most, seed {}: \
         instructions per step over every step the node timed, a step over 8 M breaks the \
         budget, not a rule.\n\n\
         | scenario | link | verdict | steps | instructions p50 / p99 / max | max ≤ 8 M | deadline misses | firmware up | as in-process | rules, or why not run |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
        BOARD, r.max_steps, r.seed
    );
    for e in &r.scenarios {
        let link = match e.link {
            LinkKind::Serial => "serial",
            LinkKind::Can => "CAN",
        };
        if let Some(why) = &e.not_run {
            s += &format!(
                "| {} | {link} | not run | – | – | – | – | – | – | {why} |\n",
                e.name
            );
            continue;
        }
        let f = e.instructions;
        s += &format!(
            "| {} | {link} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
            e.name,
            match e.verdict {
                Verdict::Pass => "pass",
                Verdict::Fail => "**fail**",
                Verdict::NotRun => "not run",
            },
            e.steps,
            f.map_or("–".into(), |f| format!(
                "{} / {} / {}",
                mega(f.p50),
                mega(f.p99),
                mega(f.max)
            )),
            match e.max_within_limit {
                Some(true) => "yes",
                Some(false) => "**no**",
                None => "–",
            },
            f.map_or("–".into(), |f| f.deadline_misses.to_string()),
            if e.firmware_up { "yes" } else { "**no**" },
            match e.agrees_with_in_process {
                Some(true) => "yes",
                Some(false) => "**no**",
                None => "–",
            },
            if e.broken_rules.is_empty() {
                "met".to_owned()
            } else {
                format!("**broken**: {}", e.broken_rules.join("; "))
            },
        );
    }
    s
}
