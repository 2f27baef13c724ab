//! Stages 1 and 2 of a scenario: the set-up on a clean wire, then the
//! drive, sample by sample, with the host's estimates and requests
//! through the scenario's faults.

use std::panic::{catch_unwind, AssertUnwindSafe};

use anyhow::{bail, Context};
use infeat::protocol::message::{
    command_flags, CommandMsg, HostMessage, Mode, StateEstimate, UploadKind,
};
use infeat::protocol::{encode_path, path_upload_len};
use infeat::{State, Twist};

use crate::running::closed_loop::StepRecord;
use crate::wire::drive::{report_of, FLOOD_WATCHDOG_SAMPLES};
use crate::world::course::{course_start, test_course};
use crate::world::plant::Plant;

use super::bench::{Bench, Heard};
use super::requests::{plan_requests, upload_messages, RequestPlan};
use super::scenarios::{Course, EstimateFault, PlantFault, Scenario};
use super::score::{score, Score};
use super::{CommandStep, FaultEntry, FaultsConfig, DT, DT_US, TICK_US};

/// The scenario's course.
pub fn course_of(c: Course) -> Vec<[f64; 2]> {
    match c {
        Course::Test => test_course(),
        Course::Hairpin => {
            let r = 1.0;
            let mut pts: Vec<[f64; 2]> = (0..=6).map(|i| [2.5 * f64::from(i), 0.0]).collect();
            for k in 1..16 {
                let a = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * f64::from(k) / 16.0;
                pts.push([15.0 + r * a.cos(), r + r * a.sin()]);
            }
            pts.extend((0..=6).rev().map(|i| [2.5 * f64::from(i), 2.0 * r]));
            pts
        }
        Course::SelfCrossing => {
            // Gerono's lemniscate, 24 m wide, once round from its crossing.
            let n = 96;
            (0..=n)
                .map(|k| {
                    let t = std::f64::consts::TAU * f64::from(k) / f64::from(n);
                    [12.0 * t.sin(), 6.0 * t.sin() * t.cos()]
                })
                .collect()
        }
    }
}

/// The host's side of supervision: a node whose watchdog stopped it, or
/// that is not in `Start`, is started again.
pub(super) fn supervise(b: &mut Bench, last: Option<&CommandMsg>) {
    let Some(c) = last else {
        return;
    };
    let mode = (c.flags >> command_flags::NODE_MODE_SHIFT) & command_flags::NODE_MODE_MASK;
    if c.flags & command_flags::WATCHDOG != 0 || mode != Mode::Start.code() {
        b.send(&HostMessage::Mode(Mode::Start), 0);
    }
}

/// The estimate of sample `k` after the scenario's estimate faults.
pub(super) fn estimate_of(
    m: &State<f64>,
    k: usize,
    s: &Scenario,
    b: &mut Bench,
    frozen: &mut Option<StateEstimate>,
) -> StateEstimate {
    let t = k as f64 * DT;
    let mut e = StateEstimate {
        stamp_us: k as u64 * DT_US,
        pose: [m.pose.x as f32, m.pose.y as f32, m.pose.theta as f32],
        twist: [m.twist.v as f32, m.twist.omega as f32],
        std: None,
    };
    match s.estimate {
        // The draws happen in the guards, once per estimate.
        EstimateFault::Outliers {
            probability,
            jump_m,
        } if b.up.chance() < probability => {
            b.injected += 1;
            let a = b.up.angle();
            e.pose[0] += (jump_m * a.cos()) as f32;
            e.pose[1] += (jump_m * a.sin()) as f32;
        }
        EstimateFault::NotANumber { probability, burst }
            if burst.contains(t) || b.up.chance() < probability =>
        {
            b.injected += 1;
            e.pose[0] = f32::NAN;
        }
        EstimateFault::Frozen(w) => {
            if w.contains(t) {
                if let Some(f) = frozen {
                    b.injected += 1;
                    // A frozen estimator still publishes, with fresh stamps.
                    return StateEstimate {
                        stamp_us: e.stamp_us,
                        ..*f
                    };
                }
            }
            *frozen = Some(e);
        }
        _ => {}
    }
    e
}

