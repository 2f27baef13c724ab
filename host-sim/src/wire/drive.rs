//! The lockstep drive: the course uploaded and the node started over the
//! serial protocol or as CAN frames, then one state estimate per 100 ms
//! sample, the plant stepped with the command that answers it, and the
//! node stopped. The plant waits for each command, so the result does not
//! depend on the host's speed.

use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use infeat::controller::{Command as Cmd, MeasurementStatus, StepMode, StepReport};
use infeat::protocol::can::{self, CanFrame};
use infeat::protocol::message::{
    command_flags, CommandMsg, HostMessage, Mode, NodeConfig, NodeMessage, StateEstimate,
    Telemetry, UploadKind,
};
use infeat::protocol::{encode_path, path_upload_len};
use infeat::qp::QpStatus;
use infeat::smpc::SmpcInfo;
use infeat::Twist;

use super::impaired::{LinkFaults, Wire};
use super::link::{config_content, CanTransfer, Description, HostLink, NodeTransfers};
use super::transport::{CanLink, Transport};
use crate::running::closed_loop::StepRecord;
use crate::world::course::course_start;
use crate::world::plant::{Plant, PlantConfig};

/// The watchdog of a flood run: 3 s at 10 Hz (see [`set_up`]).
pub(crate) const FLOOD_WATCHDOG_SAMPLES: u8 = 30;

/// How long the drive waits for any one answer of the node.
const LINK_TIMEOUT: Duration = Duration::from_secs(20);

/// What a lockstep course is driven with.
pub(super) struct Lockstep<'a> {
    /// The course.
    pub course: &'a [[f64; 2]],
    /// The plant (its `test` terrain is driven on).
    pub plant: &'a PlantConfig,
    /// Step limit (10 Hz).
    pub max_steps: usize,
    /// Plant seed; the flood's garbage is drawn from it too.
    pub seed: u64,
    /// Random bytes sent ahead of each state estimate (0: none).
    pub flood_bytes: usize,
    /// All as CAN frames in SLCAN rather than the serial protocol.
    pub over_can: bool,
    /// A model file uploaded first: the node's own (the firmware's), so
    /// that nothing changes but the upload's commit runs, and the
    /// firmware's stack peak covers it.
    pub models: Option<&'a [u8]>,
}

/// What one lockstep course produced.
pub(super) struct Driven {
    /// The steps, as the demo logs its runs.
    pub records: Vec<StepRecord>,
    /// Estimates no command answered.
    pub missed: usize,
    /// Commands that carried the watchdog's flag.
    pub watchdog: usize,
}

