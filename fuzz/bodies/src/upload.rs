//! The `upload` target: the upload reassembly against a reference model,
//! on begins, chunks and commits built from the bytes.

use arbitrary::{Arbitrary, Unstructured};
use infeat::protocol::message::{NackCode, UploadBegin, UploadChunk, UploadKind};
use infeat::protocol::serial::crc32;
use infeat::protocol::upload::Upload;
use infeat::protocol::MAX_CHUNK;

/// Room of the fuzzed upload.
const UPLOAD_ROOM: usize = 600;

#[derive(Debug, Arbitrary)]
enum UploadOp {
    /// Begins an upload of `length` bytes: its content made from `fill`,
    /// its CRC right or not.
    Begin {
        model: bool,
        length: u16,
        fill: u8,
        right_crc: bool,
        crc: u32,
    },
    /// The next `n` bytes of the content.
    Next { n: u8 },
    /// Bytes at an offset.
    At { offset: u16, data: Vec<u8> },
    /// The last chunk again.
    Repeat,
    /// Commits.
    Commit { model: bool },
}

fn kind_of(model: bool) -> UploadKind {
    if model {
        UploadKind::Model
    } else {
        UploadKind::Path
    }
}

/// The upload reassembly against a reference model of its documented
/// behaviour, on a sequence of begins, chunks and commits.
///
/// Checks: every call's result is the reference's; a commit hands out data
/// only when it is exactly as long as the begin announced and its CRC is
/// the begin's, and then it is the bytes of the accepted chunks.
pub fn upload(data: &[u8]) {
    let mut u = Unstructured::new(data);
    let mut up = Upload::<UPLOAD_ROOM>::new();
    // Reference: the begin in progress and the bytes accepted.
    let mut model: Option<(UploadBegin, Vec<u8>)> = None;
    let mut content: Vec<u8> = Vec::new();
    let mut last_chunk: Option<(u32, Vec<u8>)> = None;
    for _ in 0..64 {
        if u.is_empty() {
            break;
        }
        let Ok(op) = UploadOp::arbitrary(&mut u) else {
            break;
        };
        match op {
            UploadOp::Begin {
                model: m,
                length,
                fill,
                right_crc,
                crc,
            } => {
                content = (0..usize::from(length))
                    .map(|i| (i as u8).wrapping_mul(31).wrapping_add(fill))
                    .collect();
                let begin = UploadBegin {
                    kind: kind_of(m),
                    length: u32::from(length),
                    crc: if right_crc { crc32(&content) } else { crc },
                };
                let want = if usize::from(length) > UPLOAD_ROOM {
                    model = None;
                    Err(NackCode::TooLarge)
                } else {
                    model = Some((begin, Vec::new()));
                    Ok(())
                };
                assert_eq!(up.begin(&begin), want, "begin");
            }
            UploadOp::Next { .. } | UploadOp::At { .. } | UploadOp::Repeat => {
                let (offset, bytes) = match op {
                    UploadOp::Next { n } => {
                        let at = model.as_ref().map_or(0, |(_, r)| r.len());
                        let end = (at + usize::from(n)).min(content.len()).max(at);
                        (at as u32, content.get(at..end).unwrap_or(&[]).to_vec())
                    }
                    UploadOp::At { offset, mut data } => {
                        data.truncate(MAX_CHUNK);
                        (u32::from(offset), data)
                    }
                    _ => match &last_chunk {
                        Some(c) => c.clone(),
                        None => continue,
                    },
                };
                let chunk = UploadChunk {
                    offset,
                    data: &bytes,
                };
                let want = match &mut model {
                    None => Err(NackCode::NoUpload),
                    Some((begin, received)) => {
                        let offset = offset as usize;
                        let end = offset + bytes.len();
                        if end > begin.length as usize {
                            Err(NackCode::BadOffset)
                        } else if end <= received.len() && received[offset..end] == bytes[..] {
                            Ok(())
                        } else if offset != received.len() {
                            Err(NackCode::BadOffset)
                        } else {
                            received.extend_from_slice(&bytes);
                            Ok(())
                        }
                    }
                };
                assert_eq!(up.chunk(&chunk), want, "chunk at {offset}");
                last_chunk = Some((offset, bytes));
            }
            UploadOp::Commit { model: m } => {
                let kind = kind_of(m);
                let want = match model.take() {
                    None => Err(NackCode::NoUpload),
                    Some((begin, _)) if begin.kind != kind => Err(NackCode::NoUpload),
                    Some((begin, received)) => {
                        if received.len() == begin.length as usize && crc32(&received) == begin.crc
                        {
                            Ok((begin, received))
                        } else {
                            Err(NackCode::BadChecksum)
                        }
                    }
                };
                match (up.commit(kind), want) {
                    (Ok(got), Ok((begin, received))) => {
                        assert_eq!(got.len(), begin.length as usize, "committed length");
                        assert_eq!(crc32(got), begin.crc, "committed CRC");
                        assert_eq!(got, &received[..], "committed bytes");
                    }
                    (Err(e), Err(w)) => assert_eq!(e, w, "commit refused"),
                    (got, want) => panic!("commit: got {got:?}, expected {want:?}"),
                }
                assert!(!up.in_progress(), "nothing in progress after a commit");
            }
        }
        assert_eq!(up.in_progress(), model.is_some(), "in progress");
    }
}
