//! The controller behind the wire: the host end of the serial and CAN
//! protocol, impaired links, the node served over TCP, and the firmware in
//! QEMU driven in lockstep (HIL).
//!
//! The HIL run ([`hil`]) is built from the firmware's build and figures
//! (`firmware`), QEMU (`qemu`), the byte links to a node (`transport`, and
//! [`serial_device`] for a real serial port) and the lockstep drive over
//! them (`drive`); the node they are checked against is the host's
//! [`preset`] node. A [`session::Booted`] firmware is what the HIL run and
//! the fault bench on the chip start from; [`laps`] drives the node lap
//! after lap over TCP.

pub(crate) mod drive;
pub mod fault_port;
pub mod firmware;
pub mod hil;
pub mod impaired;
pub mod laps;
pub mod link;
pub mod node_server;
pub mod preset;
mod qemu;
pub mod serial_device;
pub mod session;
mod transport;