/// Uploads the course, starts the node, drives in lockstep and stops it;
/// uploads are authenticated under `upload_key` when given.
pub(super) fn drive(
    t: &mut dyn Transport,
    run: &Lockstep<'_>,
    upload_key: Option<&[u8; 32]>,
) -> anyhow::Result<Driven> {
    let (course, plant, max_steps, seed, flood_bytes, over_can) = (
        run.course,
        run.plant,
        run.max_steps,
        run.seed,
        run.flood_bytes,
        run.over_can,
    );
    let mut link = HostLink::new();
    let mut flood = Wire::new(LinkFaults::default(), seed ^ 0xf100d);
    let mut missed = 0;
    let mut watchdog = 0;
    let mut held = CommandMsg {
        v: 0.0,
        omega: 0.0,
        answers: 0,
        flags: 0,
    };
    let mut can_requests = CanRequests::default();
    set_up(t, &mut link, &mut can_requests, run, upload_key)?;

    let initial = course_start(course);
    let dt = 0.1;
    let mut plant = Plant::checked(
        plant.vehicle,
        plant.terrains.test.clone(),
        initial,
        plant.sensing,
        seed,
    )?;
    let mut records = Vec::new();
    for k in 0..max_steps {
        let truth = plant.state();
        let m = plant.measure();
        let estimate = StateEstimate {
            stamp_us: (k as u64) * 100_000,
            pose: [m.pose.x as f32, m.pose.y as f32, m.pose.theta as f32],
            twist: [m.twist.v as f32, m.twist.omega as f32],
            std: None,
        };
        let (cmd, tele) = if over_can {
            let seq = k as u16;
            let c = t.can().context("no CAN link to the node")?;
            if flood_bytes > 0 {
                c.send_raw(&flood.garbage(flood_bytes, b'\r'))?;
            }
            answer_can(c, &estimate, seq, k as f64 * dt)?
        } else {
            let seq = link.next_seq();
            if flood_bytes > 0 {
                t.send(&flood.garbage(flood_bytes, 0x00))?;
            }
            t.send(&link.frame(&HostMessage::State(estimate)))?;
            answer(t, &mut link, seq)?
        };
        // A command that does not come is counted; the drive holds the
        // last one.
        let cmd = match cmd {
            Some(c) => c,
            None => {
                missed += 1;
                if missed >= 10 {
                    bail!(
                        "no command for 10 state estimates within {LINK_TIMEOUT:?} each (step {k})"
                    );
                }
                held
            }
        };
        held = cmd;
        watchdog += usize::from(cmd.flags & command_flags::WATCHDOG != 0);
        let finished = report_of(&cmd, tele.as_ref()).mode == StepMode::Finished;
        records.push(record_of(
            k as f64 * dt,
            truth,
            m,
            &cmd,
            tele.as_ref(),
            plant.travelled(),
        ));
        if finished {
            break;
        }
        plant.step(
            Twist {
                v: f64::from(cmd.v),
                omega: f64::from(cmd.omega),
            },
            dt,
        );
        t.advance(100_000);
    }
    if over_can {
        let c = t.can().context("no CAN link to the node")?;
        can_requests
            .mode(c, Mode::Stop)
            .context("stopping the node over CAN")?;
    } else {
        let stop = link.frame(&HostMessage::Mode(Mode::Stop));
        request(t, &mut link, &stop).context("stopping the node")?;
    }
    Ok(Driven {
        records,
        missed,
        watchdog,
    })
}

/// Uploads the course and the configuration (the drive's latency and, for
/// a flood, the widened watchdog) and starts the node.
pub(super) fn set_up(
    t: &mut dyn Transport,
    link: &mut HostLink,
    can_requests: &mut CanRequests,
    run: &Lockstep<'_>,
    upload_key: Option<&[u8; 32]>,
) -> anyhow::Result<()> {
    let (course, flood_bytes, over_can) = (run.course, run.flood_bytes, run.over_can);
    let mut data = vec![0u8; path_upload_len(course.len())];
    encode_path(course, &mut data).map_err(|e| anyhow::anyhow!("course: {e}"))?;
    // The node is told the drive's latency: the plant applies each command
    // when it arrives and acts on it `latency_samples` samples later.
    //
    // QEMU hands the firmware one byte per turn of its main loop, at the
    // host's pace rather than the line's, and the firmware's clock runs in
    // real time while it sleeps: on a loaded host a flood's bytes can take
    // longer than the 300 ms watchdog. The flood run widens it to 3 s, so
    // that it measures the firmware's deadline, not the host's pace.
    let base = if over_can {
        let c = t.can().context("no CAN link to the node")?;
        describe_can(c, link).context("describing the node over CAN")?
    } else {
        describe(t, link).context("describing the node")?
    }
    .current;
    let latency = run.plant.vehicle.latency_samples;
    let config = NodeConfig {
        latency_samples: u8::try_from(latency)
            .with_context(|| format!("a latency of {latency} samples"))?,
        watchdog_samples: match flood_bytes {
            0 => base.watchdog_samples,
            _ => FLOOD_WATCHDOG_SAMPLES,
        },
        ..base
    };
    // Under a key, uploads are authenticated with a counter that grows
    // from run to run: the Unix time in seconds.
    let counter = u32::try_from(
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
    )
    .unwrap_or(u32::MAX - 1);
    // Counters in the order of the uploads: the models, the path, the
    // configuration.
    let (models_counter, counter) = (counter, counter.saturating_add(1));
    if over_can {
        let c = t.can().context("no CAN link to the node")?;
        if let Some(models) = run.models {
            let transfers = match upload_key {
                Some(key) => {
                    link.can_upload_authenticated(UploadKind::Model, models, key, models_counter)
                }
                None => link.can_upload(UploadKind::Model, models),
            };
            CanRequests::transfers(c, &transfers).context("uploading the models over CAN")?;
        }
        let transfers = match upload_key {
            Some(key) => link.can_upload_authenticated(UploadKind::Path, &data, key, counter),
            None => link.can_upload(UploadKind::Path, &data),
        };
        CanRequests::transfers(c, &transfers).context("uploading the course over CAN")?;
        let transfers = match upload_key {
            Some(key) => link.can_upload_authenticated(
                UploadKind::Config,
                &config_content(&config),
                key,
                counter + 1,
            ),
            None => {
                let transfer = link.next_transfer();
                vec![CanTransfer {
                    message: HostMessage::Config(config).id(),
                    transfer,
                    frames: link.transfer(&HostMessage::Config(config)),
                }]
            }
        };
        CanRequests::transfers(c, &transfers).context("configuring the node over CAN")?;
        can_requests
            .mode(c, Mode::Start)
            .context("starting the node over CAN")?;
    } else {
        if let Some(models) = run.models {
            let frames = match upload_key {
                Some(key) => {
                    link.upload_authenticated(UploadKind::Model, models, key, models_counter)
                }
                None => link.upload(UploadKind::Model, models),
            };
            for frame in frames {
                request(t, link, &frame).context("uploading the models")?;
            }
        }
        let frames = match upload_key {
            Some(key) => link.upload_authenticated(UploadKind::Path, &data, key, counter),
            None => link.upload(UploadKind::Path, &data),
        };
        for frame in frames {
            request(t, link, &frame).context("uploading the course")?;
        }
        let frames = match upload_key {
            Some(key) => link.upload_authenticated(
                UploadKind::Config,
                &config_content(&config),
                key,
                counter + 1,
            ),
            None => vec![link.frame(&HostMessage::Config(config))],
        };
        for frame in frames {
            request(t, link, &frame).context("configuring the node")?;
        }
        let start = link.frame(&HostMessage::Mode(Mode::Start));
        request(t, link, &start).context("starting the node")?;
    }
    Ok(())
}

