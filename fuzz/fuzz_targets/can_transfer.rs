#![no_main]
//! `infeat_fuzz::can_transfer`: see its docs for the property checked.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| infeat_fuzz::can_transfer(data));
