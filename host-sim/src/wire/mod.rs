//! The controller behind the wire: the host end of the serial and CAN
//! protocol, impaired links, the node served over TCP, and the firmware in
//! QEMU driven in lockstep (HIL).

pub mod hil;
pub mod impaired;
pub mod link;
pub mod node_server;
