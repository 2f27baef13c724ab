//! The infeat node on an STM32F405RG (QEMU's `netduinoplus2`, the
//! Crazyflie's chip class): the serial protocol on USART1 (see
//! `docs/PROTOCOL.md`) and CAN frames as SLCAN text on USART2
//! (`docs/infeat.dbc`; QEMU models no bxCAN, so the board layer is what
//! changes on a board with a transceiver), everything in statics, no heap
//! and no allocator.
//!
//! The controller is the paper's MM over two candidates — the identity pair
//! (BLR) and the learned pair (BLR-DNN), both adapting online — from the
//! reference robot's model file baked in at build time
//! ([`infeat::preset::MODEL_FILE`]), with its configuration
//! ([`infeat::preset::firmware_config`], the chip's work budget
//! included). It refuses to start until the host
//! uploads a path (the straight line it is configured with is a
//! placeholder).
//!
//! The loop runs on the process stack (PSP) at the bottom of RAM and the
//! exception handlers on the main stack (MSP) above it (`memory.x`): a
//! stack overflow faults below RAM, and the HardFault handler, on a stack
//! of its own, sends the safe frame and resets ([`fault`]). The
//! independent watchdog resets a loop that hangs.
//!
//! The QEMU test build (`--features qemu`) prints through semihosting, on
//! QEMU's standard output, a calibration line and the boot's stack peak,
//! then a report line (with the control loop's stack peak since boot) each
//! time the node leaves [`Mode::Start`]:
//!
//! ```text
//! infeat-firmware: calibration instructions=2000000 ticks=336000 cpu_hz=168000000
//! infeat-firmware: configured stack_peak_bytes=... stack_capacity_bytes=...
//! infeat-firmware: report steps=812 stack_peak_bytes=... stack_capacity_bytes=... sample_busy_max_us=...
//! ```
//!
//! The shipped build has no semihosting: without a debugger a semihosting
//! call is itself a fault.
#![no_std]
#![no_main]

mod board;
mod fault;
#[cfg(feature = "panic-never")]
mod panic_never;
mod stack;

use core::ptr::addr_of_mut;

use cortex_m_rt::{entry, exception, ExceptionFrame};
use stm32f4xx_hal::pac::{interrupt, Interrupt};

use infeat::node::{Link, NodeSettings, PaperNode};
use infeat::preset;
use infeat::protocol::can::CanFrame;
#[cfg(feature = "semihosting")]
use infeat::protocol::message::Mode;
use infeat::protocol::slcan::{self, SlcanDecoder};

use board::Board;

type Node = PaperNode<f32, 2, 1>;

/// A line on QEMU's standard output in the QEMU test build; nothing in
/// the shipped one.
macro_rules! report {
    ($($arg:tt)*) => {
        #[cfg(feature = "semihosting")]
        cortex_m_semihosting::hprintln!($($arg)*);
    };
}

/// The node, controller and workspaces included, in `.bss`: built at
/// compile time, configured in place at boot (no copy through the stack).
static mut NODE: Node = Node::unconfigured();

fn fail(why: &str) -> ! {
    fault::safe_stop(why)
}

/// Moves the thread onto the process stack (PSP) at the top of its
/// region and runs [`app`] there; the exception handlers keep the main
/// stack (MSP) above it, so a thread stack overflow still finds a stack
/// for the HardFault handler.
#[entry]
fn main() -> ! {
    let top = stack::top();
    // SAFETY: `top` is the top of the thread's stack region (`memory.x`),
    // which nothing else uses; CONTROL = 2 selects the PSP in thread mode
    // (privileged, FPU state cleared: nothing has used the FPU yet), and
    // `app` never returns.
    unsafe {
        core::arch::asm!(
            "msr psp, {top}",
            "msr control, {ctrl}",
            "isb",
            "bl {app}",
            "udf #0",
            top = in(reg) top,
            ctrl = in(reg) 2u32,
            app = sym app,
            options(noreturn),
        )
    }
}

