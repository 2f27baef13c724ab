//! The link-time proof that no panic is reachable (`--features
//! panic-never`): the panic handler calls a function that is defined
//! nowhere, so the link fails with an undefined symbol
//! `infeat_panic_is_reachable` as soon as any panic path survives the
//! optimiser (fat LTO removes every function that nothing reaches, the
//! handler included, before the linker resolves symbols).
//!
//! Shared by the firmware and the check binaries (`src/bin/`) through
//! `#[path]`, so that each of them states its scope in its own `main`.

extern "C" {
    /// Defined nowhere: a reference to it is a reachable panic.
    fn infeat_panic_is_reachable() -> !;
}

#[panic_handler]
fn panic(_info: &core::panic::PanicInfo<'_>) -> ! {
    // SAFETY: never runs; if it could, the link has already failed.
    unsafe { infeat_panic_is_reachable() }
}