/// Sends the estimate through the scenario's duplication, delay or
/// reordering.
pub(super) fn send_estimate(
    b: &mut Bench,
    s: &Scenario,
    e: StateEstimate,
    held_back: &mut Option<Vec<Vec<u8>>>,
) {
    let msg = HostMessage::State(e);
    match s.estimate {
        EstimateFault::Duplicated(p) => {
            let twice = b.up.chance() < p;
            b.injected += usize::from(twice);
            for f in b.frames_of(&msg) {
                for _ in 0..(1 + usize::from(twice)) {
                    let mut out = Vec::new();
                    b.up.pass(&f, &mut out);
                    b.queue(out, 0);
                }
            }
        }
        EstimateFault::Delayed {
            probability,
            delay_ms,
        } => {
            let late = b.up.chance() < probability;
            b.injected += usize::from(late);
            b.send(&msg, if late { delay_ms * 1000 } else { 0 });
        }
        EstimateFault::Reordered(p) => {
            // Framed now, numbered now: held back, it arrives after a newer
            // frame, as a link that reorders delivers it.
            let frames = b.frames_of(&msg);
            if let Some(h) = held_back.take() {
                b.pass_all(frames);
                b.pass_all(h);
            } else if b.up.chance() < p {
                b.injected += 1;
                *held_back = Some(frames);
            } else {
                b.pass_all(frames);
            }
        }
        _ => b.send(&msg, 0),
    }
}

/// A tick of the bench, and what the host heard in it taken in.
fn listen(
    b: &mut Bench,
    applied: &mut Option<CommandMsg>,
    applied_count: &mut usize,
    plan: Option<&mut RequestPlan>,
) {
    b.tick();
    let heard = std::mem::take(&mut b.heard);
    absorb(&heard, applied, applied_count, plan);
}

/// Takes what the host heard: the last command reaches the drive, and the
/// answers to the scenario's request are scored.
pub(super) fn absorb(
    heard: &[Heard],
    applied: &mut Option<CommandMsg>,
    applied_count: &mut usize,
    mut plan: Option<&mut RequestPlan>,
) {
    for h in heard {
        match *h {
            Heard::Command(c) => {
                *applied = Some(c);
                *applied_count += 1;
            }
            Heard::Ack { id } | Heard::Nack { id, .. } => {
                let Some(p) = plan.as_deref_mut() else {
                    continue;
                };
                if id != p.answered_id {
                    continue;
                }
                let i = p.answers;
                p.answers += 1;
                if i < p.bad_sent {
                    if matches!(*h, Heard::Nack { code, .. } if code == p.expected.code()) {
                        p.refused += 1;
                    }
                } else if i == p.bad_sent && p.good_sent {
                    p.good_accepted = Some(matches!(h, Heard::Ack { .. }));
                }
            }
        }
    }
}

/// A scenario's entry, or the panic it ended in.
pub(super) fn run_scenario(s: &Scenario, cfg: &FaultsConfig) -> anyhow::Result<FaultEntry> {
    match catch_unwind(AssertUnwindSafe(|| drive(s, cfg))) {
        Ok(r) => r,
        Err(p) => Ok(panicked(s, panic_message(p.as_ref()))),
    }
}

/// The text of a caught panic.
pub(super) fn panic_message(p: &(dyn std::any::Any + Send)) -> String {
    p.downcast_ref::<String>()
        .cloned()
        .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_owned()))
        .unwrap_or_else(|| "a panic without a message".into())
}

/// The entry of a scenario that ended in a panic.
pub(super) fn panicked(s: &Scenario, msg: String) -> FaultEntry {
    FaultEntry {
        name: s.name.into(),
        summary: s.summary.into(),
        link: s.link,
        completed: false,
        lateral_max_m: f64::NAN,
        constraint_violations: 0,
        commands: 0,
        commands_out_of_limits: 0,
        max_command_step: CommandStep::default(),
        command_step_limit: CommandStep::default(),
        panics: 1,
        panic_message: Some(msg),
        safe_stops: 0,
        stop_due: s.stop_due,
        recovery_s: None,
        unrecovered_stops: 0,
        time_s: 0.0,
        progress_m: [0.0, 0.0],
        commands_applied: 0,
        frames_dropped: 0,
        bits_flipped: 0,
        faults_injected: 0,
        node: None,
        requests: None,
        broken_rules: Vec::new(),
    }
}

