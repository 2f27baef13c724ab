//! The firmware in QEMU as the node end of the bench: the bytes due are
//! written to its USART, and what it sends is read back as whole serial
//! frames or CAN frames, so that each passes the bench's wire as the
//! in-process node's do.

use std::io::{ErrorKind, Read, Write};
use std::net::TcpStream;
use std::time::Duration;

use anyhow::{bail, Context};
use infeat::protocol::can::CanFrame;
use infeat::protocol::message::NodeConfig;
use infeat::protocol::slcan::SlcanDecoder;

use crate::wire::session::Booted;

use super::scenarios::LinkKind;

/// The firmware, its links, and what the bench learnt of it.
pub(super) struct Chip {
    pub(super) fw: Booted,
    /// Bytes of a serial frame whose delimiter has not come yet.
    partial: Vec<u8>,
    slcan: SlcanDecoder,
    /// Why the link ended (the firmware reset, or QEMU died).
    pub(super) down: Option<String>,
    /// Its configuration, as it described it at the set-up.
    pub(super) config: Option<NodeConfig>,
    /// Estimates the firmware did not answer within the bench's timeout.
    pub(super) unanswered: usize,
}

impl Chip {
    pub(super) fn new(fw: Booted) -> Self {
        Chip {
            fw,
            partial: Vec::new(),
            slcan: SlcanDecoder::new(),
            down: None,
            config: None,
            unanswered: 0,
        }
    }

    fn stream(&mut self, link: LinkKind) -> anyhow::Result<&mut TcpStream> {
        match link {
            LinkKind::Serial => Ok(&mut self.fw.serial),
            LinkKind::Can => self.fw.can.as_mut().context("no CAN link to the firmware"),
        }
    }

    /// Writes `bytes` to the link's USART.
    pub(super) fn write(&mut self, link: LinkKind, bytes: &[u8]) -> anyhow::Result<()> {
        self.stream(link)?
            .write_all(bytes)
            .context("writing to the firmware")
    }

    /// What the firmware sent on the link, waiting up to `timeout` for a
    /// first byte (not at all when zero): whole serial frames, delimiter
    /// included, or CAN frames.
    pub(super) fn read(
        &mut self,
        link: LinkKind,
        timeout: Duration,
    ) -> anyhow::Result<(Vec<Vec<u8>>, Vec<CanFrame>)> {
        let s = self.stream(link)?;
        if timeout.is_zero() {
            s.set_nonblocking(true)?;
        } else {
            s.set_nonblocking(false)?;
            s.set_read_timeout(Some(timeout))?;
        }
        let mut buf = [0u8; 4096];
        let n = match s.read(&mut buf) {
            Ok(0) => bail!("the firmware closed the link (QEMU ended: a reset)"),
            Ok(n) => n,
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => 0,
            Err(e) => return Err(e).context("reading from the firmware"),
        };
        let (mut frames, mut can) = (Vec::new(), Vec::new());
        for &b in &buf[..n] {
            match link {
                LinkKind::Serial => {
                    self.partial.push(b);
                    if b == 0x00 {
                        frames.push(std::mem::take(&mut self.partial));
                    }
                }
                LinkKind::Can => can.extend(self.slcan.push(b)),
            }
        }
        Ok((frames, can))
    }
}
