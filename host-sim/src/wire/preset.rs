//! The node the firmware runs, built on the host: the same preset
//! configuration and the same baked-in model file, in `f32` with two
//! candidates. The HIL reference, the node server and the fault runs all
//! drive this node, so their results compare with the firmware's.

use anyhow::Context;
use infeat::model_file::ModelFile;
use infeat::node::{model_file_crc, preset, NodeSettings, PaperNode};
use infeat::path::Path;

/// The node the host runs: the firmware's, in f32 with two candidates, one
/// of them learned.
pub type HostNode = PaperNode<f32, 2, 1>;

/// The model file the firmware bakes in.
pub static FIRMWARE_MODELS: &[u8] = infeat::preset::MODEL_FILE;

/// The node the firmware runs, built on the host from the model file
/// `models` (the firmware's own: [`FIRMWARE_MODELS`]).
pub fn preset_node(models: &[u8]) -> anyhow::Result<Box<HostNode>> {
    preset_node_weighted(models, None)
}

/// [`preset_node`] with the SMPC's cost weights `weights` instead of the
/// preset's.
pub fn preset_node_weighted(
    models: &[u8],
    weights: Option<infeat::smpc::CostWeights<f32>>,
) -> anyhow::Result<Box<HostNode>> {
    let path = Path::new(&[[0.0f32, 0.0], [100.0, 0.0]]).map_err(|e| anyhow::anyhow!("{e}"))?;
    let file = ModelFile::<f32>::decode(models).map_err(|e| anyhow::anyhow!("model file: {e}"))?;
    let candidates = file
        .candidates::<2>()
        .context("two candidates")?
        .map_err(|e| anyhow::anyhow!("model file: {e}"))?;
    let mut config = preset::config_for(&file);
    if let Some(w) = weights {
        config.smpc.weights = w;
    }
    let ctrl = infeat::controller::PaperController::<f32, 2, 1>::new(config, candidates, path)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut node = Box::new(HostNode::new(ctrl, NodeSettings::default()));
    node.set_model_crc(model_file_crc(models));
    Ok(node)
}
