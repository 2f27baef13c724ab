//! The board layer of QEMU's `mps2-an386`: the CMSDK APB UARTs and a
//! microsecond clock from SysTick. This is the only part that changes on
//! real hardware.

use core::ptr::{read_volatile, write_volatile};
use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::SYST;

/// UART0: the serial protocol.
pub const UART0: usize = 0x4000_4000;
/// UART1: CAN frames as SLCAN text.
pub const UART1: usize = 0x4000_5000;

const DATA: usize = 0x00;
const STATE: usize = 0x04;
const CTRL: usize = 0x08;
const INTCLEAR: usize = 0x0C;
const BAUDDIV: usize = 0x10;
const STATE_TX_FULL: u32 = 1 << 0;
const STATE_RX_FULL: u32 = 1 << 1;
const CTRL_TX_EN: u32 = 1 << 0;
const CTRL_RX_EN: u32 = 1 << 1;
const CTRL_RX_INT_EN: u32 = 1 << 3;
const INT_RX: u32 = 1 << 1;

/// The NVIC lines of the UARTs' receive interrupts on the MPS2 boards.
#[derive(Debug, Clone, Copy)]
pub enum UartRx {
    /// UART0.
    Uart0,
    /// UART1.
    Uart1,
}

// SAFETY: IRQ 0 is UART0 RX and IRQ 2 UART1 RX on mps2-an385/an386 (QEMU's
// `mps2.c`: UART n's RX line is IRQ 2n for n < 3).
unsafe impl cortex_m::interrupt::InterruptNumber for UartRx {
    fn number(self) -> u16 {
        match self {
            UartRx::Uart0 => 0,
            UartRx::Uart1 => 2,
        }
    }
}

/// A CMSDK APB UART at `base`.
#[derive(Debug, Clone, Copy)]
pub struct Uart {
    base: usize,
}

impl Uart {
    /// Enables transmitter and receiver. (The baud divider only has to be
    /// at least 16 for QEMU; the socket carries bytes at any rate.)
    pub fn new(base: usize) -> Self {
        let u = Self::at(base);
        u.write_reg(BAUDDIV, 16);
        u.write_reg(CTRL, CTRL_TX_EN | CTRL_RX_EN);
        u
    }

    /// The UART at `base` as it is configured.
    pub const fn at(base: usize) -> Self {
        Uart { base }
    }

    fn read_reg(&self, off: usize) -> u32 {
        // SAFETY: `base + off` is a register of this UART on this machine.
        unsafe { read_volatile((self.base + off) as *const u32) }
    }

    fn write_reg(&self, off: usize, v: u32) {
        // SAFETY: as above.
        unsafe { write_volatile((self.base + off) as *mut u32, v) }
    }

    /// Raises the receive interrupt for each byte, so that the core can
    /// sleep (`wfi`) between frames instead of spinning: under `-icount`
    /// spinning burns virtual time while QEMU feeds the UART byte by byte,
    /// and a frame then seemed to take longer than the watchdog allows.
    pub fn enable_rx_interrupt(&self) {
        self.write_reg(CTRL, CTRL_TX_EN | CTRL_RX_EN | CTRL_RX_INT_EN);
    }

    /// Acknowledges the receive interrupt.
    pub fn clear_rx_interrupt(&self) {
        self.write_reg(INTCLEAR, INT_RX);
    }

    /// A received byte, if one is waiting.
    pub fn read(&self) -> Option<u8> {
        if self.read_reg(STATE) & STATE_RX_FULL != 0 {
            Some(self.read_reg(DATA) as u8)
        } else {
            None
        }
    }

    /// Sends `bytes`, waiting while the transmitter is full.
    pub fn write_all(&self, bytes: &[u8]) {
        for &b in bytes {
            while self.read_reg(STATE) & STATE_TX_FULL != 0 {}
            self.write_reg(DATA, u32::from(b));
        }
    }
}

/// SysTick wraps counted by its exception.
static WRAPS: AtomicU32 = AtomicU32::new(0);
/// One SysTick exception per millisecond (25 000 ticks): it wakes the core
/// for the watchdog and the heartbeat.
const RELOAD: u32 = 25_000 - 1;
/// The processor clock SysTick counts: 25 MHz on the MPS2 boards.
pub const CPU_HZ: u64 = 25_000_000;

/// Counts SysTick wraps (called from the SysTick exception).
pub fn on_systick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// Starts SysTick on the processor clock, wrapping every millisecond.
pub fn start_clock(mut syst: SYST) {
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
    // Cleared, the counter reads 0 until its first reload, which raises no
    // exception: count from the reload on.
    while SYST::get_current() == 0 {}
}

/// Processor-clock ticks since [`start_clock`].
pub fn ticks() -> u64 {
    cortex_m::interrupt::free(|_| {
        let mut wraps = WRAPS.load(Ordering::Relaxed);
        let val = SYST::get_current();
        // A wrap whose exception is still pending (interrupts are off) has
        // reloaded the counter but not counted yet.
        if cortex_m::peripheral::SCB::is_pendst_pending() && val > RELOAD / 2 {
            wraps += 1;
        }
        u64::from(wraps) * (u64::from(RELOAD) + 1) + u64::from(RELOAD - val)
    })
}

/// Microseconds since [`start_clock`].
pub fn now_us() -> u64 {
    ticks() * 1_000_000 / CPU_HZ
}

/// Runs exactly `2·n` loop instructions (`subs`, `bne`) plus a few to
/// enter and leave: the known length the instruction count is calibrated
/// against.
#[inline(never)]
pub fn known_loop(n: u32) {
    // SAFETY: a register-only loop.
    unsafe {
        core::arch::asm!(
            "1:",
            "subs {0}, {0}, #1",
            "bne 1b",
            inout(reg) n => _,
            options(nomem, nostack),
        );
    }
}
