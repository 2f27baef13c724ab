//! The fuzz targets' bodies in the test command (stable): every body over
//! its committed corpus (`fuzz/corpus/<target>/`), then a fixed-seed batch
//! of random byte strings and of mutations of the corpus. The coverage-
//! guided runs are `scripts/fuzz.sh` (cargo-fuzz, nightly); this keeps
//! what they found fixed and the bodies themselves working.
//!
//! The seed follows the suite's policy ([`infeat_tests::proptest_config`]):
//! fixed in the gate, `INFEAT_PROPTEST_SEED=random` (or `=N`) to hunt, and
//! `INFEAT_PROPTEST_CASES=xK` for K times the random batch.
//!
//! A missing or empty corpus directory fails the test: the smoke is never
//! skipped silently.

use std::path::{Path, PathBuf};
use std::time::Instant;

use infeat_fuzz::TARGETS;
use infeat_tests::Rng;

fn corpus_dir(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../fuzz/corpus")
        .join(target)
}

/// The committed corpus of `target`, sorted by name.
fn corpus(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = corpus_dir(target);
    let mut files: Vec<(PathBuf, Vec<u8>)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("fuzz corpus {}: {e}", dir.display()))
        .map(|e| {
            let path = e.expect("a directory entry").path();
            let bytes = std::fs::read(&path).expect("a corpus file reads");
            (path, bytes)
        })
        .collect();
    files.sort();
    assert!(!files.is_empty(), "fuzz corpus {} is empty", dir.display());
    files
}

/// The batch's seed and size: the gate's unless the environment asks for
/// a hunt (see the module docs).
fn batch() -> (u64, u32) {
    let config = infeat_tests::proptest_config(1);
    let seed = match config.rng_seed {
        proptest::test_runner::RngSeed::Fixed(s) => s,
        _ => infeat_tests::GATE_SEED,
    };
    (seed, config.cases)
}

/// Random bytes: lengths skewed short, and bytes skewed to the values
/// that matter to the parsers (delimiters, `\r`, hex digits, `t`).
fn random_bytes(rng: &mut Rng, max: usize) -> Vec<u8> {
    let len = (rng.uniform() * rng.uniform() * max as f64) as usize;
    (0..len)
        .map(|_| match rng.next_u64() % 8 {
            0 => 0,
            1 => b'\r',
            2 => b"0123456789ABCDEFt"[(rng.next_u64() % 17) as usize],
            _ => rng.next_u64() as u8,
        })
        .collect()
}

/// A mutation of `base`: a few bytes flipped, inserted, removed or
/// repeated, or a splice with `other`.
fn mutate(rng: &mut Rng, base: &[u8], other: &[u8]) -> Vec<u8> {
    let mut v = base.to_vec();
    let edits = 1 + rng.next_u64() % 4;
    for _ in 0..edits {
        let at = if v.is_empty() {
            0
        } else {
            (rng.next_u64() as usize) % v.len()
        };
        match rng.next_u64() % 6 {
            0 if !v.is_empty() => v[at] ^= 1 << (rng.next_u64() % 8),
            1 if !v.is_empty() => v[at] = rng.next_u64() as u8,
            2 => v.insert(at.min(v.len()), rng.next_u64() as u8),
            3 if !v.is_empty() => {
                v.remove(at);
            }
            4 if !v.is_empty() => {
                let end = (at + 1 + (rng.next_u64() as usize) % 16).min(v.len());
                let piece = v[at..end].to_vec();
                v.splice(at..at, piece);
            }
            _ => {
                let cut = (rng.next_u64() as usize) % (other.len() + 1);
                v.truncate(at);
                v.extend_from_slice(&other[cut..]);
            }
        }
    }
    v
}

/// Random inputs per target and their longest length: the expensive
/// bodies (the node's, steps of the paper's SMPC) get fewer and shorter.
fn budget(target: &str) -> (u32, usize) {
    match target {
        "node_messages" => (300, 2000),
        "node_bytes" => (600, 2000),
        "node_config" => (600, 80),
        "model_file" => (2000, 64),
        "toml_config" | "csv_import" => (3000, 400),
        "upload" => (3000, 600),
        _ => (20_000, 600),
    }
}

