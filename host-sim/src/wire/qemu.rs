//! QEMU running the firmware: `netduinoplus2` (an STM32F405RG) with
//! USART1 (the serial protocol), USART2 (SLCAN) and USART3 (the test
//! build's fault-injection port) on local TCP ports — QEMU gives its
//! `-serial` options to the USARTs in order — and semihosting on its
//! standard output, under a guard that kills the process when dropped.
//! `-no-reboot`: the firmware's reset after a fault ends QEMU.

use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::Path as FsPath;
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context};

/// A QEMU process that is killed when dropped.
#[derive(Debug)]
pub(super) struct Qemu {
    child: Child,
    lines: mpsc::Receiver<String>,
}

impl Drop for Qemu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Qemu {
    /// Whether the process still runs.
    pub(super) fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    /// The next line of semihosting output that starts with `prefix`.
    pub(super) fn line(&self, prefix: &str, timeout: Duration) -> anyhow::Result<String> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) if l.starts_with(prefix) => return Ok(l),
                Ok(l) if l.contains("infeat-firmware: error") || l.contains("panic") => {
                    bail!("the firmware failed: {l}")
                }
                Ok(_) => {}
                Err(_) => bail!("no {prefix:?} line from the firmware within {timeout:?}"),
            }
        }
    }
}

/// A local TCP port nothing listens on.
fn free_port() -> anyhow::Result<u16> {
    let l = TcpListener::bind("127.0.0.1:0").context("finding a free port")?;
    Ok(l.local_addr()?.port())
}

/// Connects to QEMU's `what` on local `port`, waiting up to 20 s for it
/// to listen.
fn connect(port: u16, what: &str) -> anyhow::Result<TcpStream> {
    let addr: SocketAddr = ([127, 0, 0, 1], port).into();
    let deadline = Instant::now() + Duration::from_secs(20);
    let stream = loop {
        match TcpStream::connect(addr) {
            Ok(s) => break s,
            Err(_) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(50)),
            Err(e) => return Err(e).with_context(|| format!("connecting to QEMU's {what}")),
        }
    };
    stream.set_nodelay(true)?;
    Ok(stream)
}

/// The machine the firmware runs on.
pub const BOARD: &str = "netduinoplus2";

/// The connections to a running firmware's USARTs.
pub(super) struct Ports {
    /// USART1: the serial protocol.
    pub serial: TcpStream,
    /// USART2 (SLCAN), when asked for.
    pub can: Option<TcpStream>,
    /// USART3 (fault injection), when asked for.
    pub faults: Option<TcpStream>,
}

/// QEMU with USART1, USART2 and USART3 on local TCP ports; a connection
/// to USART1, and to USART2 when `can`, to USART3 when `faults`.
pub(super) fn launch_qemu(elf: &FsPath, can: bool, faults: bool) -> anyhow::Result<(Qemu, Ports)> {
    let port = free_port()?;
    let uart0 = format!("socket,id=uart0,host=127.0.0.1,port={port},server=on,wait=off");
    let (qemu, [port1, port2]) = spawn_qemu(elf, &uart0)?;
    let serial = connect(port, "USART1")?;
    let can = can.then(|| connect(port1, "USART2")).transpose()?;
    let faults = faults.then(|| connect(port2, "USART3")).transpose()?;
    Ok((
        qemu,
        Ports {
            serial,
            can,
            faults,
        },
    ))
}

/// QEMU with USART1 on a pseudo-terminal, as a board's serial device is
/// reached; the pty's path (QEMU prints it on its standard output).
pub(super) fn launch_qemu_pty(elf: &FsPath) -> anyhow::Result<(Qemu, String)> {
    let (qemu, _) = spawn_qemu(elf, "pty,id=uart0")?;
    let line = qemu.line("char device redirected to ", Duration::from_secs(20))?;
    let path = line
        .trim_start_matches("char device redirected to ")
        .split_whitespace()
        .next()
        .context("no pty path in QEMU's line")?
        .to_owned();
    Ok((qemu, path))
}

/// QEMU on the firmware with USART1 on the chardev `uart0` (id `uart0`)
/// and USART2 and USART3 on local TCP ports, which are returned.
fn spawn_qemu(elf: &FsPath, uart0: &str) -> anyhow::Result<(Qemu, [u16; 2])> {
    let port1 = free_port()?;
    let port2 = free_port()?;
    let mut child = Command::new("qemu-system-arm")
        .args([
            "-machine",
            BOARD,
            "-nographic",
            "-no-reboot",
            "-monitor",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
            "-icount",
            "shift=0",
            "-chardev",
            uart0,
            "-serial",
            "chardev:uart0",
            "-chardev",
            &format!("socket,id=uart1,host=127.0.0.1,port={port1},server=on,wait=off"),
            "-serial",
            "chardev:uart1",
            "-chardev",
            &format!("socket,id=uart2,host=127.0.0.1,port={port2},server=on,wait=off"),
            "-serial",
            "chardev:uart2",
        ])
        .args(
            std::env::var("INFEAT_QEMU_TRACE")
                .map(|f| {
                    vec![
                        "-d".to_owned(),
                        "in_asm,exec,nochain".to_owned(),
                        "-D".to_owned(),
                        f,
                    ]
                })
                .unwrap_or_default(),
        )
        .arg("-kernel")
        .arg(elf)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .context("starting qemu-system-arm (apt-get install qemu-system-arm)")?;
    let stdout = child.stdout.take().context("QEMU's standard output")?;
    let (tx, lines) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    Ok((Qemu { child, lines }, [port1, port2]))
}
