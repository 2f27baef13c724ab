//! The infeat node on a Cortex-M4F: QEMU's `mps2-an386`, the serial
//! protocol on UART0 (see `docs/PROTOCOL.md`), everything in statics, no
//! heap and no allocator.
//!
//! The controller is MM over two candidates with the identity input-feature
//! pair (the paper's BLR), one adapting online and one holding its prior:
//! the model file's parser is not in the core yet, so no learned networks
//! are baked in. It follows a straight line until the host uploads a path.
//!
//! Semihosting prints, on QEMU's standard output, one calibration line at
//! boot and a report line each time the node leaves [`Mode::Start`]:
//!
//! ```text
//! infeat-firmware: calibration instructions=2000000 ticks=50000 cpu_hz=25000000
//! infeat-firmware: report steps=812 stack_peak_bytes=... stack_capacity_bytes=...
//! ```
#![no_std]
#![no_main]

mod board;
mod stack;

use core::mem::MaybeUninit;
use core::ptr::addr_of_mut;

use cortex_m_rt::{entry, exception, ExceptionFrame};
use cortex_m_semihosting::{debug, hprintln};

use infeat::blr::{Forgetting, NigPrior, RecursiveBlr};
use infeat::controller::{CandidateModel, ControllerConfig, PaperController};
use infeat::input_feature::{FeatureModel, IdentityFeature};
use infeat::model_selection::SelectorConfig;
use infeat::node::{NodeSettings, PaperNode};
use infeat::path::Path;
use infeat::protocol::message::Mode;
use infeat::smpc::SmpcConfig;
use infeat::Interval;
use nalgebra::{Matrix2, Vector2};

type Node = PaperNode<f32, 2>;

static mut NODE: MaybeUninit<Node> = MaybeUninit::uninit();

/// The identity pair with an online model from a weak prior (`w ≈ (1, 0)`:
/// acceleration = command), as the simulator starts its batch fits.
fn candidate(adapt: bool) -> CandidateModel<f32> {
    let prior = NigPrior {
        mean: Vector2::new(1.0, 0.0),
        covariance: Matrix2::identity() * 10.0,
        a: 2.0,
        b: 0.1,
    };
    let blr = || RecursiveBlr::new(prior, Forgetting::default());
    let id = FeatureModel::Identity(IdentityFeature);
    match (blr(), blr()) {
        (Ok(v), Ok(w)) => CandidateModel {
            features: [id.clone(), id],
            online: [v, w],
            adapt,
        },
        _ => fail("invalid prior"),
    }
}

fn config() -> ControllerConfig<f32, 2> {
    ControllerConfig {
        smpc: SmpcConfig::default(),
        command_limits: [
            Interval { lo: -0.5, hi: 1.6 },
            Interval { lo: -1.0, hi: 1.0 },
        ],
        selection: SelectorConfig::default(),
        measurement_std: [0.01, 0.01, 0.002, 0.003, 0.003],
        stop_rate: [1.0, 2.0],
        command_step: [0.2, 0.4],
        stale_after: 3,
    }
}

fn fail(why: &str) -> ! {
    hprintln!("infeat-firmware: error {}", why);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::udf();
    }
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
    let path = match Path::new(&[[0.0f32, 0.0], [100.0, 0.0]]) {
        Ok(p) => p,
        Err(_) => fail("default path"),
    };
    let ctrl = match PaperController::<f32, 2>::new(config(), [candidate(true), candidate(false)], path)
    {
        Ok(c) => c,
        Err(_) => fail("controller configuration"),
    };
    // SAFETY: the only access to NODE; it lives for the program.
    let node: &'static mut Node =
        unsafe { (*addr_of_mut!(NODE)).write(Node::new(ctrl, NodeSettings::default())) };

    let mut clock = board::now_us;
    let mut tx = |bytes: &[u8]| uart.write_all(bytes);
    let mut was_running = false;
    loop {
        while let Some(b) = uart.read() {
            node.receive(&[b], &mut clock, &mut tx);
        }
        node.poll(&mut clock, &mut tx);
        let running = node.mode() == Mode::Start;
        if was_running && !running {
            hprintln!(
                "infeat-firmware: report steps={} stack_peak_bytes={} stack_capacity_bytes={}",
                node.stats().steps,
                stack::peak_bytes(),
                stack::capacity_bytes()
            );
        }
        was_running = running;
    }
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
unsafe fn HardFault(_frame: &ExceptionFrame) -> ! {
    fail("hard fault")
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    hprintln!("infeat-firmware: panic {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::udf();
    }
}