extern "C" fn app() -> ! {
    stack::paint();
    stack::paint_handlers();
    let Ok(mut board) = Board::take() else {
        fail("peripherals")
    };
    #[cfg(feature = "semihosting")]
    calibrate();
    // SAFETY: the only reference to NODE, taken once; it lives for the
    // program and no interrupt handler touches it.
    let node: &'static mut Node = unsafe { &mut *addr_of_mut!(NODE) };
    configure(node);
    // The stack the boot took (decoding the file, building the candidates,
    // configuring the node), apart from what the control steps take later.
    report!(
        "infeat-firmware: configured stack_peak_bytes={} stack_capacity_bytes={}",
        stack::peak_bytes(),
        stack::capacity_bytes()
    );
    // Paint again: the report's peak is the control loop's alone.
    stack::paint();

    let mut clock = board::now_us;
    let mut slcan_rx = SlcanDecoder::new();
    #[cfg(feature = "semihosting")]
    let mut was_running = false;
    // The time the loop is awake between two commands (decoding whatever
    // arrived, garbage included, and the step), and its largest: the load
    // of a sample, which must stay below the sample time.
    #[cfg(feature = "semihosting")]
    let (mut busy_us, mut busy_max_us, mut commands) = (0u64, 0u64, 0u32);
    loop {
        board.watchdog.feed();
        #[cfg(feature = "semihosting")]
        let woke = board::now_us();
        while let Some(b) = board.serial.read() {
            node.receive(&[b], &mut clock, &mut |bytes: &[u8]| {
                board.serial.write_all(bytes)
            });
        }
        while let Some(c) = board.can.read() {
            if let Some(frame) = slcan_rx.push(c) {
                node.receive_can(&frame, &mut clock, &mut |f: &CanFrame| {
                    send_can(&mut board.can, f)
                });
            }
        }
        match node.state_link() {
            Link::Serial => node.poll(&mut clock, &mut |bytes: &[u8]| {
                board.serial.write_all(bytes)
            }),
            Link::Can => node.poll_can(&mut clock, &mut |f: &CanFrame| send_can(&mut board.can, f)),
        }
        #[cfg(feature = "qemu")]
        while let Some(c) = board.faults.read() {
            inject_fault(c);
        }
        #[cfg(feature = "semihosting")]
        {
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
                report!(
                    "infeat-firmware: report steps={} stack_peak_bytes={} stack_capacity_bytes={} sample_busy_max_us={}",
                    node.stats().steps,
                    stack::peak_bytes(),
                    stack::capacity_bytes(),
                    busy_max_us
                );
            }
            was_running = running;
        }
        // Sleep until a byte or the next millisecond tick.
        board.sleep();
    }
}

/// One CAN frame as its SLCAN line on `port`.
fn send_can(port: &mut board::Port<stm32f4xx_hal::pac::USART2>, frame: &CanFrame) {
    let mut line = [0u8; slcan::MAX_LINE + 1];
    let n = slcan::encode(frame, &mut line);
    port.write_all(line.get(..n).unwrap_or(&line));
}

/// Configures the node from the baked model file, streamed into the
/// candidates in place: neither a decoded file nor a path passes through
/// the stack.
#[inline(never)]
fn configure(node: &mut Node) {
    let config = |limits| {
        preset::firmware_config(
            limits,
            preset::MEASUREMENT_STD.map(<f32 as infeat::Scalar>::of),
        )
    };
    if node
        .configure_from_model_bytes(
            NodeSettings::DEFAULT,
            config,
            preset::MODEL_FILE,
            &[[0.0, 0.0], [100.0, 0.0]],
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
#[cfg(feature = "semihosting")]
fn calibrate() {
    const N: u32 = 1_000_000;
    let t0 = board::ticks();
    board::known_loop(N);
    let t1 = board::ticks();
    report!(
        "infeat-firmware: calibration instructions={} ticks={} cpu_hz={}",
        2 * N,
        t1 - t0,
        board::CPU_HZ
    );
}

/// The QEMU test build's fault injection: `H` a HardFault (an undefined
/// instruction, escalated), `S` a stack overflow, `P` a panic.
#[cfg(feature = "qemu")]
fn inject_fault(c: u8) {
    match c {
        b'H' => cortex_m::asm::udf(),
        b'S' => {
            overflow(core::hint::black_box(u32::MAX));
        }
        #[cfg(not(feature = "panic-never"))]
        b'P' => panic!("forced"),
        _ => {}
    }
}

/// Recurses until the thread stack runs out.
#[cfg(feature = "qemu")]
#[inline(never)]
fn overflow(n: u32) -> u32 {
    let frame = core::hint::black_box([n; 64]);
    if n == 0 {
        return 0;
    }
    overflow(core::hint::black_box(n - 1)).wrapping_add(frame[1])
}

#[exception]
fn SysTick() {
    board::on_systick();
}

#[interrupt]
fn USART1() {
    board::mask(Interrupt::USART1);
}

#[interrupt]
fn USART2() {
    board::mask(Interrupt::USART2);
}

#[cfg(feature = "qemu")]
#[interrupt]
fn USART3() {
    board::mask(Interrupt::USART3);
}

#[exception]
unsafe fn HardFault(_frame: &ExceptionFrame) -> ! {
    fault::safe_stop("hard fault")
}

#[cfg(not(feature = "panic-never"))]
#[panic_handler]
fn panic(_info: &core::panic::PanicInfo<'_>) -> ! {
    report!("infeat-firmware: panic {}", _info);
    fault::safe_stop("panic")
}
