//! Stack high-water mark by painting: every word of the thread's stack
//! region (`_stack_end` to `_thread_stack_start`, `memory.x`) below a
//! little under the current stack pointer is filled with a pattern; the
//! deepest word no longer holding it marks the peak. The handlers' (main)
//! stack, above it up to `_stack_start`, is painted the same way at boot,
//! so the fault path can tell how deep the handlers went.

const PAINT: u32 = 0xA5C3_5A3C;
/// Words left unpainted below the stack pointer (the painting function's
/// own frame).
const MARGIN_WORDS: usize = 64;

extern "C" {
    /// The bottom of the stack region: an overflow runs below it and faults.
    static mut _stack_end: u32;
    /// The top of the thread's (process) stack, the bottom of the
    /// handlers' (main) stack.
    static mut _thread_stack_start: u32;
    /// The top of the handlers' stack.
    static _stack_start: u32;
}

fn floor() -> *mut u32 {
    core::ptr::addr_of_mut!(_stack_end)
}

/// The top of the thread's stack, where the process stack pointer starts.
pub fn top() -> usize {
    core::ptr::addr_of!(_thread_stack_start) as usize
}

/// Paints the thread stack's unused part.
#[inline(never)]
pub fn paint() {
    let sp = cortex_m::register::psp::read() as usize;
    let mut p = floor();
    let end = sp - 4 * MARGIN_WORDS;
    while (p as usize) < end {
        // SAFETY: between the bottom of the stack region and below the
        // live stack.
        unsafe {
            p.write_volatile(PAINT);
            p = p.add(1);
        }
    }
}

/// Paints the handlers' stack's unused part (from the thread, on the
/// process stack: only what the boot left on the main stack stays).
#[inline(never)]
pub fn paint_handlers() {
    let msp = cortex_m::register::msp::read() as usize;
    let mut p = core::ptr::addr_of_mut!(_thread_stack_start);
    let end = msp - 4 * MARGIN_WORDS;
    while (p as usize) < end {
        // SAFETY: between the bottom of the handlers' stack region and
        // below the live main stack.
        unsafe {
            p.write_volatile(PAINT);
            p = p.add(1);
        }
    }
}

/// Bytes of the handlers' stack used at the deepest so far.
#[cfg(feature = "semihosting")]
pub fn handler_peak_bytes() -> usize {
    let mut p = top() as *const u32;
    let t = core::ptr::addr_of!(_stack_start) as usize;
    // SAFETY: reads stay within the handlers' stack region.
    unsafe {
        while (p as usize) < t && p.read_volatile() == PAINT {
            p = p.add(1);
        }
    }
    t - p as usize
}

/// Bytes of thread stack used at the deepest so far.
#[cfg(feature = "semihosting")]
pub fn peak_bytes() -> usize {
    let mut p = floor() as *const u32;
    let t = top();
    // SAFETY: reads stay within the thread's stack region.
    unsafe {
        while (p as usize) < t && p.read_volatile() == PAINT {
            p = p.add(1);
        }
    }
    t - p as usize
}

/// Bytes of the thread's stack region (the reserve `memory.x` states).
#[cfg(feature = "semihosting")]
pub fn capacity_bytes() -> usize {
    top() - floor() as usize
}
