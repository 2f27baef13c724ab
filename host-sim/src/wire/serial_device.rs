//! A node on a serial device, through the `serialport` crate: `hil
//! --target serial:PATH[@BAUD]` drives one (a board's USB CDC port, a UART
//! adapter, or the firmware's UART in QEMU on a pty), and `node --serial
//! PATH[@BAUD]` serves the host's node on one for a host at the other end.
//! The line is 8N1 without flow control; the baud rate is the device's
//! business on USB CDC and a pty, and must match the board's UART on an
//! adapter.

use std::fmt;
use std::io::{Read, Write};
use std::path::Path as FsPath;
use std::str::FromStr;
use std::time::Duration;

use anyhow::{bail, Context};
use infeat::smpc::CostWeights;
use serialport::{ClearBuffer, SerialPort};

use super::drive::{drive, Driven, Lockstep};
use super::node_server::{serve_stream, weighted_node};
use super::preset::FIRMWARE_MODELS;
use super::transport::Transport;

/// The baud rate when none is given: the firmware example's UART.
pub const DEFAULT_BAUD: u32 = 115_200;

/// A serial device and its baud rate, written `PATH[@BAUD]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SerialDevice {
    /// The device, e.g. `/dev/ttyACM0`.
    pub path: String,
    /// Bits per second.
    pub baud: u32,
}

impl FromStr for SerialDevice {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> anyhow::Result<Self> {
        let (path, baud) = match s.rsplit_once('@') {
            Some((path, baud)) => (
                path,
                baud.parse().ok().filter(|&b| b > 0).with_context(|| {
                    format!("baud rate {baud:?} in {s:?} is not a positive number")
                })?,
            ),
            None => (s, DEFAULT_BAUD),
        };
        if path.is_empty() {
            bail!("no device in {s:?} (PATH[@BAUD], e.g. /dev/ttyACM0@115200)");
        }
        Ok(Self {
            path: path.to_owned(),
            baud,
        })
    }
}

impl fmt::Display for SerialDevice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}@{}", self.path, self.baud)
    }
}

impl SerialDevice {
    /// Opens the device 8N1 without flow control, exclusively (so that no
    /// other program reads what arrives).
    pub fn open(&self) -> anyhow::Result<Box<dyn SerialPort>> {
        serialport::new(&self.path, self.baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(1))
            .open()
            .with_context(|| format!("opening the serial device {self}"))
    }
}

/// The serial link on a device.
struct SerialTransport(Box<dyn SerialPort>);

impl Transport for SerialTransport {
    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        self.0.write_all(bytes).context("writing to the node")?;
        self.0.flush().context("writing to the node")
    }

    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Vec<u8>> {
        self.0.set_timeout(timeout)?;
        let mut buf = [0u8; 4096];
        match self.0.read(&mut buf) {
            Ok(0) => bail!("the serial device closed"),
            Ok(n) => Ok(buf[..n].to_vec()),
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                Ok(Vec::new())
            }
            Err(e) => Err(e).context("reading from the node"),
        }
    }
}

/// The lockstep drive with the node on `device`, over the serial link.
pub(super) fn drive_serial(
    device: &SerialDevice,
    lockstep: &Lockstep<'_>,
    upload_key: Option<&[u8; 32]>,
) -> anyhow::Result<Driven> {
    if lockstep.over_can {
        bail!("a serial device carries the serial protocol only; use --link serial");
    }
    let port = device.open()?;
    // What a board sent before this run (a previous run's answers) is not
    // this run's; the node itself only answers, so nothing is lost.
    port.clear(ClearBuffer::Input)
        .with_context(|| format!("clearing {device}"))?;
    let mut t = SerialTransport(port);
    eprintln!("hil: driving the course over {device}");
    drive(&mut t, lockstep, upload_key)
}

/// `infeat-sim node --serial PATH[@BAUD]`: the node, from the model file
/// `models` (`None`: the firmware's) with the SMPC's `weights` if given
/// and uploads authenticated under `upload_key` if given, served on the
/// device as a board serves its UART: one node for as long as the device
/// is open, until a read or write fails.
pub fn serve_serial(
    device: &SerialDevice,
    models: Option<&[u8]>,
    weights: Option<CostWeights<f64>>,
    upload_key: Option<[u8; 32]>,
) -> anyhow::Result<()> {
    let mut node = weighted_node(models.unwrap_or(FIRMWARE_MODELS), weights)?;
    if upload_key.is_some() {
        node.set_upload_key(upload_key, 0);
    }
    let mut port = device.open()?;
    eprintln!("node: serving on {device}");
    let boot = std::time::Instant::now();
    let mut clock = move || u64::try_from(boot.elapsed().as_micros()).unwrap_or(u64::MAX);
    serve_stream(&mut port, &mut node, &mut clock).with_context(|| format!("serving on {device}"))
}

/// The firmware example in QEMU with its UART0 on a pseudo-terminal, as a
/// board's serial device: built, started, and killed when dropped. The
/// path reached with [`SerialDevice`] is [`FirmwareOnPty::device`].
pub struct FirmwareOnPty {
    _qemu: super::qemu::Qemu,
    device: SerialDevice,
}

impl fmt::Debug for FirmwareOnPty {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("FirmwareOnPty")
            .field("device", &self.device)
            .finish_non_exhaustive()
    }
}

impl FirmwareOnPty {
    /// Builds `firmware-example/` (at `firmware_dir`) and starts it in
    /// QEMU with UART0 on a pty.
    pub fn start(firmware_dir: &FsPath) -> anyhow::Result<Self> {
        let elf = super::firmware::build_firmware(firmware_dir)?;
        let (qemu, path) = super::qemu::launch_qemu_pty(&elf)?;
        Ok(Self {
            _qemu: qemu,
            device: SerialDevice {
                path,
                baud: DEFAULT_BAUD,
            },
        })
    }

    /// The pty, as a serial device.
    pub fn device(&self) -> &SerialDevice {
        &self.device
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn devices_parse_with_and_without_a_baud_rate() {
        let d: SerialDevice = "/dev/ttyACM0".parse().expect("parses");
        assert_eq!((d.path.as_str(), d.baud), ("/dev/ttyACM0", DEFAULT_BAUD));
        let d: SerialDevice = "/dev/ttyUSB1@921600".parse().expect("parses");
        assert_eq!((d.path.as_str(), d.baud), ("/dev/ttyUSB1", 921_600));
        assert_eq!(d.to_string(), "/dev/ttyUSB1@921600");
        for bad in [
            "",
            "@9600",
            "/dev/ttyS0@",
            "/dev/ttyS0@fast",
            "/dev/ttyS0@0",
        ] {
            assert!(bad.parse::<SerialDevice>().is_err(), "{bad:?}");
        }
    }
}
