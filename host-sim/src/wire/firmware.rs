//! The firmware's side of a HIL run: building `firmware-example/`, reading
//! the figures its semihosting lines report (`key=value` fields), and its
//! ELF's flash and RAM sizes.

use std::path::{Path as FsPath, PathBuf};
use std::process::Command;

use anyhow::{bail, Context};
use infeat::controller::StepMode;
use serde::Serialize;

use crate::running::closed_loop::StepRecord;
use crate::world::stats::nearest_rank;

/// The firmware's figures.
#[derive(Debug, Clone, Serialize)]
pub struct FirmwareFigures {
    /// Instructions per control step (from the node's step time at one
    /// instruction per nanosecond, checked against the calibration loop).
    pub instructions_per_step_p50: f64,
    /// 99th percentile of the same.
    pub instructions_per_step_p99: f64,
    /// Largest.
    pub instructions_per_step_max: f64,
    /// Stack high-water mark, boot or control loop.
    pub stack_peak_bytes: u64,
    /// Code and read-only data (`.vector_table`, `.text`, `.rodata`, `.data`'s image).
    pub flash_bytes: u64,
    /// Statics (`.data`, `.bss`, `.uninit`).
    pub ram_bytes: u64,
    /// The stack peak when the node was configured at boot, before the
    /// first control step.
    pub stack_peak_boot_bytes: u64,
    /// The stack peak of the control loop (uploads, steps, decoding) after
    /// the boot.
    pub stack_peak_run_bytes: u64,
    /// Instructions per nanosecond of virtual time the calibration loop
    /// measured (1 under `-icount shift=0`).
    pub calibration_instructions_per_ns: f64,
    /// The longest time the firmware's loop was awake between two commands
    /// (decoding all that arrived, garbage included, and the step), µs: a
    /// sample's load, which must stay below the 100 ms sample.
    pub sample_busy_max_us: u64,
}

impl FirmwareFigures {
    /// The figures from the calibration's `per_ns` (see
    /// [`instructions_per_ns`]), the firmware's boot and report lines, its
    /// ELF, and the steps of the run as the node timed them.
    pub(super) fn new(
        per_ns: f64,
        boot: &str,
        report: &str,
        elf: &FsPath,
        records: &[StepRecord],
    ) -> anyhow::Result<Self> {
        let (flash, ram) = elf_sizes(elf)?;
        let boot_stack = field(boot, "stack_peak_bytes")?;
        let run_stack = field(report, "stack_peak_bytes")?;
        let mut instr: Vec<f64> = records
            .iter()
            .filter(|r| r.report.mode == StepMode::Optimal)
            .map(|r| r.step_us * 1000.0 * per_ns)
            .collect();
        Ok(FirmwareFigures {
            instructions_per_step_p50: nearest_rank(&mut instr, 0.50),
            instructions_per_step_p99: nearest_rank(&mut instr, 0.99),
            instructions_per_step_max: nearest_rank(&mut instr, 1.0),
            stack_peak_bytes: boot_stack.max(run_stack),
            stack_peak_boot_bytes: boot_stack,
            stack_peak_run_bytes: run_stack,
            flash_bytes: flash,
            ram_bytes: ram,
            calibration_instructions_per_ns: per_ns,
            sample_busy_max_us: field(report, "sample_busy_max_us")?,
        })
    }
}

/// Instructions per nanosecond of virtual time, from the firmware's
/// calibration line.
pub(super) fn instructions_per_ns(calibration: &str) -> anyhow::Result<f64> {
    let instructions = field(calibration, "instructions")? as f64;
    let ns = field(calibration, "ticks")? as f64 * 1e9 / field(calibration, "cpu_hz")? as f64;
    Ok(instructions / ns)
}

/// Builds the firmware (a no-op when it is fresh) and returns its ELF.
pub(super) fn build_firmware(dir: &FsPath) -> anyhow::Result<PathBuf> {
    eprintln!("hil: building the firmware in {}", dir.display());
    let status = Command::new("cargo")
        .args(["build", "--release", "--quiet"])
        .current_dir(dir)
        // The host workspace's settings must not leak into the firmware's.
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_TARGET_DIR")
        .status()
        .context("running cargo for the firmware")?;
    if !status.success() {
        bail!("the firmware did not build ({status})");
    }
    let elf = dir.join("target/thumbv7em-none-eabihf/release/infeat-firmware");
    if !elf.exists() {
        bail!("the firmware build left no {}", elf.display());
    }
    Ok(elf)
}

/// The number after `key=` in a semihosting line.
fn field(line: &str, key: &str) -> anyhow::Result<u64> {
    line.split_whitespace()
        .find_map(|kv| kv.strip_prefix(key).and_then(|v| v.strip_prefix('=')))
        .with_context(|| format!("no {key} in {line:?}"))?
        .parse()
        .with_context(|| format!("{key} in {line:?}"))
}

/// Flash and RAM bytes of the firmware's ELF, by section.
fn elf_sizes(elf: &FsPath) -> anyhow::Result<(u64, u64)> {
    use object::{Object, ObjectSection};
    let data = std::fs::read(elf).with_context(|| format!("reading {}", elf.display()))?;
    let file = object::File::parse(&*data).context("parsing the firmware ELF")?;
    let size = |name: &str| file.section_by_name(name).map_or(0, |s| s.size());
    let data_len = size(".data");
    let flash = size(".vector_table") + size(".text") + size(".rodata") + data_len;
    let ram = data_len + size(".bss") + size(".uninit");
    Ok((flash, ram))
}
