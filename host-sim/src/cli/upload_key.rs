//! The upload key files `hil` and `node` take.

use anyhow::Context;

/// Reads an upload key file (64 hexadecimal digits).
pub fn read_upload_key(path: &std::path::Path) -> anyhow::Result<[u8; 32]> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the upload key {}", path.display()))?;
    infeat_sim::wire::link::parse_upload_key(&text)
        .with_context(|| format!("the upload key {}", path.display()))
}
