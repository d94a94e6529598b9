//! The per-point side file next to each KITTI `.bin` (which has only x, y, z, reflectance):
//! the same N points, in the same order, as little-endian records of 8 bytes:
//! `time: f32` (seconds after the sweep start), `ring: u16`, `instance: u16`, after a 16-byte
//! header `b"UCLMETA1"` + point count as u64.
use super::atomic::write_atomic;
use crate::error::IoError;
use std::path::Path;

const MAGIC: &[u8; 8] = b"UCLMETA1";

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointMeta {
    pub time: f32,
    pub ring: u16,
    pub instance: u16,
}

pub fn write_point_meta(path: &Path, meta: &[PointMeta]) -> Result<(), IoError> {
    let mut bytes = Vec::with_capacity(16 + meta.len() * 8);
    bytes.extend_from_slice(MAGIC);
    bytes.extend_from_slice(&(meta.len() as u64).to_le_bytes());
    for m in meta {
        bytes.extend_from_slice(&m.time.to_le_bytes());
        bytes.extend_from_slice(&m.ring.to_le_bytes());
        bytes.extend_from_slice(&m.instance.to_le_bytes());
    }
    write_atomic(path, &bytes)
}

/// The number of points a side file describes, from its header alone (checked against the
/// file's length).
pub fn point_meta_count(path: &Path) -> Result<usize, IoError> {
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| IoError::io(path, e))?;
    let len = f.metadata().map_err(|e| IoError::io(path, e))?.len();
    let mut header = [0u8; 16];
    if len < 16 || f.read_exact(&mut header).is_err() || &header[..8] != MAGIC {
        return Err(IoError::format(
            path,
            "not a unicalib point side file (bad header)",
        ));
    }
    let n = u64::from_le_bytes(header[8..16].try_into().unwrap());
    if n.checked_mul(8).and_then(|b| b.checked_add(16)) != Some(len) {
        return Err(IoError::format(
            path,
            format!("its header says {n} points, its {len} bytes hold another number"),
        ));
    }
    Ok(n as usize)
}

pub fn read_point_meta(path: &Path) -> Result<Vec<PointMeta>, IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
    if bytes.len() < 16 || &bytes[..8] != MAGIC {
        return Err(IoError::format(
            path,
            "not a unicalib point side file (bad header)",
        ));
    }
    let n = u64::from_le_bytes(bytes[8..16].try_into().unwrap());
    if n.checked_mul(8).and_then(|b| b.checked_add(16)) != Some(bytes.len() as u64) {
        return Err(IoError::format(
            path,
            format!(
                "header says {n} points but the file has {} bytes",
                bytes.len()
            ),
        ));
    }
    Ok(bytes[16..]
        .chunks_exact(8)
        .map(|c| PointMeta {
            time: f32::from_le_bytes([c[0], c[1], c[2], c[3]]),
            ring: u16::from_le_bytes([c[4], c[5]]),
            instance: u16::from_le_bytes([c[6], c[7]]),
        })
        .collect())
}
