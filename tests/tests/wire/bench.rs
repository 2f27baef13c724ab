//! A node, the host's end of its link and a clock: the bench the node's
//! and the protocol rules' tests drive (each adds the steps it needs).

use infeat::protocol::message::HostMessage;
use infeat_sim::wire::link::{HostLink, Received};
use infeat_tests::fixtures::{node, TestNode};

/// A node, the host's end of its link and a clock.
pub(crate) struct Bench {
    pub(crate) node: Box<TestNode>,
    pub(crate) link: HostLink,
    pub(crate) now: u64,
}

impl Bench {
    pub(crate) fn new() -> Self {
        Bench {
            node: node(),
            link: HostLink::new(),
            now: 0,
        }
    }

    /// Sends bytes to the node and returns what it answered.
    pub(crate) fn send_bytes(&mut self, bytes: &[u8]) -> Vec<Received> {
        let mut out = Vec::new();
        let now = self.now;
        self.node
            .receive(bytes, &mut || now, &mut |b: &[u8]| out.extend_from_slice(b));
        self.link.receive(&out)
    }

    /// Sends one message, framed, and returns what the node answered.
    pub(crate) fn send(&mut self, msg: &HostMessage<'_>) -> Vec<Received> {
        let f = self.link.frame(msg);
        self.send_bytes(&f)
    }
}
