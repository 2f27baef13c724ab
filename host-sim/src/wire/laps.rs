//! Lap after lap on the node behind TCP: the preset node (the firmware's
//! model file, its two candidates, in `f32`) served on a loopback socket,
//! driven in lockstep as the HIL drive drives one course — then, after
//! each lap, a stop, estimates streamed for the stop's length, and a start,
//! all over the serial protocol, as a host that runs laps would send them.

use std::net::{TcpListener, TcpStream};

use anyhow::Context;
use infeat::controller::StepMode;
use infeat::protocol::message::{CommandMsg, HostMessage, Mode, StateEstimate, Telemetry};
use infeat::Twist;

use super::drive::{answer, record_of, report_of, request, set_up, CanRequests, Lockstep};
use super::link::HostLink;
use super::transport::{TcpTransport, Transport};
use crate::running::closed_loop::StepRecord;
use crate::world::course::course_start;
use crate::world::plant::{Plant, PlantConfig};

/// What the node reported at the end of a lap and at the end of the stop
/// after it: the active candidate, the posterior and the active
/// candidate's online models, as its telemetry carries them.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeSnapshot {
    /// The active candidate.
    pub active: u8,
    /// The posterior over the candidates.
    pub posterior: Vec<f32>,
    /// The active candidate's weights per channel.
    pub weights: [[f32; 2]; 2],
    /// Its noise variances per channel.
    pub noise_variance: [f32; 2],
}

impl NodeSnapshot {
    fn of(t: &Telemetry) -> Self {
        Self {
            active: t.active,
            posterior: t.probabilities[..usize::from(t.models).min(4)].to_vec(),
            weights: t.weights,
            noise_variance: t.noise_variance,
        }
    }
}

/// One stop on the node.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeStop {
    /// Estimates streamed while stopped (each answered).
    pub answered: usize,
    /// The node's state at the lap's end.
    pub before: Option<NodeSnapshot>,
    /// Its state at the stop's end.
    pub after: Option<NodeSnapshot>,
    /// How far the robot rolled while stopped, m.
    pub rolled_m: f64,
    /// Its true speed at the stop's end, m/s.
    pub final_speed: f64,
}

/// The laps and stops of one node.
#[derive(Debug, Clone)]
pub struct NodeLaps {
    /// Each lap's steps, its time from 0.
    pub laps: Vec<Vec<StepRecord>>,
    /// The stops between them.
    pub stops: Vec<NodeStop>,
}

/// `laps` laps of `course` on `plant`'s test terrain (plant seed `seed`),
/// each at most `max_steps` samples, with `stop_samples` estimates
/// streamed while stopped between them, on a fresh preset node behind a
/// loopback TCP socket.
pub fn node_laps(
    plant: &PlantConfig,
    course: &[[f64; 2]],
    seed: u64,
    laps: usize,
    stop_samples: usize,
    max_steps: usize,
) -> anyhow::Result<NodeLaps> {
    let listener = TcpListener::bind("127.0.0.1:0").context("a loopback listener")?;
    let addr = listener.local_addr()?;
    let server = std::thread::spawn(move || super::node_server::serve_on(listener, None, Some(1)));
    let stream = TcpStream::connect(addr).with_context(|| format!("connecting to {addr}"))?;
    stream.set_nodelay(true)?;
    let mut t = TcpTransport::new(stream, None);
    let run = Lockstep {
        course,
        plant,
        max_steps,
        seed,
        flood_bytes: 0,
        over_can: false,
        models: None,
    };
    let out = LapSession::new(&run)?.drive(&mut t, laps, stop_samples);
    // The server's one connection ends when the transport is dropped.
    drop(t);
    let served = server
        .join()
        .map_err(|_| anyhow::anyhow!("the node server panicked"))?;
    let out = out?;
    served.context("the node server")?;
    Ok(out)
}