/// Asks the node to describe itself and waits for all of the answer. The
/// request is repeated every 2 s until the answer is whole: a board that
/// is still booting when the host opens its serial device misses the
/// first one, and asking again changes nothing on the node.
fn describe(t: &mut dyn Transport, link: &mut HostLink) -> anyhow::Result<Description> {
    let request = link.frame(&HostMessage::Describe);
    t.send(&request)?;
    let deadline = Instant::now() + LINK_TIMEOUT;
    let mut asked = Instant::now();
    let mut heard = Vec::new();
    while Instant::now() < deadline {
        if asked.elapsed() > Duration::from_secs(2) {
            t.send(&request)?;
            asked = Instant::now();
        }
        heard.extend(
            link.receive(&t.recv(Duration::from_millis(200))?)
                .into_iter()
                .map(|r| r.msg),
        );
        if let Some(d) = Description::from_messages(&heard) {
            return Ok(d);
        }
    }
    bail!("no description from the node within {LINK_TIMEOUT:?}")
}

/// [`describe`] over CAN: the request as a transfer, the answer as the
/// node's transfers.
fn describe_can(c: &mut dyn CanLink, link: &mut HostLink) -> anyhow::Result<Description> {
    c.send(&link.transfer(&HostMessage::Describe), 0.0)?;
    let deadline = Instant::now() + LINK_TIMEOUT;
    let mut transfers = NodeTransfers::default();
    let mut heard = Vec::new();
    while Instant::now() < deadline {
        for f in c.recv(Duration::from_millis(200), 0.0)? {
            heard.extend(transfers.push(&f));
        }
        if let Some(d) = Description::from_messages(&heard) {
            return Ok(d);
        }
    }
    bail!("no description from the node within {LINK_TIMEOUT:?}")
}

/// Sends `msg` and waits for its ack (or fails on a nack).
pub(super) fn request(
    t: &mut dyn Transport,
    link: &mut HostLink,
    frame: &[u8],
) -> anyhow::Result<()> {
    t.send(frame)?;
    let deadline = Instant::now() + LINK_TIMEOUT;
    while Instant::now() < deadline {
        for r in link.receive(&t.recv(Duration::from_millis(200))?) {
            match r.msg {
                NodeMessage::Ack(_) => return Ok(()),
                NodeMessage::Nack(n) => bail!("the node refused a request: {:?}", n.code),
                _ => {}
            }
        }
    }
    bail!("no answer from the node within {LINK_TIMEOUT:?}")
}

