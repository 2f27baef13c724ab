#![no_main]
//! `infeat_fuzz::serial_frame`: see its docs for the property checked.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| infeat_fuzz::serial_frame(data));
