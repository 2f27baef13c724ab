//! `infeat-sim node --listen ADDR`: the node behind TCP, speaking exactly
//! the firmware's serial protocol, on the host's clock. One connection at a
//! time; each connection gets a fresh node, as a rebooted board would —
//! with one exception: under an upload key, the counter of the last
//! accepted upload carries over from one connection to the next, as a
//! board persists it, so that a reconnection cannot replay an upload.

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
    // Refuse a bad file before the first connection, not at it.
    weighted_node(models, weights)?;
    let mut counter = 0;
    for (served, stream) in listener.incoming().enumerate() {
        let stream = stream.context("accepting a connection")?;
        let peer = stream.peer_addr().ok();
        eprintln!("node: connection from {peer:?}");
        let mut node = weighted_node(models, weights)?;
        if upload_key.is_some() {
            node.set_upload_key(upload_key, counter);
        }
        let ended = session(stream, &mut node);
        counter = node.upload_counter();
        if let Err(e) = ended {
            eprintln!("node: connection from {peer:?} ended: {e:#}");
        }
        if max_connections.is_some_and(|m| served + 1 >= m) {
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

fn session(mut stream: TcpStream, node: &mut HostNode) -> anyhow::Result<()> {
    stream.set_nodelay(true)?;
    stream.set_read_timeout(Some(Duration::from_millis(1)))?;
    serve_stream(&mut stream, node)
}

/// Runs `node` on a byte stream whose reads time out after a millisecond
/// or so, on the host's clock, until the stream ends (a read of 0 bytes)
/// or fails.
pub(crate) fn serve_stream(
    stream: &mut (impl Read + Write),
    node: &mut HostNode,
) -> anyhow::Result<()> {
    let boot = Instant::now();
    let mut clock = move || u64::try_from(boot.elapsed().as_micros()).unwrap_or(u64::MAX);
    let mut buf = [0u8; 4096];
    let mut out = Vec::new();
    loop {
        match stream.read(&mut buf) {
            Ok(0) => return Ok(()),
            Ok(n) => node.receive(&buf[..n], &mut clock, &mut |b: &[u8]| {
                out.extend_from_slice(b)
            }),
            Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {}
            Err(e) => return Err(e).context("reading"),
        }
        node.poll(&mut clock, &mut |b: &[u8]| out.extend_from_slice(b));
        if !out.is_empty() {
            stream.write_all(&out).context("writing")?;
            out.clear();
        }
    }
}