/// The host's side of a lap session: the plant, the link and the samples'
/// stamps, which run on across laps and stops.
struct LapSession<'a> {
    run: &'a Lockstep<'a>,
    plant: Plant,
    link: HostLink,
    sample: u64,
    last: Option<Telemetry>,
}

impl<'a> LapSession<'a> {
    fn new(run: &'a Lockstep<'a>) -> anyhow::Result<Self> {
        let plant = Plant::checked(
            run.plant.vehicle,
            run.plant.terrains.test.clone(),
            course_start(run.course),
            run.plant.sensing,
            run.seed,
        )?;
        Ok(Self {
            run,
            plant,
            link: HostLink::new(),
            sample: 0,
            last: None,
        })
    }

    fn drive(
        mut self,
        t: &mut dyn Transport,
        laps: usize,
        stop_samples: usize,
    ) -> anyhow::Result<NodeLaps> {
        let mut can = CanRequests::default();
        set_up(t, &mut self.link, &mut can, self.run, None)?;
        let mut out = NodeLaps {
            laps: Vec::new(),
            stops: Vec::new(),
        };
        for lap in 1..=laps {
            if lap > 1 {
                let frame = self.link.frame(&HostMessage::Mode(Mode::Stop));
                request(t, &mut self.link, &frame).context("stopping the node")?;
                out.stops.push(self.stop(t, stop_samples)?);
                let frame = self.link.frame(&HostMessage::Mode(Mode::Start));
                request(t, &mut self.link, &frame).context("starting the node")?;
            }
            out.laps.push(self.lap(t)?);
        }
        let frame = self.link.frame(&HostMessage::Mode(Mode::Stop));
        request(t, &mut self.link, &frame).context("stopping the node")?;
        Ok(out)
    }

    /// One estimate sent, its command and telemetry read, the plant stepped
    /// with the command.
    fn sample(&mut self, t: &mut dyn Transport) -> anyhow::Result<(StepRecord, CommandMsg)> {
        let truth = self.plant.state();
        let m = self.plant.measure();
        let estimate = StateEstimate {
            stamp_us: self.sample * 100_000,
            pose: [m.pose.x as f32, m.pose.y as f32, m.pose.theta as f32],
            twist: [m.twist.v as f32, m.twist.omega as f32],
            std: None,
        };
        let seq = self.link.next_seq();
        t.send(&self.link.frame(&HostMessage::State(estimate)))?;
        let (cmd, tele) = answer(t, &mut self.link, seq)?;
        let cmd = cmd.with_context(|| format!("no command for sample {}", self.sample))?;
        if tele.is_some() {
            self.last = tele;
        }
        let record = record_of(0.0, truth, m, &cmd, tele.as_ref(), self.plant.travelled());
        self.plant.step(
            Twist {
                v: f64::from(cmd.v),
                omega: f64::from(cmd.omega),
            },
            0.1,
        );
        self.sample += 1;
        Ok((record, cmd))
    }

    fn lap(&mut self, t: &mut dyn Transport) -> anyhow::Result<Vec<StepRecord>> {
        let mut records = Vec::new();
        for k in 0..self.run.max_steps {
            let (mut record, cmd) = self.sample(t)?;
            record.t = k as f64 * 0.1;
            records.push(record);
            if report_of(&cmd, None).mode == StepMode::Finished {
                break;
            }
        }
        Ok(records)
    }

    fn stop(&mut self, t: &mut dyn Transport, samples: usize) -> anyhow::Result<NodeStop> {
        let before = self.last.as_ref().map(NodeSnapshot::of);
        let at = self.plant.state().pose;
        let mut answered = 0;
        for _ in 0..samples {
            self.sample(t)?;
            answered += 1;
        }
        let end = self.plant.state();
        Ok(NodeStop {
            answered,
            before,
            after: self.last.as_ref().map(NodeSnapshot::of),
            rolled_m: (end.pose.x - at.x).hypot(end.pose.y - at.y),
            final_speed: end.twist.v,
        })
    }
}
