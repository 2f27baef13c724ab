//! Benchmarks behind `infeat-sim bench`: each writes its section of
//! `DIR/bench.json` and leaves the others in place.

use std::path::Path;

use anyhow::Context;

pub mod controller;
pub mod daqp;
pub mod qp;

/// Sets `key` of the JSON object in `DIR/bench.json` to `value`, keeping
/// the other sections; creates the directory and file as needed.
pub fn write_section(dir: &Path, key: &str, value: serde_json::Value) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let file = dir.join("bench.json");
    let mut root = match std::fs::read_to_string(&file) {
        Ok(text) => serde_json::from_str::<serde_json::Value>(&text)
            .with_context(|| format!("{} is not JSON", file.display()))?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => serde_json::json!({}),
        Err(e) => return Err(e).with_context(|| format!("reading {}", file.display())),
    };
    let obj = root
        .as_object_mut()
        .with_context(|| format!("{} is not a JSON object", file.display()))?;
    obj.insert(key.to_owned(), value);
    std::fs::write(&file, serde_json::to_string_pretty(&root)? + "\n")
        .with_context(|| format!("writing {}", file.display()))?;
    Ok(())
}
