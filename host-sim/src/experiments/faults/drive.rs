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
use crate::wire::drive::report_of;
use crate::world::course::{course_start, test_course};
use crate::world::plant::Plant;

use super::bench::{Bench, Heard};
use super::requests::{plan_requests, upload_messages, RequestPlan};
use super::scenarios::{Course, EstimateFault, PlantFault, Scenario};
use super::score::{score, Score};
use super::{CommandStep, FaultEntry, FaultsConfig, NodeCounts, DT, DT_US, TICK_US};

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
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                .unwrap_or_else(|| "a panic without a message".into());
            Ok(FaultEntry {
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
                node: NodeCounts {
                    states: 0,
                    steps: 0,
                    nacks: 0,
                    bad_payloads: 0,
                    unknown_ids: 0,
                    watchdog_trips: 0,
                    stale_states: 0,
                    auth_refused: 0,
                    frames_rejected: 0,
                },
                requests: None,
                broken_rules: Vec::new(),
            })
        }
    }
}

/// Stage 1: the course and the start, on a clean wire.
pub(super) fn set_up(b: &mut Bench, course: &[[f64; 2]]) -> anyhow::Result<()> {
    let mut data = vec![0u8; path_upload_len(course.len())];
    encode_path(course, &mut data).map_err(|e| anyhow::anyhow!("course: {e}"))?;
    let msgs = upload_messages(UploadKind::Path, &data, 0);
    for m in msgs.iter().chain([&HostMessage::Mode(Mode::Start)]) {
        b.send_clean(m);
        b.tick();
        match b.heard.pop() {
            Some(Heard::Ack { .. }) => {}
            other => bail!("setting up: message {:#04x} answered {other:?}", m.id()),
        }
    }
    b.heard.clear();
    Ok(())
}

/// Stages 2 and 3.
pub(super) fn drive(s: &Scenario, cfg: &FaultsConfig) -> anyhow::Result<FaultEntry> {
    let course = course_of(s.course);
    let mut b = Bench::new(s.link, s.link_faults, cfg.seed)?;
    set_up(&mut b, &course)?;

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

    let config = *b.node.controller().config();
    let limits = config.command_limits;
    let step_limit = CommandStep {
        v: f64::from(config.command_step[0]),
        omega: f64::from(config.command_step[1]),
    };
    let mut requests = plan_requests(s, &mut b)?;
    let before = b.fingerprint();
    let mut unchanged = true;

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
            supervise(&mut b, applied.as_ref());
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
            let estimate = estimate_of(&measured, k, s, &mut b, &mut frozen);
            send_estimate(&mut b, s, estimate, &mut held_back);
            if flood > 0 {
                b.flood(flood - flood / 2);
            }
        }
        listen(
            &mut b,
            &mut applied,
            &mut commands_applied,
            requests.as_mut(),
        );
        // The drive holds the last command that reached it (zero before
        // the first).
        let cmd = applied.unwrap_or(CommandMsg {
            v: 0.0,
            omega: 0.0,
            answers: 0,
            flags: 0,
        });
        records.push(StepRecord {
            t,
            state: truth,
            measured,
            report: report_of(&cmd, None),
            step_us: f64::NAN,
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
        if requests.as_ref().is_some_and(|r| k < r.good_from) {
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
            listen(
                &mut b,
                &mut applied,
                &mut commands_applied,
                requests.as_mut(),
            );
        }
    }
    score(
        s,
        &b,
        &course,
        &records,
        &flags,
        Score {
            log: cfg.out.join(format!("{}.csv", s.name)),
            limits,
            step_limit,
            unchanged,
            finished,
            commands_applied,
            requests,
        },
    )
}
