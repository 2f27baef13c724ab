//! The board layer of the STM32F405RG (QEMU's `netduinoplus2`): the
//! clocks, USART1 (the serial protocol) and USART2 (SLCAN) through
//! `stm32f4xx-hal`, a microsecond clock from SysTick, the independent
//! watchdog, and the raw register writes the fault handlers use. This is
//! the only part that changes on another board.

use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::peripheral::syst::SystClkSource;
use cortex_m::peripheral::{NVIC, SYST};
use embedded_hal_nb::serial::{Read, Write};
use stm32f4xx_hal::pac::{self, Interrupt};
use stm32f4xx_hal::prelude::*;
use stm32f4xx_hal::serial::{Rx, RxListen, Serial, Tx};
use stm32f4xx_hal::watchdog::IndependentWatchdog;

/// The processor clock SysTick counts: 168 MHz (the chip's maximum, and
/// what QEMU's netduinoplus2 runs at whatever the RCC is told).
pub const CPU_HZ: u64 = 168_000_000;
/// One SysTick exception per millisecond: it counts the clock's wraps and
/// wakes the core for the node's watchdog and heartbeat.
const RELOAD: u32 = (CPU_HZ / 1000) as u32 - 1;
/// The independent watchdog's period: a loop that does not come round
/// within it (a hung step; a step takes at most a sample, 100 ms) is reset.
const WATCHDOG_MS: u32 = 500;
/// The links' line rate (QEMU's sockets carry bytes at any rate).
const BAUD: u32 = 115_200;

/// The peripherals the firmware uses, configured.
pub struct Board {
    /// USART1: the serial protocol.
    pub serial: Port<pac::USART1>,
    /// USART2: CAN frames as SLCAN text.
    pub can: Port<pac::USART2>,
    /// The independent watchdog, running.
    pub watchdog: Watchdog,
    /// USART3: the QEMU test build's fault-injection port.
    #[cfg(feature = "qemu")]
    pub faults: Port<pac::USART3>,
}

/// Why the board could not be brought up.
#[derive(Debug, Clone, Copy)]
pub enum BoardError {
    /// The peripherals were taken already.
    Taken,
    /// A USART refused its configuration.
    Usart,
}

impl Board {
    /// Starts the clocks, SysTick, the USARTs (receive interrupts on) and
    /// the watchdog.
    pub fn take() -> Result<Self, BoardError> {
        let dp = pac::Peripherals::take().ok_or(BoardError::Taken)?;
        let cp = cortex_m::Peripherals::take().ok_or(BoardError::Taken)?;
        let rcc = dp.RCC.constrain();
        // QEMU models no RCC (it reads as zero), so the HAL's wait for the
        // HSE and the PLL to report ready never ends there: the QEMU build
        // stays on the internal 16 MHz oscillator. The chip runs from the
        // Netduino Plus 2's 25 MHz crystal through the PLL at 168 MHz.
        #[cfg(feature = "qemu")]
        let clocks = rcc.cfgr.freeze();
        #[cfg(not(feature = "qemu"))]
        let clocks = rcc
            .cfgr
            .use_hse(25.MHz())
            .sysclk((CPU_HZ as u32).Hz())
            .freeze();
        start_clock(cp.SYST);

        let gpioa = dp.GPIOA.split();
        let serial = Serial::new(dp.USART1, (gpioa.pa9, gpioa.pa10), BAUD.bps(), &clocks)
            .map_err(|_| BoardError::Usart)?;
        let can = Serial::new(dp.USART2, (gpioa.pa2, gpioa.pa3), BAUD.bps(), &clocks)
            .map_err(|_| BoardError::Usart)?;
        #[cfg(feature = "qemu")]
        let faults = {
            let gpiob = dp.GPIOB.split();
            Serial::new(dp.USART3, (gpiob.pb10, gpiob.pb11), BAUD.bps(), &clocks)
                .map_err(|_| BoardError::Usart)?
        };
        let mut board = Board {
            serial: Port::new(serial, Interrupt::USART1),
            can: Port::new(can, Interrupt::USART2),
            watchdog: Watchdog::start(dp.IWDG),
            #[cfg(feature = "qemu")]
            faults: Port::new(faults, Interrupt::USART3),
        };
        board.serial.listen();
        board.can.listen();
        #[cfg(feature = "qemu")]
        board.faults.listen();
        Ok(board)
    }

