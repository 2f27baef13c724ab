//! The infeat node on a Cortex-M4F: QEMU's `mps2-an386`, the serial
//! protocol on UART0 (see `docs/PROTOCOL.md`) and CAN frames as SLCAN text
//! on UART1 (`docs/infeat.dbc`; QEMU has no CAN controller on this machine,
//! so the board layer is what changes on hardware with one), everything in
//! statics, no heap and no allocator.
//!
//! The controller is the paper's MM over two candidates — the identity pair
//! (BLR) and the learned pair (BLR-DNN), both adapting online — from the
//! reference robot's model file baked in at build time
//! ([`infeat::preset::MODEL_FILE`]), with its configuration
//! ([`infeat::preset::config_for`]). It refuses to start until the host
//! uploads a path (the straight line it is configured with is a
//! placeholder).
//!
//! Semihosting prints, on QEMU's standard output, a calibration line and
//! the boot's stack peak, then a report line (with the control loop's
//! stack peak since boot) each time the node leaves [`Mode::Start`]:
//!
//! ```text
//! infeat-firmware: calibration instructions=2000000 ticks=50000 cpu_hz=25000000
//! infeat-firmware: configured stack_peak_bytes=...
//! infeat-firmware: report steps=812 stack_peak_bytes=... stack_capacity_bytes=... sample_busy_max_us=...
//! ```
#![no_std]
#![no_main]

mod board;
#[cfg(feature = "panic-never")]
mod panic_never;
mod stack;

use core::ptr::addr_of_mut;

use cortex_m_rt::{entry, exception, ExceptionFrame};
use cortex_m_semihosting::{debug, hprintln};

use infeat::model_file::ModelFile;
use infeat::node::{Link, NodeSettings, PaperNode};
use infeat::path::Path;
use infeat::preset;
use infeat::protocol::can::CanFrame;
use infeat::protocol::message::Mode;
use infeat::protocol::slcan::{self, SlcanDecoder};

type Node = PaperNode<f32, 2>;

/// The node, controller and workspaces included, in `.bss`: built at
/// compile time, configured in place at boot (no copy through the stack).
static mut NODE: Node = Node::unconfigured();

fn fail(why: &str) -> ! {
    hprintln!("infeat-firmware: error {}", why);
    debug::exit(debug::EXIT_FAILURE);
    // Not reached under QEMU; on a board without a debugger, trap.
    cortex_m::asm::udf()
}

