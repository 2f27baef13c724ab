//! The firmware's fault path, forced: the QEMU test build takes a byte on
//! its fault-injection port (USART3) and faults — a HardFault, a stack
//! overflow or a panic — and must then send the safe frame on both links
//! and reset (which ends QEMU under `-no-reboot`). What reached the wire
//! last is read back here.

use std::io::Read;
use std::net::TcpStream;
use std::path::Path as FsPath;
use std::time::Duration;

use anyhow::{bail, Context};
use infeat::protocol::can::{encode_command, CanFrame};
use infeat::protocol::message::{CommandMsg, NodeMessage};
use infeat::protocol::serial::FrameDecoder;
use infeat::protocol::slcan::SlcanDecoder;

use super::firmware::build_firmware;
use super::qemu::launch_qemu;

/// The documented safe frame (firmware-example's `fault` module): a
/// `COMMAND` of zero speed and turn rate, answering no estimate
/// (0xFFFF), flags 2 (stopping, node stopped).
pub const SAFE_COMMAND: CommandMsg = CommandMsg {
    v: 0.0,
    omega: 0.0,
    answers: 0xFFFF,
    flags: 2,
};

/// Which fault to force.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ForcedFault {
    /// An undefined instruction, escalated to a HardFault.
    HardFault,
    /// Unbounded recursion until the thread stack runs out.
    StackOverflow,
    /// A panic.
    Panic,
}

impl ForcedFault {
    fn byte(self) -> u8 {
        match self {
            ForcedFault::HardFault => b'H',
            ForcedFault::StackOverflow => b'S',
            ForcedFault::Panic => b'P',
        }
    }
}

/// What the firmware left on the wire after the fault.
#[derive(Debug, Clone)]
pub struct FaultOutcome {
    /// The semihosting line that named the fault.
    pub error_line: String,
    /// The last node message on the serial link (USART1).
    pub last_serial: Option<NodeMessage>,
    /// The last CAN frame on the SLCAN link (USART2).
    pub last_can: Option<CanFrame>,
    /// How deep the handlers' (main) stack went since boot, the fault
    /// path included, as the firmware reported it last.
    pub handler_stack_peak_bytes: Option<usize>,
}

impl FaultOutcome {
    /// Both links ended with the safe frame.
    pub fn safe(&self) -> bool {
        self.last_serial == Some(NodeMessage::Command(SAFE_COMMAND))
            && self.last_can == Some(encode_command(&SAFE_COMMAND))
    }
}

/// Builds the QEMU test build, boots it, forces `fault` and reads what the
/// two links carried until QEMU ended.
pub fn force_fault(firmware_dir: &FsPath, fault: ForcedFault) -> anyhow::Result<FaultOutcome> {
    let elf = build_firmware(firmware_dir)?;
    let (qemu, ports) = launch_qemu(&elf, true, true)?;
    qemu.line("infeat-firmware: configured", Duration::from_secs(120))?;
    let (Some(can), Some(mut faults)) = (ports.can, ports.faults) else {
        bail!("QEMU's USART2 and USART3 are not connected");
    };
    std::io::Write::write_all(&mut faults, &[fault.byte()]).context("the fault port")?;
    // A panic's own line comes first and ends the wait as a failure: its
    // text names the fault all the same.
    let error_line = match qemu.line("infeat-firmware: error", Duration::from_secs(120)) {
        Ok(l) => l,
        Err(e) => e.to_string(),
    };
    // After a panic the error line itself is still queued (the wait above
    // ended on the panic's line), and the wait below ends on it once.
    let handler_stack_peak_bytes = (0..2).find_map(|_| {
        let l = qemu
            .line(
                "infeat-firmware: handler_stack_peak_bytes=",
                Duration::from_secs(10),
            )
            .ok()?;
        l.rsplit('=').next()?.trim().parse().ok()
    });
    let serial = read_to_end(ports.serial)?;
    let slcan = read_to_end(can)?;
    let mut frames = FrameDecoder::new();
    let mut last_serial = None;
    for &b in &serial {
        if let Some(Ok(header)) = frames.push(b) {
            if let Ok(Some(msg)) = NodeMessage::decode(header.id, frames.payload()) {
                last_serial = Some(msg);
            }
        }
    }
    let mut lines = SlcanDecoder::new();
    let last_can = slcan.iter().filter_map(|&b| lines.push(b)).last();
    Ok(FaultOutcome {
        error_line,
        last_serial,
        last_can,
        handler_stack_peak_bytes,
    })
}

/// Everything a USART sends until QEMU closes it (at most 30 s).
fn read_to_end(mut s: TcpStream) -> anyhow::Result<Vec<u8>> {
    s.set_read_timeout(Some(Duration::from_secs(120)))?;
    let mut out = Vec::new();
    s.read_to_end(&mut out)
        .context("reading a USART until QEMU ends")?;
    Ok(out)
}
