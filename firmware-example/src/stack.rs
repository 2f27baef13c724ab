//! Stack high-water mark by painting: every word between the end of the
//! statics and a little below the current stack pointer is filled with a
//! pattern at boot; the deepest word no longer holding it marks the peak.

const PAINT: u32 = 0xA5C3_5A3C;
/// Words left unpainted below the stack pointer at boot (the painting
/// function's own frame).
const MARGIN_WORDS: usize = 64;

extern "C" {
    /// End of `.bss`/`.uninit` (cortex-m-rt's heap start): the stack's floor.
    static mut __sheap: u32;
    /// Initial stack pointer: the top of RAM.
    static _stack_start: u32;
}

fn floor() -> *mut u32 {
    core::ptr::addr_of_mut!(__sheap)
}

fn top() -> usize {
    core::ptr::addr_of!(_stack_start) as usize
}

/// Paints the unused stack. Call first thing in `main`.
#[inline(never)]
pub fn paint() {
    let sp = cortex_m::register::msp::read() as usize;
    let mut p = floor();
    let end = sp - 4 * MARGIN_WORDS;
    while (p as usize) < end {
        // SAFETY: between the end of the statics and below the live stack.
        unsafe {
            p.write_volatile(PAINT);
            p = p.add(1);
        }
    }
}

/// Bytes of stack used at the deepest so far.
pub fn peak_bytes() -> usize {
    let mut p = floor() as *const u32;
    let t = top();
    // SAFETY: reads stay between the floor and the top of RAM.
    unsafe {
        while (p as usize) < t && p.read_volatile() == PAINT {
            p = p.add(1);
        }
    }
    t - p as usize
}

/// Bytes from the floor to the top of RAM that the stack may use.
pub fn capacity_bytes() -> usize {
    top() - floor() as usize
}