#[test]
fn every_target_has_a_body_and_a_corpus() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz/fuzz_targets");
    for (name, _) in TARGETS {
        assert!(
            dir.join(format!("{name}.rs")).is_file(),
            "no fuzz target for {name}"
        );
        assert!(!corpus(name).is_empty());
    }
    let targets = std::fs::read_dir(&dir).expect("fuzz/fuzz_targets").count();
    assert_eq!(targets, TARGETS.len(), "a fuzz target without a body");
}

fn run_target(name: &str, body: fn(&[u8])) {
    let t0 = Instant::now();
    let files = corpus(name);
    for (path, bytes) in &files {
        let ran = std::panic::catch_unwind(|| body(bytes));
        assert!(ran.is_ok(), "{name} failed on {}", path.display());
    }
    let (seed, mult) = batch();
    let (count, max) = budget(name);
    let mut rng = Rng::new(
        seed ^ name
            .bytes()
            .fold(0u64, |h, b| h.rotate_left(5) ^ u64::from(b)),
    );
    for i in 0..count * mult {
        let input = if i % 2 == 0 {
            random_bytes(&mut rng, max)
        } else {
            let a = &files[(rng.next_u64() as usize) % files.len()].1;
            let b = &files[(rng.next_u64() as usize) % files.len()].1;
            mutate(&mut rng, a, b)
        };
        let ran = std::panic::catch_unwind(|| body(&input));
        assert!(
            ran.is_ok(),
            "{name} failed on random input {i} of seed {seed}: {input:02x?}"
        );
    }
    eprintln!(
        "{name}: {} corpus files and {} random inputs in {:.2} s",
        files.len(),
        count * mult,
        t0.elapsed().as_secs_f64()
    );
}

macro_rules! smoke {
    ($($name:ident),* $(,)?) => {$(
        #[test]
        fn $name() {
            run_target(stringify!($name), infeat_fuzz::$name);
        }
    )*};
}

smoke!(
    serial_frame,
    slcan,
    can_transfer,
    model_file,
    upload,
    node_config,
    toml_config,
    csv_import,
    node_bytes,
    node_messages,
);

/// The node's seeds drive the controller: the node bodies check its
/// commands, so their inputs must make some.
#[test]
fn node_seeds_step_the_controller() {
    let stream = corpus("node_bytes")
        .into_iter()
        .find(|(p, _)| p.ends_with("seed-messages"))
        .expect("the node_bytes seed of host messages");
    let s = infeat_fuzz::node_bytes_stats(&stream.1);
    assert!(s.steps >= 3 && s.nacks == 0, "{s:?}");
    let mut most = 0;
    for (_, bytes) in corpus("node_messages") {
        most = most.max(infeat_fuzz::node_messages_stats(&bytes).steps);
    }
    assert!(most >= 3, "no node_messages input steps the controller");
}

/// Scenario values TOML spells but no run can use are refused when the
/// file is read, not when a run trips over them (the `toml_config`
/// property; each is also in the corpus as `regress-scenario-*`).
#[test]
fn scenarios_refuse_values_no_run_can_use() {
    let base = Path::new(".");
    let head = "variant = \"BLR\"\nseeds = [1]\n";
    for (text, needle) in [
        (
            format!("{head}[course]\npreset = \"test\"\n[[terrain_changes]]\nat_m = nan\nterrain = \"snow\"\n"),
            "at_m",
        ),
        (
            format!("{head}[course]\npreset = \"test\"\n[[terrain_changes]]\nat_m = -inf\nterrain = \"snow\"\n"),
            "at_m",
        ),
        (
            format!("{head}[course]\nwaypoints = [[0.0, 0.0], [inf, 1.0]]\n"),
            "waypoints[1]",
        ),
        (
            format!("{head}max_steps = 0\n[course]\npreset = \"test\"\n"),
            "max_steps",
        ),
    ] {
        let e = infeat_sim::running::scenario::Scenario::from_toml_str(&text, base)
            .expect_err(&text);
        assert!(format!("{e:#}").contains(needle), "{text}: {e:#}");
        infeat_fuzz::toml_config(text.as_bytes());
    }
}
