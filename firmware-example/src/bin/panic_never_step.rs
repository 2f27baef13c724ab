//! Link-time check of the control step (`cargo build --release --features
//! panic-never --bin panic-never-step`): a `PaperController<f32, 2, 1>` —
//! the firmware's controller — in a `static` whose contents the optimiser
//! cannot see (the reference goes through `black_box`), stepped on a state
//! it cannot see either. The link succeeds only if no panic is reachable
//! from [`Controller::step`], [`Controller::stop_step`] and
//! [`Controller::restart`] for *any* contents of the controller: every
//! configuration, model, path, plan and selector window it may hold, and
//! every measured state, NaN and infinities included.
//!
//! It is built, never run: a controller of unknown contents is not one
//! the firmware could step.
#![no_std]
#![no_main]

#[path = "../panic_never.rs"]
mod panic_never;

// The device crate's interrupt vectors (cortex-m-rt's `device` feature).
use stm32f4xx_hal as _;

use core::hint::black_box;
use core::ptr::addr_of_mut;

use cortex_m_rt::entry;
use infeat::controller::PaperController;
use infeat::State;

static mut CONTROLLER: PaperController<f32, 2, 1> = PaperController::unconfigured();

#[entry]
fn main() -> ! {
    // SAFETY: the only reference to CONTROLLER; no interrupt handler
    // touches it.
    let ctrl: &mut PaperController<f32, 2, 1> =
        unsafe { &mut *black_box(addr_of_mut!(CONTROLLER)) };
    loop {
        let measured: State<f32> = black_box(State::default());
        match black_box(0u8) {
            0 => {
                black_box(ctrl.step(&measured));
            }
            1 => {
                black_box(ctrl.stop_step(Some(&measured)));
            }
            2 => {
                black_box(ctrl.stop_step(None));
            }
            _ => ctrl.restart(),
        }
    }
}
