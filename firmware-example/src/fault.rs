//! What the firmware does when it cannot go on (a panic, a HardFault, a
//! boot that fails): the drive gets the safe frame on both links, then the
//! chip resets. Nothing here needs a debugger: the QEMU test build
//! (`--features qemu`) also names the fault through semihosting first.
//!
//! The safe frame is a `COMMAND` with `v` = 0, `ω` = 0, `answers` =
//! 0xFFFF and `flags` = 2 (step mode "stopping", node mode "stop"): one
//! serial frame (header sequence number 0xFFFF) on USART1 and the CAN
//! `COMMAND` frame as SLCAN on USART2 (`docs/PROTOCOL.md`,
//! `docs/infeat.dbc`).

use infeat::node::{Can, Serial, Transmit};
use infeat::protocol::can::CanFrame;
use infeat::protocol::message::{CommandMsg, NodeMessage};
use infeat::protocol::slcan;

use crate::board;

/// `answers` of the safe frame: it answers no state estimate.
pub const SAFE_ANSWERS: u16 = 0xFFFF;
/// `flags` of the safe frame: stopping (step mode 2), node stopped.
pub const SAFE_FLAGS: u8 = 2;

/// The safe frame.
pub const SAFE_COMMAND: CommandMsg = CommandMsg {
    v: 0.0,
    omega: 0.0,
    answers: SAFE_ANSWERS,
    flags: SAFE_FLAGS,
};

/// Sends the safe frame on both links and resets the chip.
pub fn safe_stop(why: &str) -> ! {
    #[cfg(feature = "semihosting")]
    cortex_m_semihosting::hprintln!("infeat-firmware: error {}", why);
    #[cfg(not(feature = "semihosting"))]
    let _ = why;
    let msg = NodeMessage::Command(SAFE_COMMAND);
    let mut serial = [0u8; infeat::protocol::MAX_ENCODED];
    let mut serial_len = 0;
    Serial(|bytes: &[u8]| {
        let n = bytes.len().min(serial.len());
        if let (Some(dst), Some(src)) = (serial.get_mut(..n), bytes.get(..n)) {
            dst.copy_from_slice(src);
        }
        serial_len = n;
    })
    .send(SAFE_ANSWERS, &msg);
    let mut line = [0u8; slcan::MAX_LINE + 1];
    let mut line_len = 0;
    Can(|frame: &CanFrame| line_len = slcan::encode(frame, &mut line)).send(0, &msg);
    board::fault_write(
        serial.get(..serial_len).unwrap_or(&[]),
        line.get(..line_len).unwrap_or(&[]),
    );
    // How deep the handlers' stack went, this path included (`memory.x`
    // sizes it from this figure).
    #[cfg(feature = "semihosting")]
    cortex_m_semihosting::hprintln!(
        "infeat-firmware: handler_stack_peak_bytes={}",
        crate::stack::handler_peak_bytes()
    );
    cortex_m::peripheral::SCB::sys_reset()
}
