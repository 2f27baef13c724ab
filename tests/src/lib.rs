//! Shared helpers for the infeat test suite: the fixtures several tests
//! build on, the property tests' configuration and a deterministic random
//! source. The tests live in `tests/`, three binaries of one module per
//! file: `properties` (the core's math), `end_to_end` (the host
//! simulator's pipelines) and `wire` (protocol, node, hardware in the
//! loop, fuzz smoke).
#![deny(missing_docs)]

pub mod fixtures;

/// Whether a test that needs an outside tool runs: `missing` is `None` when
/// the tool is there, else why it is not. With `CI=true` a missing tool
/// fails the test; elsewhere the test is skipped with the reason printed.
pub fn tool_present(missing: Option<String>) -> bool {
    match missing {
        None => true,
        Some(why) if std::env::var("CI").is_ok_and(|v| v == "true") => {
            panic!("{why} (required in CI)")
        }
        Some(why) => {
            eprintln!("skipped: {why}");
            false
        }
    }
}

use proptest::test_runner::{Config as ProptestConfig, RngSeed};

/// The seed every property test starts from in the gate, so that the test
/// command draws the same cases on every machine and every run.
pub const GATE_SEED: u64 = 0x1F3A_7C0D_E5B2_9641;

/// The configuration of every property test: `cases` cases (the gate's
/// size, chosen for speed) drawn from [`GATE_SEED`].
///
/// Two environment variables turn the gate into a bug hunt:
///
/// * `INFEAT_PROPTEST_SEED=random` draws a fresh seed per test, and
///   `INFEAT_PROPTEST_SEED=N` (a `u64`) starts from `N`;
/// * `INFEAT_PROPTEST_CASES=N` runs `N` cases per test instead, and
///   `INFEAT_PROPTEST_CASES=xK` runs `K` times the gate's number.
///
/// The seed in use is printed to stderr, which the test harness shows for a
/// failing test only, next to proptest's minimal failing input: rerun with
/// `INFEAT_PROPTEST_SEED=<that seed>` to reproduce the failure.
///
/// # Panics
///
/// On an environment value that does not parse, so that a typo never
/// silently runs the gate instead of the hunt.
pub fn proptest_config(cases: u32) -> ProptestConfig {
    let seed = match std::env::var("INFEAT_PROPTEST_SEED") {
        Err(_) => GATE_SEED,
        Ok(v) if v.eq_ignore_ascii_case("random") => random_seed(),
        Ok(v) => v
            .trim()
            .parse()
            .unwrap_or_else(|_| panic!("INFEAT_PROPTEST_SEED={v:?}: expected `random` or a u64")),
    };
    let cases = match std::env::var("INFEAT_PROPTEST_CASES") {
        Err(_) => cases,
        Ok(v) => parse_cases(&v, cases).unwrap_or_else(|| {
            panic!("INFEAT_PROPTEST_CASES={v:?}: expected a count N or a multiplier xK")
        }),
    };
    eprintln!(
        "proptest: {cases} cases from seed {seed} (reproduce with INFEAT_PROPTEST_SEED={seed})"
    );
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        ..ProptestConfig::default()
    }
}

fn parse_cases(v: &str, gate: u32) -> Option<u32> {
    let v = v.trim();
    match v.strip_prefix(['x', 'X']) {
        Some(k) => k.parse::<u32>().ok()?.checked_mul(gate),
        None => v.parse().ok(),
    }
    .filter(|&n| n > 0)
}

/// A seed that differs between runs and between the tests of one run.
fn random_seed() -> u64 {
    use std::hash::{BuildHasher, RandomState};
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    RandomState::new().hash_one(nanos)
}

/// A small deterministic random source for Monte Carlo checks: SplitMix64
/// with Box–Muller normals. Reproducible across platforms and runs, so a
/// statistical test's outcome never depends on the machine.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
    spare: Option<f64>,
}

impl Rng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed,
            spare: None,
        }
    }

    /// Next raw 64 bits.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `[-1, 1)`.
    pub fn symmetric(&mut self) -> f64 {
        self.uniform() * 2.0 - 1.0
    }

    /// Uniform in `[lo, hi)`.
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        let r = (-2.0 * u1.ln()).sqrt();
        let (s, c) = (2.0 * std::f64::consts::PI * u2).sin_cos();
        self.spare = Some(r * s);
        r * c
    }
}

/// Why the MCAP checks cannot run (`None` when they can): `python3` with
/// the `mcap`, `mcap-ros2-support` and `rosbags` packages, which the test
/// command installs. Pass it to [`tool_present`].
pub fn mcap_tools_missing() -> Option<String> {
    let probe = std::process::Command::new("python3")
        .args(["-c", "import mcap, mcap_ros2, rosbags"])
        .output();
    match probe {
        Ok(o) if o.status.success() => None,
        Ok(_) => Some(
            "the Python packages mcap, mcap-ros2-support and rosbags are not installed \
             (pip install mcap mcap-ros2-support rosbags)"
                .into(),
        ),
        Err(_) => {
            Some("python3 not found (the MCAP checks run mcap-ros2-support and rosbags)".into())
        }
    }
}

/// Runs `scripts/check_mcap.py` with `args` (see its help), printing what
/// it printed; panics, with its output, when it fails.
pub fn check_mcap<S: AsRef<std::ffi::OsStr>>(args: &[S]) {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/check_mcap.py");
    let out = std::process::Command::new("python3")
        .arg(&script)
        .args(args)
        .output()
        .expect("running scripts/check_mcap.py");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    eprint!("{text}");
    assert!(
        out.status.success(),
        "scripts/check_mcap.py failed:\n{text}"
    );
}

#[cfg(test)]
mod tests {
    use super::{parse_cases, Rng};

    #[test]
    fn case_counts_parse_as_numbers_or_multipliers() {
        assert_eq!(parse_cases("1000", 48), Some(1000));
        assert_eq!(parse_cases("x10", 48), Some(480));
        assert_eq!(parse_cases(" X2 ", 48), Some(96));
        assert_eq!(parse_cases("0", 48), None);
        assert_eq!(parse_cases("ten", 48), None);
        assert_eq!(parse_cases("x", 48), None);
    }

    #[test]
    fn normals_have_unit_variance() {
        let mut r = Rng::new(7);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let x = r.normal();
            s += x;
            s2 += x * x;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.01, "var {var}");
    }
}
