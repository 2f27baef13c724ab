//! A booted firmware in QEMU: launched on the QEMU test build's ELF,
//! calibrated (instructions per nanosecond of its clock) and configured,
//! its serial link connected and its CAN link when asked for — what a HIL
//! run and the fault bench on the chip both start from.

use std::net::TcpStream;
use std::path::{Path as FsPath, PathBuf};
use std::time::Duration;

use super::firmware::instructions_per_ns;
use super::qemu::{launch_qemu, Qemu};

/// How long the firmware may take to print each of its boot lines.
const BOOT_TIMEOUT: Duration = Duration::from_secs(30);

/// The firmware running in QEMU, with its links; QEMU is killed when this
/// is dropped.
#[derive(Debug)]
pub struct Booted {
    qemu: Qemu,
    /// USART1: the serial protocol.
    pub serial: TcpStream,
    /// USART2: SLCAN, when asked for.
    pub can: Option<TcpStream>,
    /// Instructions per nanosecond of the firmware's clock (1 under
    /// `-icount shift=0`).
    pub per_ns: f64,
    /// The calibration line.
    pub calibration: String,
    /// The line the firmware printed once configured (the boot's stack
    /// peak).
    pub boot: String,
    /// The ELF it runs.
    pub elf: PathBuf,
}

impl Booted {
    /// Launches `elf` (see [`super::firmware::build_firmware`]) in QEMU, with its CAN link
    /// connected when `can`, and waits for it to calibrate and configure.
    pub fn boot(elf: &FsPath, can: bool) -> anyhow::Result<Self> {
        let (qemu, ports) = launch_qemu(elf, can, false)?;
        let calibration = qemu.line("infeat-firmware: calibration", BOOT_TIMEOUT)?;
        let per_ns = instructions_per_ns(&calibration)?;
        let boot = qemu.line("infeat-firmware: configured", BOOT_TIMEOUT)?;
        Ok(Booted {
            qemu,
            serial: ports.serial,
            can: ports.can,
            per_ns,
            calibration,
            boot,
            elf: elf.to_owned(),
        })
    }

    /// The next line of the firmware's semihosting output that starts with
    /// `prefix`.
    pub fn line(&self, prefix: &str, timeout: Duration) -> anyhow::Result<String> {
        self.qemu.line(prefix, timeout)
    }

    /// Whether QEMU still runs: the firmware's reset after a fault ends it
    /// (`-no-reboot`).
    pub fn up(&mut self) -> bool {
        self.qemu.running()
    }
}
