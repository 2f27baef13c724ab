//! `infeat-sim node --listen ADDR`: the node behind TCP, speaking exactly
//! the firmware's serial protocol, on the host's clock. One connection at a
//! time, and one node for the server's life, as a board is one device for
//! its uptime: a connection's end is a host gone silent (the node's
//! watchdog runs on between connections), and the next connection is a
//! host restart, heard as `docs/PROTOCOL.md` says. The node keeps its path,
//! configuration, models, mode, upload counter and uptime throughout.

use std::io::{ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream};
use std::time::{Duration, Instant};

use anyhow::Context;

use infeat::smpc::CostWeights;

use crate::wire::preset::{preset_node_weighted, HostNode, FIRMWARE_MODELS};

/// Serves connections on `addr` until an error, each node starting from the
/// model file `models` (`None`: the firmware's baked-in file);
/// `max_connections` ends it after that many (for tests; `None`: forever).
pub fn serve(
    addr: &str,
    models: Option<&[u8]>,
    max_connections: Option<usize>,
) -> anyhow::Result<()> {
    serve_weighted(addr, models, None, None, max_connections)
}

/// [`serve`] with the SMPC's cost weights set to `weights` (a file of
/// `infeat-sim tune`) instead of the preset's, and uploads authenticated
/// under `upload_key` if given ([`infeat::node::Node::set_upload_key`]).
pub fn serve_weighted(
    addr: &str,
    models: Option<&[u8]>,
    weights: Option<CostWeights<f64>>,
    upload_key: Option<[u8; 32]>,
    max_connections: Option<usize>,
) -> anyhow::Result<()> {
    let listener = TcpListener::bind(addr).with_context(|| format!("listening on {addr}"))?;
    eprintln!("node: listening on {}", listener.local_addr()?);
    serve_listener(listener, models, weights, upload_key, max_connections)
}

/// [`serve`] on a bound listener.
pub fn serve_on(
    listener: TcpListener,
    models: Option<&[u8]>,
    max_connections: Option<usize>,
) -> anyhow::Result<()> {
    serve_listener(listener, models, None, None, max_connections)
}

/// [`serve_on`] with uploads authenticated under `upload_key`.
pub fn serve_on_with_key(
    listener: TcpListener,
    upload_key: [u8; 32],
    max_connections: Option<usize>,
) -> anyhow::Result<()> {
    serve_listener(listener, None, None, Some(upload_key), max_connections)
}

fn serve_listener(
    listener: TcpListener,
    models: Option<&[u8]>,
    weights: Option<CostWeights<f64>>,
    upload_key: Option<[u8; 32]>,
    max_connections: Option<usize>,
) -> anyhow::Result<()> {
    let models = models.unwrap_or(FIRMWARE_MODELS);
    // One node for the server's life, as one board for its uptime.
    let mut node = weighted_node(models, weights)?;
    if upload_key.is_some() {
        node.set_upload_key(upload_key, 0);
    }
    let boot = Instant::now();
    let mut clock = move || u64::try_from(boot.elapsed().as_micros()).unwrap_or(u64::MAX);
    listener
        .set_nonblocking(true)
        .context("a non-blocking listener")?;
    let mut served = 0;
    loop {
        let (stream, peer) = match listener.accept() {
            Ok(accepted) => accepted,
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                // No host: the node's clockwork goes on (a driving robot's
                // watchdog trips), its messages to nobody.
                node.poll(&mut clock, &mut |_: &[u8]| {});
                std::thread::sleep(Duration::from_millis(1));
                continue;
            }
            Err(e) => return Err(e).context("accepting a connection"),
        };
        stream.set_nonblocking(false)?;
        eprintln!("node: connection from {peer}");
        // A delimiter ends whatever frame the last host left cut off.
        node.receive(&[0], &mut clock, &mut |_: &[u8]| {});
        if let Err(e) = session(stream, &mut node, &mut clock) {
            eprintln!("node: connection from {peer} ended: {e:#}");
        }
        served += 1;
        if max_connections.is_some_and(|m| served >= m) {
            break;
        }
    }
    Ok(())
}

/// The preset node, with `weights` for the SMPC's if given.
pub(crate) fn weighted_node(
    models: &[u8],
    weights: Option<CostWeights<f64>>,
) -> anyhow::Result<Box<HostNode>> {
    preset_node_weighted(models, weights.map(|w| w.cast::<f32>()))
}

fn session(
    mut stream: TcpStream,
    node: &mut HostNode,
    clock: &mut impl FnMut() -> u64,
) -> anyhow::Result<()> {
    stream.set_nodelay(true)?;
    stream.set_read_timeout(Some(Duration::from_millis(1)))?;
    serve_stream(&mut stream, node, clock)
}

/// Runs `node` on a byte stream whose reads time out after a millisecond
/// or so, on `clock`, until the stream ends (a read of 0 bytes) or fails.
pub(crate) fn serve_stream(
    stream: &mut (impl Read + Write),
    node: &mut HostNode,
    clock: &mut impl FnMut() -> u64,
) -> anyhow::Result<()> {
    let mut buf = [0u8; 4096];
    let mut out = Vec::new();
    loop {
        match stream.read(&mut buf) {
            Ok(0) => return Ok(()),
            Ok(n) => node.receive(&buf[..n], clock, &mut |b: &[u8]| out.extend_from_slice(b)),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => return Err(e).context("reading"),
        }
        node.poll(clock, &mut |b: &[u8]| out.extend_from_slice(b));
        if !out.is_empty() {
            stream.write_all(&out).context("writing")?;
            out.clear();
        }
    }
}
