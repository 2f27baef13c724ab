#![no_main]
//! `infeat_fuzz::toml_config`: see its docs for the property checked.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| infeat_fuzz::toml_config(data));
