#![no_main]
//! `infeat_fuzz::upload`: see its docs for the property checked.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| infeat_fuzz::upload(data));
