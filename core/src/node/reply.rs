//! What the node sends: every message numbered in one sequence, the
//! command and the telemetry built from a step's report, nacks counted.

use super::link::Transmit;
use super::setup::Node;
use crate::controller::{StepMode, StepReport};
use crate::protocol::message::{
    command_flags, CommandMsg, Nack, NackCode, NodeMessage, Telemetry, MAX_TELEMETRY_MODELS,
};
use crate::protocol::serial::encode_frame_as;
use crate::qp::QpStatus;
use crate::{Channel, Scalar};

impl<
        T: Scalar,
        const M: usize,
        const W: usize,
        const H: usize,
        const Z: usize,
        const C: usize,
        const P: usize,
        const U: usize,
        const L: usize,
    > Node<T, M, W, H, Z, C, P, U, L>
{
    pub(super) fn telemetry(
        &self,
        report: &StepReport<T>,
        answers: u16,
        step_us: u64,
    ) -> Telemetry {
        let active = report.active.min(M.saturating_sub(1));
        let posterior = self.controller.selector().posterior();
        let mut probabilities = [0.0f32; MAX_TELEMETRY_MODELS];
        for (p, q) in probabilities.iter_mut().zip(posterior.iter()) {
            *p = q.to_f64() as f32;
        }
        let mut weights = [[0.0f32; 2]; 2];
        let mut noise_variance = [0.0f32; 2];
        let online = self.controller.candidate(active).map(|c| c.online);
        for (ch, blr) in Channel::ALL.into_iter().zip(online.into_iter().flatten()) {
            let c = ch.index();
            weights[c] = [
                blr.weights()[0].to_f64() as f32,
                blr.weights()[1].to_f64() as f32,
            ];
            noise_variance[c] = blr.noise_variance().to_f64() as f32;
        }
        let (solver_status, qp_iterations) = match &report.smpc {
            Some(info) => (
                match info.qp_status {
                    QpStatus::Optimal => 0,
                    QpStatus::IterationLimit => 1,
                    QpStatus::Infeasible => 2,
                    QpStatus::NumericalFailure => 3,
                },
                u16::try_from(info.qp_iterations).unwrap_or(u16::MAX),
            ),
            None => (255, 0),
        };
        Telemetry {
            answers,
            active: u8::try_from(active).unwrap_or(u8::MAX),
            models: u8::try_from(M).unwrap_or(u8::MAX),
            probabilities,
            weights,
            noise_variance,
            solver_status,
            qp_iterations,
            step_us: u32::try_from(step_us).unwrap_or(u32::MAX),
            progress: report.progress.to_f64() as f32,
            lateral_error: report.lateral_error.to_f64() as f32,
        }
    }

    pub(super) fn send_command(
        &mut self,
        report: &StepReport<T>,
        answers: u16,
        tx: &mut impl Transmit,
    ) {
        let step_mode = match report.mode {
            StepMode::Optimal => 0,
            StepMode::Fallback(_) => 1,
            StepMode::Stopping => 2,
            StepMode::Finished => 3,
        };
        let mut flags = step_mode | (self.mode.code() << command_flags::NODE_MODE_SHIFT);
        if report.measurement.is_valid() {
            flags |= command_flags::MEASUREMENT_USED;
        }
        if self.watchdog_tripped {
            flags |= command_flags::WATCHDOG;
        }
        let cmd = CommandMsg {
            v: report.command.v.to_f64() as f32,
            omega: report.command.omega.to_f64() as f32,
            answers,
            flags,
        };
        self.stats.commands = self.stats.commands.saturating_add(1);
        self.send(&NodeMessage::Command(cmd), tx);
    }

    pub(super) fn nack(&mut self, id: u8, seq: u16, code: NackCode, tx: &mut impl Transmit) {
        self.stats.nacks = self.stats.nacks.saturating_add(1);
        self.send(&NodeMessage::Nack(Nack { id, seq, code }), tx);
    }

    /// Nacks a frame of protocol version `version` with
    /// [`NackCode::Version`], framed in that version (the nack's layout is
    /// the same in every version).
    pub(super) fn refuse_version(
        &mut self,
        version: u8,
        id: u8,
        seq: u16,
        tx: &mut impl FnMut(&[u8]),
    ) {
        self.stats.nacks = self.stats.nacks.saturating_add(1);
        let nack = NodeMessage::Nack(Nack {
            id,
            seq,
            code: NackCode::Version,
        });
        let mut payload = [0u8; 8];
        let mut frame = [0u8; 16];
        // A nack is 4 bytes, its frame at most 14: neither can fail.
        let Ok(n) = nack.encode(&mut payload) else {
            return;
        };
        let body = payload.get(..n).unwrap_or_default();
        let Ok(len) = encode_frame_as(version, nack.id(), self.tx_seq, body, &mut frame) else {
            return;
        };
        self.tx_seq = self.tx_seq.wrapping_add(1);
        if let Some(bytes) = frame.get(..len) {
            tx(bytes);
        }
    }

    pub(super) fn send(&mut self, msg: &NodeMessage, tx: &mut impl Transmit) {
        tx.send(self.tx_seq, msg);
        self.tx_seq = self.tx_seq.wrapping_add(1);
    }
}
