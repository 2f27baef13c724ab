#![no_main]
//! `infeat_fuzz::model_file`: see its docs for the property checked.

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| infeat_fuzz::model_file(data));
