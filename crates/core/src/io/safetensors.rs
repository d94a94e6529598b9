//! The safetensors container (8-byte little-endian header length, a JSON header naming each
//! tensor's dtype, shape and byte range, then the data), checked before any reader trusts it.
use crate::error::IoError;
use std::path::Path;

/// The largest safetensors header read (JSON; a checkpoint's is tens of kB).
const MAX_HEADER_BYTES: u64 = 16 << 20;

/// Checks a safetensors file's layout before libtorch reads it, so that a corrupt or hostile
/// file is an error naming it rather than a huge allocation: the header's length within the
/// file and [`MAX_HEADER_BYTES`], every tensor of a known dtype whose shape's bytes equal its
/// data range, and every range inside the file.
pub fn check_layout(path: &Path) -> Result<(), IoError> {
    let err = |path: &Path, why: String| {
        IoError::format(path, format!("not a readable safetensors file: {why}"))
    };
    use std::io::Read;
    let mut f = std::fs::File::open(path).map_err(|e| err(path, e.to_string()))?;
    let len = f.metadata().map_err(|e| err(path, e.to_string()))?.len();
    let mut n = [0u8; 8];
    f.read_exact(&mut n).map_err(|_| {
        err(
            path,
            format!("{len} bytes: too short for a safetensors header"),
        )
    })?;
    let n = u64::from_le_bytes(n);
    if n > MAX_HEADER_BYTES || n > len - 8 {
        return Err(err(
            path,
            format!("the header claims {n} bytes; the file has {len}, at most {MAX_HEADER_BYTES} are read"),
        ));
    }
    let mut header = vec![0u8; n as usize];
    f.read_exact(&mut header)
        .map_err(|e| err(path, e.to_string()))?;
    let header: serde_json::Map<String, serde_json::Value> = serde_json::from_slice(&header)
        .map_err(|e| err(path, format!("the header is not a JSON object: {e}")))?;
    let data_len = len - 8 - n;
    for (name, t) in header.iter().filter(|(k, _)| *k != "__metadata__") {
        let bad = |why: &str| err(path, format!("tensor {name:?}: {why}"));
        let size: u64 = match t.get("dtype").and_then(|d| d.as_str()) {
            Some("F64" | "I64" | "U64") => 8,
            Some("F32" | "I32" | "U32") => 4,
            Some("F16" | "BF16" | "I16" | "U16") => 2,
            Some("I8" | "U8" | "BOOL") => 1,
            other => return Err(bad(&format!("unknown dtype {other:?}"))),
        };
        let shape: Vec<u64> = (t.get("shape").and_then(|s| s.as_array()))
            .and_then(|a| a.iter().map(|d| d.as_u64()).collect())
            .ok_or_else(|| bad("no shape of whole numbers"))?;
        let offsets: Vec<u64> = (t.get("data_offsets").and_then(|s| s.as_array()))
            .and_then(|a| a.iter().map(|d| d.as_u64()).collect())
            .filter(|v: &Vec<u64>| v.len() == 2)
            .ok_or_else(|| bad("no data_offsets [begin, end]"))?;
        let (begin, end) = (offsets[0], offsets[1]);
        if begin > end || end > data_len {
            return Err(bad(&format!(
                "data {begin}..{end} outside the file's {data_len} data bytes"
            )));
        }
        let bytes = shape
            .iter()
            .try_fold(size, |a, &d| a.checked_mul(d))
            .ok_or_else(|| bad(&format!("shape {shape:?} overflows")))?;
        if bytes != end - begin {
            return Err(bad(&format!(
                "shape {shape:?} needs {bytes} bytes, its data has {}",
                end - begin
            )));
        }
    }
    Ok(())
}