/// Sends `frames` on the CAN link and waits for the `NODE_ACK` of request
/// `message` number `seq` (or fails on its nack).
fn request_can(
    c: &mut dyn CanLink,
    frames: &[CanFrame],
    message: u8,
    seq: u16,
) -> anyhow::Result<()> {
    c.send(frames, 0.0)?;
    let deadline = Instant::now() + LINK_TIMEOUT;
    while Instant::now() < deadline {
        for f in c.recv(Duration::from_millis(200), 0.0)? {
            if let Some([request, ack_seq, code]) = can::NODE_ACK.decode::<3>(&f) {
                if request as u8 != message || ack_seq as u16 != seq {
                    continue;
                }
                if code != 0.0 {
                    bail!("the node refused request {message:#04x}: nack code {code}");
                }
                return Ok(());
            }
        }
    }
    bail!("no NODE_ACK from the node within {LINK_TIMEOUT:?}")
}

/// The host's CAN requests: uploads as segmented transfers, modes as
/// `MODE` frames (the node numbers those in order).
#[derive(Default)]
pub(super) struct CanRequests {
    modes: u16,
}

impl CanRequests {
    /// Sends each transfer and waits for its `NODE_ACK`.
    fn transfers(
        c: &mut dyn CanLink,
        transfers: &[crate::wire::link::CanTransfer],
    ) -> anyhow::Result<()> {
        for x in transfers {
            request_can(c, &x.frames, x.message, u16::from(x.transfer))?;
        }
        Ok(())
    }

    fn mode(&mut self, c: &mut dyn CanLink, mode: Mode) -> anyhow::Result<()> {
        let seq = self.modes;
        self.modes = self.modes.wrapping_add(1);
        let id = HostMessage::Mode(mode).id();
        request_can(c, &[can::encode_mode(mode)], id, seq)
    }
}

/// Reads until the command and the telemetry answering `seq` are in.
pub(super) fn answer(
    t: &mut dyn Transport,
    link: &mut HostLink,
    seq: u16,
) -> anyhow::Result<(Option<CommandMsg>, Option<Telemetry>)> {
    let deadline = Instant::now() + LINK_TIMEOUT;
    let (mut cmd, mut tele) = (None, None);
    while Instant::now() < deadline {
        for r in link.receive(&t.recv(Duration::from_millis(500))?) {
            match r.msg {
                NodeMessage::Command(c) if c.answers == seq => cmd = Some(c),
                NodeMessage::Telemetry(x) if x.answers == seq => tele = Some(x),
                _ => {}
            }
        }
        if cmd.is_some() && tele.is_some() {
            break;
        }
    }
    Ok((cmd, tele))
}

/// Sends an estimate as its two frames and reads until the command and
/// the telemetry answering `seq` are in.
fn answer_can(
    c: &mut dyn CanLink,
    estimate: &StateEstimate,
    seq: u16,
    t: f64,
) -> anyhow::Result<(Option<CommandMsg>, Option<Telemetry>)> {
    c.send(&can::encode_state(estimate, seq), t)?;
    let deadline = Instant::now() + LINK_TIMEOUT;
    let (mut cmd, mut solver, mut path) = (None, None, None);
    while Instant::now() < deadline && (cmd.is_none() || path.is_none()) {
        for f in c.recv(Duration::from_millis(500), t)? {
            if let Some([v, omega, answers, flags]) = can::COMMAND.decode::<4>(&f) {
                if answers as u16 == seq {
                    cmd = Some(CommandMsg {
                        v: v as f32,
                        omega: omega as f32,
                        answers: seq,
                        flags: flags as u8,
                    });
                }
            } else if let Some(x) = can::TELEMETRY.decode::<4>(&f) {
                solver = Some(x);
            } else if let Some([progress, lateral, answers]) = can::TELEMETRY_PATH.decode::<3>(&f) {
                if answers as u16 == seq {
                    path = Some([progress, lateral]);
                }
            }
        }
    }
    let tele = match (solver, path) {
        (Some(solver), Some(path)) => Some(can_telemetry(solver, path, seq)),
        _ => None,
    };
    Ok((cmd, tele))
}