/// Sends `m` on a clean wire and takes its answer, which must be an ack.
fn request(b: &mut Bench, m: &HostMessage<'_>) -> anyhow::Result<()> {
    b.send_clean(m);
    b.await_reply();
    b.tick();
    match b.heard.pop() {
        Some(Heard::Ack { .. }) => Ok(()),
        other => bail!("setting up: message {:#04x} answered {other:?}", m.id()),
    }
}

/// Stage 1: the course and the start, on a clean wire. The firmware in
/// QEMU also describes itself (its configuration is what the scoring and
/// the requests read); under a flood its watchdog is widened as the HIL's
/// flood run widens it, since QEMU hands it the bytes at the host's pace.
pub(super) fn set_up(b: &mut Bench, course: &[[f64; 2]], flood: bool) -> anyhow::Result<()> {
    let mut data = vec![0u8; path_upload_len(course.len())];
    encode_path(course, &mut data).map_err(|e| anyhow::anyhow!("course: {e}"))?;
    for m in &upload_messages(UploadKind::Path, &data, 0) {
        request(b, m)?;
    }
    if b.is_chip() {
        let mut config = b
            .describe()
            .context("no description from the firmware")?
            .current;
        if flood {
            config.watchdog_samples = FLOOD_WATCHDOG_SAMPLES;
            request(b, &HostMessage::Config(config))?;
        }
        if let Some(chip) = b.chip() {
            chip.config = Some(config);
        }
    }
    request(b, &HostMessage::Mode(Mode::Start))?;
    b.heard.clear();
    Ok(())
}

/// Stages 2 and 3 on the in-process node.
pub(super) fn drive(s: &Scenario, cfg: &FaultsConfig) -> anyhow::Result<FaultEntry> {
    let mut b = Bench::new(s.link, s.link_faults, cfg.seed)?;
    drive_on(&mut b, s, cfg).map(|(entry, _)| entry)
}

/// The sample at which the firmware, which cannot be inspected each sample
/// as the in-process node is, is asked whether the bad requests changed
/// it: half a second after the last of them went out, and before the good
/// one.
fn check_sample(r: &RequestPlan) -> usize {
    let last_bad = r
        .pending
        .iter()
        .map(|(at, _)| *at)
        .filter(|at| *at < r.good_from)
        .max()
        .unwrap_or(0);
    (last_bad + 5).min(r.good_from.saturating_sub(1))
}

