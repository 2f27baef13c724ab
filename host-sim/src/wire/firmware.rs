//! The firmware's side of a HIL run: building `firmware-example/` (its
//! QEMU test build), reading the figures its semihosting lines report
//! (`key=value` fields), its ELF's flash, RAM and stack sizes, and the
//! budgets of the chip they are held to.

use std::path::{Path as FsPath, PathBuf};
use std::process::Command;

use anyhow::{bail, Context};
use infeat::controller::StepMode;
use serde::Serialize;

use crate::running::closed_loop::StepRecord;
use crate::world::stats::nearest_rank;

/// The board, as `summary.json` names it.
pub const BOARD: &str = "netduinoplus2 (STM32F405RG)";
/// The chip's SRAM, which the statics and the reserved stack share.
pub const RAM_LIMIT_BYTES: u64 = 128 * 1024;
/// The flash budget (of the chip's 1 MiB).
pub const FLASH_LIMIT_BYTES: u64 = 256 * 1024;
/// Instructions per step, 99th percentile.
pub const P99_LIMIT: f64 = 5e6;
/// Instructions per step, largest.
pub const MAX_LIMIT: f64 = 8e6;
/// The chip's clock.
pub const CPU_HZ: f64 = 168e6;
/// Cycles per instruction assumed for the Cortex-M4F (flash wait states,
/// multi-cycle loads and divisions).
pub const CYCLES_PER_INSTRUCTION: f64 = 1.25;
/// The control period.
pub const PERIOD_S: f64 = 0.1;

/// The instructions a step may take to end within its period on the chip:
/// 100 ms × 168 MHz / 1.25 = 13.44 M.
pub fn deadline_instructions() -> f64 {
    PERIOD_S * CPU_HZ / CYCLES_PER_INSTRUCTION
}

/// One figure against its limit.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Limited {
    /// The figure.
    pub value: f64,
    /// Its limit (inclusive).
    pub limit: f64,
    /// `value <= limit`.
    pub met: bool,
}

impl Limited {
    fn new(value: f64, limit: f64) -> Self {
        Limited {
            value,
            limit,
            met: value <= limit,
        }
    }
}

/// The chip's budgets.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Budget {
    /// Statics and the stack the linker reserves, bytes, against the
    /// 128 KiB of SRAM.
    pub statics_plus_stack_bytes: Limited,
    /// The thread stack's measured peak against its reserve.
    pub stack_peak_bytes: Limited,
    /// Flash, bytes.
    pub flash_bytes: Limited,
    /// Instructions per step, 99th percentile.
    pub instructions_per_step_p99: Limited,
    /// Instructions per step, largest.
    pub instructions_per_step_max: Limited,
    /// Steps over the deadline (none allowed).
    pub deadline_misses: Limited,
}

impl Budget {
    /// Every figure within its limit.
    pub fn met(&self) -> bool {
        [
            self.statics_plus_stack_bytes,
            self.stack_peak_bytes,
            self.flash_bytes,
            self.instructions_per_step_p99,
            self.instructions_per_step_max,
            self.deadline_misses,
        ]
        .iter()
        .all(|l| l.met)
    }
}

/// The firmware's figures.
#[derive(Debug, Clone, Serialize)]
pub struct FirmwareFigures {
    /// The board the firmware ran on.
    pub board: String,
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
    /// The stack the linker reserves below the statics (`.stack`: the
    /// thread's and the exception handlers').
    pub stack_reserved_bytes: u64,
    /// The thread's part of it, which the stack peaks are measured in.
    pub stack_capacity_bytes: u64,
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
    /// Steps whose instructions at 1.25 cycles each would take longer than
    /// the 100 ms period at 168 MHz (13.44 M instructions).
    pub deadline_misses: usize,
    /// Each figure against its limit on the chip.
    pub budget: Budget,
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
        let (flash, ram, stack_reserved) = elf_sizes(elf)?;
        let boot_stack = field(boot, "stack_peak_bytes")?;
        let run_stack = field(report, "stack_peak_bytes")?;
        let capacity = field(boot, "stack_capacity_bytes")?;
        let instructions = |r: &StepRecord| step_instructions(per_ns, r);
        let deadline_misses = records
            .iter()
            .filter(|r| instructions(r) > deadline_instructions())
            .count();
        let mut instr: Vec<f64> = records
            .iter()
            .filter(|r| r.report.mode == StepMode::Optimal)
            .map(instructions)
            .collect();
        let p99 = nearest_rank(&mut instr, 0.99);
        let max = nearest_rank(&mut instr, 1.0);
        let stack_peak = boot_stack.max(run_stack);
        let budget = Budget {
            statics_plus_stack_bytes: Limited::new(
                (ram + stack_reserved) as f64,
                RAM_LIMIT_BYTES as f64,
            ),
            stack_peak_bytes: Limited::new(stack_peak as f64, capacity as f64),
            flash_bytes: Limited::new(flash as f64, FLASH_LIMIT_BYTES as f64),
            instructions_per_step_p99: Limited::new(p99, P99_LIMIT),
            instructions_per_step_max: Limited::new(max, MAX_LIMIT),
            deadline_misses: Limited::new(deadline_misses as f64, 0.0),
        };
        Ok(FirmwareFigures {
            board: BOARD.into(),
            instructions_per_step_p50: nearest_rank(&mut instr, 0.50),
            instructions_per_step_p99: p99,
            instructions_per_step_max: max,
            stack_peak_bytes: stack_peak,
            stack_peak_boot_bytes: boot_stack,
            stack_peak_run_bytes: run_stack,
            flash_bytes: flash,
            ram_bytes: ram,
            stack_reserved_bytes: stack_reserved,
            stack_capacity_bytes: capacity,
            calibration_instructions_per_ns: per_ns,
            sample_busy_max_us: field(report, "sample_busy_max_us")?,
            deadline_misses,
            budget,
        })
    }
}