/// The telemetry of the step answering `seq` from its two CAN frames:
/// `TELEMETRY` (`solver`: active candidate, solver status, QP iterations,
/// step time) and `TELEMETRY_PATH` (`path`: progress, lateral error). The
/// fields CAN does not carry are zero or NaN.
pub(crate) fn can_telemetry(solver: [f64; 4], path: [f64; 2], seq: u16) -> Telemetry {
    let [active, status, iterations, step_us] = solver;
    let [progress, lateral] = path;
    Telemetry {
        answers: seq,
        active: active as u8,
        models: 0,
        probabilities: [0.0; 4],
        weights: [[f32::NAN; 2]; 2],
        noise_variance: [f32::NAN; 2],
        solver_status: status as u8,
        qp_iterations: iterations as u16,
        step_us: step_us as u32,
        progress: progress as f32,
        lateral_error: lateral as f32,
    }
}

/// One step as the demo logs it, from what the wire carries: the true and
/// measured state at `t`, the node's command and telemetry.
pub(super) fn record_of(
    t: f64,
    truth: infeat::State<f64>,
    m: infeat::State<f64>,
    cmd: &CommandMsg,
    tele: Option<&Telemetry>,
    travelled: f64,
) -> StepRecord {
    let report = report_of(cmd, tele);
    StepRecord {
        t,
        state: truth,
        measured: m,
        report,
        step_us: tele.map_or(f64::NAN, |t| f64::from(t.step_us)),
        learned_us: f64::NAN,
        plan_offset: 0,
        log_likelihoods: Vec::new(),
        reference_log_likelihoods: Vec::new(),
        travelled,
        predicted_v: None,
        predicted_omega: None,
        predicted_poses: None,
        posterior: tele.map_or(Vec::new(), |t| {
            t.probabilities[..usize::from(t.models).min(4)]
                .iter()
                .map(|&p| f64::from(p))
                .collect()
        }),
        online: tele.map_or([[f64::NAN; 3]; 2], |t| {
            [0, 1].map(|c| {
                [
                    f64::from(t.weights[c][0]),
                    f64::from(t.weights[c][1]),
                    f64::from(t.noise_variance[c]),
                ]
            })
        }),
    }
}

/// The step report the demo's scoring reads, from what the wire carries.
pub(crate) fn report_of(c: &CommandMsg, t: Option<&Telemetry>) -> StepReport<f64> {
    let mode = match c.flags & command_flags::STEP_MODE_MASK {
        0 => StepMode::Optimal,
        1 => StepMode::Fallback(1),
        2 => StepMode::Stopping,
        _ => StepMode::Finished,
    };
    let smpc = t.filter(|t| t.solver_status != 255).map(|t| SmpcInfo {
        qp_status: match t.solver_status {
            0 => QpStatus::Optimal,
            1 => QpStatus::IterationLimit,
            2 => QpStatus::Infeasible,
            _ => QpStatus::NumericalFailure,
        },
        qp_iterations: u32::from(t.qp_iterations),
        passes: 0,
        accepted: 0,
        warm_start_held: 0,
        hessian_refreshes: 0,
        // Neither is on the wire.
        qp_work: 0,
        budget_spent: false,
        merit_initial: f64::NAN,
        merit_final: f64::NAN,
        max_violation: f64::NAN,
    });
    StepReport {
        command: Cmd {
            v: f64::from(c.v),
            omega: f64::from(c.omega),
        },
        mode,
        measurement: if c.flags & command_flags::MEASUREMENT_USED != 0 {
            MeasurementStatus::Valid
        } else {
            MeasurementStatus::NotFinite
        },
        active: t.map_or(0, |t| usize::from(t.active)),
        switched: None,
        smpc,
        smpc_error: None,
        features: [0.0; 2],
        inversion_residual: [0.0; 2],
        progress: t.map_or(f64::NAN, |t| f64::from(t.progress)),
        lateral_error: t.map_or(f64::NAN, |t| f64::from(t.lateral_error)),
        log_likelihood: f64::NAN,
    }
}
