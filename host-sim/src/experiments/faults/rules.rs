//! The rules every scenario is judged by.

use super::scenarios::{LinkKind, Scenario};
use super::FaultEntry;

/// The rules every scenario is judged by.
#[derive(Debug, Clone, Copy)]
pub struct Rules {
    /// Whether the course must be finished.
    pub require_completion: bool,
}

impl Rules {
    /// The rules `e` breaks.
    pub fn broken(&self, e: &FaultEntry, scenario: &Scenario) -> Vec<String> {
        let mut broken = Vec::new();
        if e.panics > 0 {
            broken.push(format!(
                "panicked: {}",
                e.panic_message.as_deref().unwrap_or("?")
            ));
        }
        if e.commands == 0 {
            broken.push("no command".into());
        }
        if e.commands_out_of_limits > 0 {
            broken.push(format!(
                "{} commands out of limits",
                e.commands_out_of_limits
            ));
        }
        // f32 on the wire, and CAN's scaled signals (1 mm/s, 1 mrad/s).
        let tol = match e.link {
            LinkKind::Serial => 1e-6,
            LinkKind::Can => 1.5e-3,
        };
        let (s, l) = (e.max_command_step, e.command_step_limit);
        if !(s.v <= l.v + tol && s.omega <= l.omega + tol) {
            broken.push(format!(
                "command step {:.4} m/s, {:.4} rad/s beyond the limit {} m/s, {} rad/s",
                s.v, s.omega, l.v, l.omega
            ));
        }
        if scenario.stop_due && e.safe_stops == 0 {
            broken.push("no controlled stop where one was due".into());
        }
        if scenario.disturbance.is_some() && e.recovery_s.is_none() && e.panics == 0 {
            broken.push("did not recover".into());
        }
        if e.unrecovered_stops > 0 {
            broken.push(format!("{} stops not recovered from", e.unrecovered_stops));
        }
        if self.require_completion && !e.completed {
            broken.push("did not finish the course".into());
        }
        if let Some(r) = &e.requests {
            if r.refused != r.bad_sent {
                broken.push(format!(
                    "{} of {} bad requests refused with {}",
                    r.refused, r.bad_sent, r.expected_code
                ));
            }
            if !r.unchanged {
                broken.push("a bad request changed the node".into());
            }
            if r.good_accepted == Some(false) {
                broken.push("the good request after the bad one was refused".into());
            }
        }
        broken
    }
}
