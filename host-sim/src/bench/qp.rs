//! (being written)
use std::path::Path;
/// Runs the QP benchmark.
pub fn run(_out: &Path) -> anyhow::Result<()> {
    anyhow::bail!("the QP benchmark is being written")
}