#[entry]
fn main() -> ! {
    stack::paint();
    let Some(p) = cortex_m::Peripherals::take() else {
        fail("peripherals taken")
    };
    board::start_clock(p.SYST);
    calibrate();

    let uart = board::Uart::new(board::UART0);
    let can_uart = board::Uart::new(board::UART1);
    uart.enable_rx_interrupt();
    can_uart.enable_rx_interrupt();
    // SAFETY: the handler (DefaultHandler) only acknowledges the interrupts.
    unsafe {
        cortex_m::peripheral::NVIC::unmask(board::UartRx::Uart0);
        cortex_m::peripheral::NVIC::unmask(board::UartRx::Uart1);
    }
    // SAFETY: the only reference to NODE, taken once; it lives for the
    // program and no interrupt handler touches it.
    let node: &'static mut Node = unsafe { &mut *addr_of_mut!(NODE) };
    configure(node);
    // The stack the boot took (decoding the file, building the candidates,
    // configuring the node), apart from what the control steps take later.
    hprintln!(
        "infeat-firmware: configured stack_peak_bytes={}",
        stack::peak_bytes()
    );
    // Paint again: the report's peak is the control loop's alone.
    stack::paint();

    let mut clock = board::now_us;
    let mut tx = |bytes: &[u8]| uart.write_all(bytes);
    let mut tx_can = |frame: &CanFrame| {
        let mut line = [0u8; slcan::MAX_LINE + 1];
        let n = slcan::encode(frame, &mut line);
        can_uart.write_all(line.get(..n).unwrap_or(&line));
    };
    let mut slcan_rx = SlcanDecoder::new();
    let mut was_running = false;
    // The time the loop is awake between two commands (decoding whatever
    // arrived, garbage included, and the step), and its largest: the load
    // of a sample, which must stay below the sample time.
    let (mut busy_us, mut busy_max_us, mut commands) = (0u64, 0u64, 0u32);
    loop {
        let woke = board::now_us();
        while let Some(b) = uart.read() {
            node.receive(&[b], &mut clock, &mut tx);
        }
        while let Some(c) = can_uart.read() {
            if let Some(frame) = slcan_rx.push(c) {
                node.receive_can(&frame, &mut clock, &mut tx_can);
            }
        }
        match node.state_link() {
            Link::Serial => node.poll(&mut clock, &mut tx),
            Link::Can => node.poll_can(&mut clock, &mut tx_can),
        }
        busy_us += board::now_us().saturating_sub(woke);
        if node.stats().commands != commands {
            commands = node.stats().commands;
            busy_max_us = busy_max_us.max(busy_us);
            busy_us = 0;
        }
        let running = node.mode() == Mode::Start;
        if !running {
            // Uploads and configuration between runs are not a sample's.
            busy_us = 0;
        }
        if was_running && !running {
            hprintln!(
                "infeat-firmware: report steps={} stack_peak_bytes={} stack_capacity_bytes={} sample_busy_max_us={}",
                node.stats().steps,
                stack::peak_bytes(),
                stack::capacity_bytes(),
                busy_max_us
            );
        }
        was_running = running;
        // Sleep until a byte or the next millisecond tick.
        cortex_m::asm::wfi();
    }
}

/// Configures the node from the baked model file. Its own frame, not
/// inlined: the decoded file and the path it holds for the while (about
/// 30 kB) are given back before the control loop runs.
#[inline(never)]
fn configure(node: &mut Node) {
    let path = match Path::new(&[[0.0f32, 0.0], [100.0, 0.0]]) {
        Ok(p) => p,
        Err(_) => fail("default path"),
    };
    // Decoded in place: `decode` would return a second file through its
    // frame.
    let mut file = ModelFile::<f32>::empty();
    if file.decode_into(preset::MODEL_FILE).is_err() {
        fail("the baked model file does not decode")
    }
    if node
        .configure_from_file(
            NodeSettings::DEFAULT,
            preset::config_for(&file),
            &file,
            path,
        )
        .is_err()
    {
        fail("controller configuration")
    }
    // Which model file the description names.
    node.set_model_crc(infeat::node::model_file_crc(preset::MODEL_FILE));
}

/// Times a loop of known length, so the host can turn the clock's
/// microseconds into instructions (`-icount shift=0`: one instruction per
/// nanosecond of virtual time, if QEMU keeps to it).
fn calibrate() {
    const N: u32 = 1_000_000;
    let t0 = board::ticks();
    board::known_loop(N);
    let t1 = board::ticks();

    hprintln!(
        "infeat-firmware: calibration instructions={} ticks={} cpu_hz={}",
        2 * N,
        t1 - t0,
        board::CPU_HZ
    );
}

#[exception]
fn SysTick() {
    board::on_systick();
}

#[exception]
unsafe fn DefaultHandler(_irqn: i16) {
    board::Uart::at(board::UART0).clear_rx_interrupt();
    board::Uart::at(board::UART1).clear_rx_interrupt();
}

#[exception]
unsafe fn HardFault(_frame: &ExceptionFrame) -> ! {
    fail("hard fault")
}

#[cfg(not(feature = "panic-never"))]
#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    hprintln!("infeat-firmware: panic {}", info);
    debug::exit(debug::EXIT_FAILURE);
    // Not reached under QEMU; on a board without a debugger, trap.
    cortex_m::asm::udf()
}
