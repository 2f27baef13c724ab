//! The byte links the HIL drive talks to a node over: the serial protocol
//! over TCP (QEMU's UART0 or any node behind a socket), SLCAN over TCP
//! (QEMU's UART1) for the CAN link, and the preset node in-process on a
//! virtual clock, for the reference run. The CAN links keep a candump log
//! of their traffic.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::Path as FsPath;
use std::time::Duration;

use anyhow::{bail, Context};
use infeat::protocol::can::CanFrame;
use infeat::protocol::slcan::{self, SlcanDecoder};

use super::preset::{preset_node, HostNode, FIRMWARE_MODELS};

/// A byte link to a node.
pub(super) trait Transport {
    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()>;
    /// Bytes the node sent, waiting up to `timeout` for at least one.
    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Vec<u8>>;
    /// Lets `dt` of the node's time pass (in-process only).
    fn advance(&mut self, _dt_us: u64) {}
    /// The CAN link to the same node, if there is one.
    fn can(&mut self) -> Option<&mut dyn CanLink> {
        None
    }
}

/// The serial link over TCP, and the CAN link beside it when used.
pub(super) struct TcpTransport(TcpStream, Option<SlcanTcp>);

impl TcpTransport {
    /// The serial link on `serial`, and SLCAN on `can` when given.
    pub(super) fn new(serial: TcpStream, can: Option<TcpStream>) -> Self {
        TcpTransport(serial, can.map(SlcanTcp::new))
    }
}

