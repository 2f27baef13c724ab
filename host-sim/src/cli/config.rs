//! `infeat-sim config`: the plant's default parameters as TOML.

use infeat_sim::world::plant::PlantConfig;

/// Prints the default plant file.
pub fn run() -> anyhow::Result<()> {
    print!("{}", PlantConfig::default().to_toml()?);
    Ok(())
}