    /// Sleeps until a byte arrives on a port or SysTick ticks (at most a
    /// millisecond). A byte that came in since the ports were last drained
    /// ends the sleep at once.
    pub fn sleep(&self) {
        cortex_m::interrupt::free(|_| {
            // With interrupts off, an unmasked line whose byte is waiting
            // is pending and `wfi` returns at once; its handler runs (and
            // masks it again) when interrupts come back on.
            self.serial.unmask();
            self.can.unmask();
            #[cfg(feature = "qemu")]
            self.faults.unmask();
            cortex_m::asm::wfi();
        });
    }
}

/// A USART with its receive interrupt.
pub struct Port<U: stm32f4xx_hal::serial::Instance> {
    tx: Tx<U>,
    rx: Rx<U>,
    irq: Interrupt,
}

impl<U: stm32f4xx_hal::serial::Instance> Port<U> {
    fn new(serial: Serial<U>, irq: Interrupt) -> Self {
        let (tx, rx) = serial.split();
        Port { tx, rx, irq }
    }

    /// Raises the receive interrupt for each byte, so that the core sleeps
    /// (`wfi`) between frames instead of spinning: under `-icount`
    /// spinning burns virtual time while QEMU feeds the USART byte by
    /// byte. The handler only masks the line; the loop drains the port.
    fn listen(&mut self) {
        self.rx.listen();
    }

    fn unmask(&self) {
        // SAFETY: the handler of this line only masks it again.
        unsafe { NVIC::unmask(self.irq) }
    }

    /// A received byte, if one is waiting. A receive error (overrun,
    /// framing, noise) drops the byte: the protocol's CRC and framing
    /// resynchronise at the next delimiter.
    pub fn read(&mut self) -> Option<u8> {
        self.rx.read().ok()
    }

    /// Sends `bytes`, waiting while the transmitter is busy.
    pub fn write_all(&mut self, bytes: &[u8]) {
        for &b in bytes {
            while self.tx.write(b).is_err() {}
        }
    }
}

/// Masks a USART's receive interrupt (called from its handler): the
/// byte stays in the data register until the loop reads it.
pub fn mask(irq: Interrupt) {
    NVIC::mask(irq);
}

/// The independent watchdog (IWDG, on the 32 kHz LSI): the loop feeds it
/// once per round. QEMU 7.2 does not model it.
pub struct Watchdog(IndependentWatchdog);

impl Watchdog {
    fn start(iwdg: pac::IWDG) -> Self {
        let mut w = IndependentWatchdog::new(iwdg);
        w.start(WATCHDOG_MS.millis());
        Watchdog(w)
    }

    /// Restarts the watchdog's count.
    pub fn feed(&mut self) {
        self.0.feed();
    }
}

/// Writes `bytes` to USART1 and USART2 by their registers, whatever the
/// state of the firmware's own handles: for the fault handlers, which
/// cannot borrow them.
pub fn fault_write(serial: &[u8], can: &[u8]) {
    // SAFETY: USART1 and USART2 were configured at boot (or the fault came
    // before, and the writes go nowhere); the handler that calls this
    // never returns to code that uses them.
    let (u1, u2) = unsafe { (&*pac::USART1::ptr(), &*pac::USART2::ptr()) };
    for &b in serial {
        while u1.sr().read().txe().bit_is_clear() {}
        u1.dr().write(|w| unsafe { w.dr().bits(u16::from(b)) });
    }
    for &b in can {
        while u2.sr().read().txe().bit_is_clear() {}
        u2.dr().write(|w| unsafe { w.dr().bits(u16::from(b)) });
    }
    // The last byte leaves the shift register before the reset.
    while u1.sr().read().tc().bit_is_clear() || u2.sr().read().tc().bit_is_clear() {}
}

/// SysTick wraps counted by its exception.
static WRAPS: AtomicU32 = AtomicU32::new(0);

/// Counts SysTick wraps (called from the SysTick exception).
pub fn on_systick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

/// Starts SysTick on the processor clock, wrapping every millisecond.
fn start_clock(mut syst: SYST) {
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
    // Cleared, the counter reads 0 until its first reload, which raises no
    // exception: count from the reload on.
    while SYST::get_current() == 0 {}
}

/// Processor-clock ticks since the board was taken.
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

/// Microseconds since the board was taken.
pub fn now_us() -> u64 {
    ticks() * 1_000_000 / CPU_HZ
}

/// Runs exactly `2·n` loop instructions (`subs`, `bne`) plus a few to
/// enter and leave: the known length the instruction count is calibrated
/// against.
#[cfg(feature = "semihosting")]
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
