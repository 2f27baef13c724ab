//! The wire and the hardware in the loop: the serial and CAN protocols,
//! the node against `docs/PROTOCOL.md`'s own tables (conformance), its
//! description, its rules, starts and restarts, authenticated uploads,
//! the node end to end over bytes, the fault bench, the firmware in QEMU,
//! serial devices (over ptys) and the fuzz targets' bodies on their corpus.
//!
//! One test binary of three: `properties` checks the core's math alone,
//! `end_to_end` drives the host simulator's pipelines. A file is a module,
//! named for what it tests.

mod auth;
mod bench;
mod can;
mod conformance;
mod describe;
mod doc_tables;
mod faults;
mod fuzz_smoke;
mod hil;
mod node;
mod protocol;
mod restart;
mod rules;
mod serial;