/// A step's instructions on the firmware: its time as the node measured
/// it (`step_us` of its telemetry) at the calibration's `per_ns`; NaN for
/// a step without telemetry.
pub fn step_instructions(per_ns: f64, r: &StepRecord) -> f64 {
    r.step_us * 1000.0 * per_ns
}

/// Instructions per step over the steps of a run the node timed, whatever
/// their mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepFigures {
    /// Steps with telemetry.
    pub steps_timed: usize,
    /// Median instructions per step.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Largest.
    pub max: f64,
    /// Steps over the deadline ([`deadline_instructions`]).
    pub deadline_misses: usize,
}

impl StepFigures {
    /// The figures of `records` at the calibration's `per_ns`; `None`
    /// when no step was timed.
    pub fn of(per_ns: f64, records: &[StepRecord]) -> Option<Self> {
        let mut instr: Vec<f64> = records
            .iter()
            .map(|r| step_instructions(per_ns, r))
            .filter(|i| i.is_finite())
            .collect();
        if instr.is_empty() {
            return None;
        }
        Some(StepFigures {
            steps_timed: instr.len(),
            deadline_misses: instr
                .iter()
                .filter(|&&i| i > deadline_instructions())
                .count(),
            p50: nearest_rank(&mut instr, 0.50),
            p99: nearest_rank(&mut instr, 0.99),
            max: nearest_rank(&mut instr, 1.0),
        })
    }
}

/// `steps.csv` at `path`: each step's instructions on the firmware with
/// its QP iterations and mode, the data behind the percentiles (which
/// steps are slow, and why).
pub fn write_steps_csv(path: &FsPath, per_ns: f64, records: &[StepRecord]) -> anyhow::Result<()> {
    use std::fmt::Write as _;
    let mut csv = String::from("step,t_s,instructions,qp_iterations,mode\n");
    for (i, r) in records.iter().enumerate() {
        let iterations = r.report.smpc.map_or(0, |s| s.qp_iterations);
        let mode = match r.report.mode {
            StepMode::Optimal => "optimal",
            StepMode::Fallback(_) => "fallback",
            StepMode::Stopping => "stopping",
            StepMode::Finished => "finished",
        };
        let _ = writeln!(
            csv,
            "{i},{:.1},{:.0},{iterations},{mode}",
            r.t,
            step_instructions(per_ns, r)
        );
    }
    std::fs::write(path, csv).with_context(|| format!("writing {}", path.display()))
}

/// Instructions per nanosecond of virtual time, from the firmware's
/// calibration line.
pub(super) fn instructions_per_ns(calibration: &str) -> anyhow::Result<f64> {
    let instructions = field(calibration, "instructions")? as f64;
    let ns = field(calibration, "ticks")? as f64 * 1e9 / field(calibration, "cpu_hz")? as f64;
    Ok(instructions / ns)
}

/// Builds the firmware (a no-op when it is fresh) and returns its ELF.
pub fn build_firmware(dir: &FsPath) -> anyhow::Result<PathBuf> {
    eprintln!("hil: building the firmware in {}", dir.display());
    let status = Command::new("cargo")
        // The QEMU test build: semihosting for the figures, and the
        // fault-injection port.
        .args(["build", "--release", "--quiet", "--features", "qemu"])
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

/// Flash, RAM (statics) and reserved stack bytes of the firmware's ELF,
/// by section.
fn elf_sizes(elf: &FsPath) -> anyhow::Result<(u64, u64, u64)> {
    use object::{Object, ObjectSection};
    let data = std::fs::read(elf).with_context(|| format!("reading {}", elf.display()))?;
    let file = object::File::parse(&*data).context("parsing the firmware ELF")?;
    let size = |name: &str| file.section_by_name(name).map_or(0, |s| s.size());
    let data_len = size(".data");
    let flash = size(".vector_table") + size(".text") + size(".rodata") + data_len;
    let ram = data_len + size(".bss") + size(".uninit");
    Ok((flash, ram, size(".stack")))
}
