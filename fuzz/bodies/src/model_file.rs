//! The `model_file` target: the core's and the host's model-file readers
//! on arbitrary bytes, and the firmware's decoded file the node bodies
//! start from.

use std::sync::OnceLock;

use infeat::model_file::{file_len, ModelFile, ScalarKind};
use infeat::protocol::serial::crc32;
use infeat_sim::wire::hil::FIRMWARE_MODELS;

/// The firmware's model file, decoded.
pub(crate) fn firmware_models() -> &'static ModelFile<f32> {
    static FILE: OnceLock<ModelFile<f32>> = OnceLock::new();
    FILE.get_or_init(|| ModelFile::decode(FIRMWARE_MODELS).expect("the firmware's model file"))
}

/// `data` with its last four bytes replaced by the CRC of the others, so
/// that mutations reach the checks behind the CRC.
fn with_crc(data: &[u8]) -> Option<Vec<u8>> {
    let body = data.len().checked_sub(4)?;
    let mut v = data.to_vec();
    let crc = crc32(&v[..body]);
    v[body..].copy_from_slice(&crc.to_le_bytes());
    Some(v)
}

fn check_model_bytes(bytes: &[u8]) {
    // The core's reader in both precisions. An `f64` file read as `f32`
    // is rounded, so only an `f32` file reads the same in both.
    let f32_file = bytes.get(6) == Some(&(ScalarKind::F32 as u8));
    let decoded = ModelFile::<f32>::decode(bytes);
    if let (Ok(file), true) = (&decoded, f32_file) {
        let mut out = vec![0u8; file_len(ScalarKind::F64)];
        let n = file.encode(&mut out).expect("a decoded file encodes");
        assert_eq!(&out[..n], bytes, "a decoded file encodes to its own bytes");
        assert_eq!(
            ModelFile::<f32>::decode(&out[..n]).as_ref(),
            Ok(file),
            "and decodes equal"
        );
    }
    let wide = ModelFile::<f64>::decode(bytes);
    if f32_file {
        assert_eq!(wide.is_ok(), decoded.is_ok(), "f32 and f64 readers agree");
    }
    if let Ok(file) = &wide {
        let mut out = vec![0u8; file_len(ScalarKind::F64)];
        let n = file.encode(&mut out).expect("a decoded file encodes");
        assert_eq!(&out[..n], bytes, "an f64 read encodes to its own bytes");
    }

    // In place: on error the target is untouched.
    let original = firmware_models();
    let mut target = original.clone();
    match target.decode_into(bytes) {
        Ok(()) => assert_eq!(decoded.as_ref(), Ok(&target)),
        Err(e) => {
            assert_eq!(decoded.map(|_| ()), Err(e), "decode and decode_into agree");
            assert!(
                &target == original,
                "decode_into changed its target on {e:?}"
            );
        }
    }

    // The host's reader and writer.
    match infeat_sim::learning::model_file::ModelFile::from_bytes(bytes) {
        Ok(f) => {
            assert!(wide.is_ok(), "the host accepts what the core refuses");
            assert_eq!(f.to_bytes().expect("writes").as_slice(), bytes);
        }
        Err(_) => assert!(wide.is_err(), "the host refuses what the core accepts"),
    }
}

/// Model-file parsing, of the bytes as given and with their CRC fixed up.
///
/// Checks: `ModelFile::decode` (in `f32` and `f64`) either errors or gives
/// a file that encodes back to the very same bytes and decodes equal;
/// `decode_into` agrees with `decode` and leaves its target (the
/// firmware's file) untouched on error; the host's `from_bytes` and
/// `to_bytes` agree with the core.
pub fn model_file(data: &[u8]) {
    check_model_bytes(data);
    if let Some(fixed) = with_crc(data) {
        check_model_bytes(&fixed);
    }
}
