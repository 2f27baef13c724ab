//! Tools for the fuzz targets, kept out of the test suite (they are not
//! tests):
//!
//! ```text
//! cargo run -p infeat-tests --example fuzz_tool -- reproduce TARGET FILE   # one input, on stable
//! cargo run -p infeat-tests --example fuzz_tool -- write-seeds             # fuzz/corpus/*/seed-*
//! ```
//!
//! `reproduce` runs the body of `TARGET` on `FILE` (a crash artifact of
//! `cargo fuzz`, say): it panics as the fuzzer's run did, with a backtrace
//! under `RUST_BACKTRACE=1`.

use std::path::Path;
use std::process::ExitCode;

use infeat_fuzz::TARGETS;
use infeat_tests::{Rng, GATE_SEED};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>()
        .as_slice()
    {
        ["reproduce", target, file] => {
            let Some((_, body)) = TARGETS.iter().find(|(t, _)| t == target) else {
                let names: Vec<&str> = TARGETS.iter().map(|(t, _)| *t).collect();
                eprintln!("fuzz_tool: no target {target:?}; the targets: {names:?}");
                return ExitCode::FAILURE;
            };
            match std::fs::read(file) {
                Ok(bytes) => {
                    body(&bytes);
                    eprintln!("fuzz_tool: {target} passed on {file}");
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("fuzz_tool: reading {file}: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        ["write-seeds"] => {
            let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/corpus");
            let mut rng = Rng::new(GATE_SEED);
            for (target, name, bytes) in infeat_fuzz::seeds(|| rng.next_u64()) {
                let dir = root.join(target);
                let path = dir.join(format!("seed-{name}"));
                if let Err(e) =
                    std::fs::create_dir_all(&dir).and_then(|()| std::fs::write(&path, bytes))
                {
                    eprintln!("fuzz_tool: writing {}: {e}", path.display());
                    return ExitCode::FAILURE;
                }
            }
            ExitCode::SUCCESS
        }
        _ => {
            eprintln!("usage: fuzz_tool reproduce TARGET FILE | fuzz_tool write-seeds");
            ExitCode::FAILURE
        }
    }
}