/// Stages 2 and 3 on the bench's node: the entry, and the samples as the
/// demo logs its runs (with each step's telemetry).
pub(super) fn drive_on(
    b: &mut Bench,
    s: &Scenario,
    cfg: &FaultsConfig,
) -> anyhow::Result<(FaultEntry, Vec<StepRecord>)> {
    let course = course_of(s.course);
    set_up(b, &course, s.link_faults.flood_bytes > 0)?;

    let mut vehicle = cfg.plant.vehicle;
    if let PlantFault::TorqueLimit(f) = s.plant {
        vehicle.torque_limit *= f;
        b.injected += 1;
    }
    let mut plant = Plant::checked(
        vehicle,
        cfg.plant.terrains.test.clone(),
        course_start(&course),
        cfg.plant.sensing,
        cfg.seed,
    )?;

    let (limits, command_step) = b.command_limits()?;
    let step_limit = CommandStep {
        v: f64::from(command_step[0]),
        omega: f64::from(command_step[1]),
    };
    let mut requests = plan_requests(s, b)?;
    let check_at = requests.as_ref().map(check_sample);
    let before = requests.as_ref().and_then(|_| b.fingerprint());
    let mut unchanged = true;
    let mut checked = false;

    let mut records: Vec<StepRecord> = Vec::new();
    let mut flags: Vec<u8> = Vec::new();
    let mut applied: Option<CommandMsg> = None;
    let mut commands_applied = 0;
    let mut held_back: Option<Vec<Vec<u8>>> = None;
    let mut frozen: Option<StateEstimate> = None;
    let mut finished = false;
    for k in 0..cfg.max_steps {
        let t = k as f64 * DT;
        b.now_us = k as u64 * DT_US;
        if let PlantFault::TerrainChange { at_s, terrain } = s.plant {
            if (t - at_s).abs() < DT / 2.0 {
                let ground = cfg
                    .plant
                    .terrains
                    .get(terrain)
                    .with_context(|| format!("no terrain {terrain:?} in the plant file"))?;
                plant.set_terrain(ground.clone());
                b.injected += 1;
            }
        }
        let truth = plant.state();
        let measured = plant.measure();
        let silent = s.link_faults.host_silent.is_some_and(|w| w.contains(t));
        if !silent {
            supervise(b, applied.as_ref());
            if let Some(r) = requests.as_mut() {
                while r.pending.front().is_some_and(|(at, _)| *at <= k) {
                    if let Some((_, bytes)) = r.pending.pop_front() {
                        let mut out = Vec::new();
                        b.up.pass(&bytes, &mut out);
                        b.queue(out, 0);
                    }
                }
            }
            let flood = s.link_faults.flood_bytes;
            if flood > 0 {
                b.flood(flood / 2);
            }
            let estimate = estimate_of(&measured, k, s, b, &mut frozen);
            send_estimate(b, s, estimate, &mut held_back);
            if flood > 0 {
                b.flood(flood - flood / 2);
            }
            b.await_step();
        }
        b.telemetry = None;
        listen(b, &mut applied, &mut commands_applied, requests.as_mut());
        if b.is_down() {
            break;
        }
        // The drive holds the last command that reached it (zero before
        // the first).
        let cmd = applied.unwrap_or(CommandMsg {
            v: 0.0,
            omega: 0.0,
            answers: 0,
            flags: 0,
        });
        // The telemetry of this sample's step, if one was taken.
        let tele = b.telemetry.take();
        records.push(StepRecord {
            t,
            state: truth,
            measured,
            report: report_of(&cmd, tele.as_ref()),
            step_us: tele.map_or(f64::NAN, |t| f64::from(t.step_us)),
            learned_us: f64::NAN,
            plan_offset: 0,
            log_likelihoods: Vec::new(),
            reference_log_likelihoods: Vec::new(),
            travelled: plant.travelled(),
            predicted_v: None,
            predicted_omega: None,
            predicted_poses: None,
            posterior: Vec::new(),
            online: [[f64::NAN; 3]; 2],
        });
        flags.push(cmd.flags);
        let good_from = requests.as_ref().map_or(0, |r| r.good_from);
        if b.is_chip() {
            if check_at == Some(k) {
                unchanged &= b.fingerprint() == before;
                checked = true;
            }
        } else if k < good_from {
            unchanged &= b.fingerprint() == before;
        }
        if cmd.flags & command_flags::STEP_MODE_MASK == 3 {
            finished = true;
            break;
        }
        plant.step(
            Twist {
                v: f64::from(cmd.v),
                omega: f64::from(cmd.omega),
            },
            DT,
        );
        for j in 1..(DT_US / TICK_US) {
            b.now_us = k as u64 * DT_US + j * TICK_US;
            listen(b, &mut applied, &mut commands_applied, requests.as_mut());
        }
    }
    // A run that ended before the check asks at its end, when the good
    // request has not gone out yet.
    if b.is_chip() && requests.is_some() && !checked && !b.is_down() {
        let good_from = requests.as_ref().map_or(0, |r| r.good_from);
        if records.len() <= good_from {
            unchanged &= b.fingerprint() == before;
        }
    }
    let entry = score(
        s,
        b,
        &course,
        &records,
        &flags,
        Score {
            log: cfg.out.join(format!("{}.csv", s.name)),
            limits,
            step_limit,
            unchanged: unchanged && before.is_some(),
            finished,
            commands_applied,
            requests,
        },
    )?;
    Ok((entry, records))
}