impl Transport for TcpTransport {
    fn can(&mut self) -> Option<&mut dyn CanLink> {
        self.1.as_mut().map(|c| c as &mut dyn CanLink)
    }

    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        self.0.write_all(bytes).context("writing to the node")
    }

    fn recv(&mut self, timeout: Duration) -> anyhow::Result<Vec<u8>> {
        self.0.set_read_timeout(Some(timeout))?;
        let mut buf = [0u8; 4096];
        match self.0.read(&mut buf) {
            Ok(0) => bail!("the node closed the link"),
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

/// A CAN link to a node: frames out, frames in, and a candump log.
pub(super) trait CanLink {
    fn send(&mut self, frames: &[CanFrame], t: f64) -> anyhow::Result<()>;
    /// Sends bytes that are no frames (garbage) on the SLCAN line.
    fn send_raw(&mut self, bytes: &[u8]) -> anyhow::Result<()>;
    /// Frames the node sent, waiting up to `timeout` for at least one.
    fn recv(&mut self, timeout: Duration, t: f64) -> anyhow::Result<Vec<CanFrame>>;
    /// The traffic so far in candump format.
    fn candump(&self) -> &str;
}

/// Writes the candump log `log` to `out/can.log`.
pub(super) fn write_candump(out: &FsPath, log: &str) -> anyhow::Result<()> {
    let path = out.join("can.log");
    std::fs::write(&path, log).with_context(|| format!("writing {}", path.display()))
}

/// One candump line: `(time) can0 123#DEADBEEF`.
fn candump_line(out: &mut String, t: f64, f: &CanFrame) {
    use std::fmt::Write as _;
    let _ = write!(out, "({t:.6}) can0 {:03X}#", f.id);
    for b in f.bytes() {
        let _ = write!(out, "{b:02X}");
    }
    out.push('\n');
}

/// SLCAN over a TCP socket (QEMU's UART1).
struct SlcanTcp {
    stream: TcpStream,
    decoder: SlcanDecoder,
    log: String,
}

impl SlcanTcp {
    fn new(stream: TcpStream) -> Self {
        SlcanTcp {
            stream,
            decoder: SlcanDecoder::new(),
            log: String::new(),
        }
    }
}

impl CanLink for SlcanTcp {
    fn send_raw(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        self.stream
            .write_all(bytes)
            .context("writing SLCAN to the node")
    }

    fn send(&mut self, frames: &[CanFrame], t: f64) -> anyhow::Result<()> {
        let mut bytes = Vec::new();
        for f in frames {
            let mut line = [0u8; slcan::MAX_LINE + 1];
            let n = slcan::encode(f, &mut line);
            bytes.extend_from_slice(&line[..n]);
            candump_line(&mut self.log, t, f);
        }
        self.stream
            .write_all(&bytes)
            .context("writing SLCAN to the node")
    }

    fn recv(&mut self, timeout: Duration, t: f64) -> anyhow::Result<Vec<CanFrame>> {
        self.stream.set_read_timeout(Some(timeout))?;
        let mut buf = [0u8; 4096];
        let n = match self.stream.read(&mut buf) {
            Ok(0) => bail!("the node closed the CAN link"),
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                0
            }
            Err(e) => return Err(e).context("reading SLCAN from the node"),
        };
        let mut out = Vec::new();
        for &c in &buf[..n] {
            if let Some(f) = self.decoder.push(c) {
                candump_line(&mut self.log, t, &f);
                out.push(f);
            }
        }
        Ok(out)
    }

    fn candump(&self) -> &str {
        &self.log
    }
}

/// The preset node in-process, on a virtual clock.
pub(super) struct InProcess {
    node: Box<HostNode>,
    now_us: u64,
    pending: Vec<u8>,
    /// Whether the CAN link is used; its frames waiting, and its log.
    can: bool,
    pending_can: Vec<CanFrame>,
    log: String,
    /// Reads the garbage of a flood as the firmware reads its UART1.
    slcan: SlcanDecoder,
}

impl InProcess {
    /// The preset node, with its CAN link in use when `can`.
    pub(super) fn new(can: bool) -> anyhow::Result<Self> {
        Ok(InProcess {
            node: preset_node(FIRMWARE_MODELS)?,
            now_us: 0,
            pending: Vec::new(),
            can,
            pending_can: Vec::new(),
            log: String::new(),
            slcan: SlcanDecoder::new(),
        })
    }
}

impl CanLink for InProcess {
    fn send_raw(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        // Through an SLCAN decoder, as the firmware reads its UART1.
        let frames: Vec<CanFrame> = bytes.iter().filter_map(|&c| self.slcan.push(c)).collect();
        let now = self.now_us;
        for f in &frames {
            let out = &mut self.pending_can;
            self.node
                .receive_can(f, &mut || now, &mut |g: &CanFrame| out.push(*g));
        }
        Ok(())
    }

    fn send(&mut self, frames: &[CanFrame], t: f64) -> anyhow::Result<()> {
        let now = self.now_us;
        for f in frames {
            candump_line(&mut self.log, t, f);
            let out = &mut self.pending_can;
            self.node
                .receive_can(f, &mut || now, &mut |g: &CanFrame| out.push(*g));
        }
        Ok(())
    }

    fn recv(&mut self, _timeout: Duration, t: f64) -> anyhow::Result<Vec<CanFrame>> {
        let out = std::mem::take(&mut self.pending_can);
        for f in &out {
            candump_line(&mut self.log, t, f);
        }
        Ok(out)
    }

    fn candump(&self) -> &str {
        &self.log
    }
}

impl Transport for InProcess {
    fn send(&mut self, bytes: &[u8]) -> anyhow::Result<()> {
        let now = self.now_us;
        let out = &mut self.pending;
        self.node
            .receive(bytes, &mut || now, &mut |b: &[u8]| out.extend_from_slice(b));
        Ok(())
    }

    fn recv(&mut self, _timeout: Duration) -> anyhow::Result<Vec<u8>> {
        Ok(std::mem::take(&mut self.pending))
    }

    fn advance(&mut self, dt_us: u64) {
        self.now_us += dt_us;
        let now = self.now_us;
        match self.node.state_link() {
            infeat::node::Link::Serial => {
                let out = &mut self.pending;
                self.node
                    .poll(&mut || now, &mut |b: &[u8]| out.extend_from_slice(b));
            }
            infeat::node::Link::Can => {
                let out = &mut self.pending_can;
                self.node
                    .poll_can(&mut || now, &mut |g: &CanFrame| out.push(*g));
            }
        }
    }

    fn can(&mut self) -> Option<&mut dyn CanLink> {
        if self.can {
            Some(self)
        } else {
            None
        }
    }
}
