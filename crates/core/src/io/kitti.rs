//! KITTI file formats: velodyne `.bin` scans, `calib.txt`, `poses.txt` and `times.txt`.
use super::atomic::write_atomic;
use crate::error::IoError;
use crate::geometry::Se3;
use std::collections::BTreeMap;
use std::path::Path;

/// Writes a KITTI velodyne scan: N x (x, y, z, reflectance) as little-endian f32.
pub fn write_velodyne_bin(path: &Path, points: &[[f32; 4]]) -> Result<(), IoError> {
    let mut bytes = Vec::with_capacity(points.len() * 16);
    for p in points {
        for v in p {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
    }
    write_atomic(path, &bytes)
}

/// The largest scan file read (64M points of 16 bytes; a real sweep is about 2 MB).
pub const MAX_SCAN_BYTES: u64 = 1 << 30;

/// Reads a KITTI velodyne scan. Errors name the file: a size that is not a multiple of 16
/// bytes (truncated), or a non-finite coordinate (with the point's index).
pub fn read_velodyne_bin(path: &Path) -> Result<Vec<[f32; 4]>, IoError> {
    let len = std::fs::metadata(path)
        .map_err(|e| IoError::io(path, e))?
        .len();
    if len > MAX_SCAN_BYTES {
        return Err(IoError::format(
            path,
            format!("{len} bytes: beyond the {MAX_SCAN_BYTES} a scan may hold (64M points)"),
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
    if bytes.len() % 16 != 0 {
        return Err(IoError::format(
            path,
            format!(
                "{} bytes is not a multiple of 16 (x, y, z, reflectance as f32): truncated file?",
                bytes.len()
            ),
        ));
    }
    let mut out = Vec::with_capacity(bytes.len() / 16);
    for (i, c) in bytes.chunks_exact(16).enumerate() {
        let f = |k: usize| f32::from_le_bytes([c[4 * k], c[4 * k + 1], c[4 * k + 2], c[4 * k + 3]]);
        let p = [f(0), f(1), f(2), f(3)];
        if p.iter().any(|v| !v.is_finite()) {
            return Err(IoError::format(
                path,
                format!("point {i} is not finite: {p:?}"),
            ));
        }
        out.push(p);
    }
    Ok(out)
}

/// A KITTI-style calibration file: `KEY: v1 v2 ...` per line.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CalibFile {
    pub entries: BTreeMap<String, Vec<f64>>,
    /// Keys whose values are not all finite numbers, with the first token that is not: KITTI
    /// raw files carry text fields (`calib_time: 09-Jan-2012 ...`), which are no error unless
    /// a caller asks for the key's numbers.
    pub non_numeric: BTreeMap<String, String>,
}

impl CalibFile {
    pub fn read(path: &Path) -> Result<Self, IoError> {
        let text = std::fs::read_to_string(path).map_err(|e| IoError::io(path, e))?;
        Self::parse(&text, path)
    }

    pub fn parse(text: &str, path: &Path) -> Result<Self, IoError> {
        let mut entries = BTreeMap::new();
        let mut non_numeric = BTreeMap::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            let Some((key, rest)) = line.split_once(':') else {
                return Err(IoError::Line {
                    path: path.into(),
                    line: i + 1,
                    reason: format!("expected 'KEY: values', got {line:?}"),
                });
            };
            let key = key.trim().to_string();
            let mut vals = Vec::new();
            let mut bad = None;
            for tok in rest.split_whitespace() {
                match tok.parse::<f64>() {
                    Ok(v) if v.is_finite() => vals.push(v),
                    _ => {
                        vals.clear();
                        bad = Some(tok.to_string());
                        break;
                    }
                }
            }
            // A key given twice means its last line, as for the numbers.
            match bad {
                Some(tok) => non_numeric.insert(key.clone(), tok),
                None => non_numeric.remove(&key),
            };
            entries.insert(key, vals);
        }
        Ok(CalibFile {
            entries,
            non_numeric,
        })
    }

    /// The values of `key`, which must have exactly `n` numbers.
    pub fn get(&self, key: &str, n: usize, path: &Path) -> Result<&[f64], IoError> {
        let v = self
            .entries
            .get(key)
            .ok_or_else(|| IoError::format(path, format!("missing key {key:?}")))?;
        if let Some(tok) = self.non_numeric.get(key) {
            return Err(IoError::format(
                path,
                format!("key {key:?}: {tok:?} is not a finite number"),
            ));
        }
        if v.len() != n {
            return Err(IoError::format(
                path,
                format!("key {key:?} has {} values, expected {n}", v.len()),
            ));
        }
        Ok(v)
    }

    pub fn get_3x4(&self, key: &str, path: &Path) -> Result<[f64; 12], IoError> {
        let v = self.get(key, 12, path)?;
        Ok(std::array::from_fn(|i| v[i]))
    }

    pub fn set(&mut self, key: &str, values: &[f64]) {
        self.non_numeric.remove(key);
        self.entries.insert(key.into(), values.to_vec());
    }

    pub fn to_text(&self, order: &[&str]) -> String {
        let mut keys: Vec<&str> = order
            .iter()
            .copied()
            .filter(|k| self.entries.contains_key(*k))
            .collect();
        keys.extend(
            self.entries
                .keys()
                .map(|k| k.as_str())
                .filter(|k| !order.contains(k)),
        );
        let mut s = String::new();
        for k in keys {
            s.push_str(k);
            s.push(':');
            for v in &self.entries[k] {
                s.push_str(&format!(" {v:.12e}"));
            }
            s.push('\n');
        }
        s
    }

    pub fn write(&self, path: &Path, order: &[&str]) -> Result<(), IoError> {
        write_atomic(path, self.to_text(order).as_bytes())
    }
}

/// KITTI `poses.txt`: one 3x4 row-major pose per line.
pub fn write_poses(path: &Path, poses: &[Se3]) -> Result<(), IoError> {
    let mut s = String::new();
    for p in poses {
        let m = p.to_row_major_3x4();
        let row: Vec<String> = m.iter().map(|v| format!("{v:.12e}")).collect();
        s.push_str(&row.join(" "));
        s.push('\n');
    }
    write_atomic(path, s.as_bytes())
}

pub fn read_poses(path: &Path) -> Result<Vec<Se3>, IoError> {
    let text = std::fs::read_to_string(path).map_err(|e| IoError::io(path, e))?;
    let mut out = vec![];
    for (i, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let vals: Result<Vec<f64>, _> = line.split_whitespace().map(str::parse::<f64>).collect();
        let err = |reason: String| IoError::Line {
            path: path.into(),
            line: i + 1,
            reason,
        };
        let vals = vals.map_err(|e| err(format!("not a number: {e}")))?;
        if let Some(v) = vals.iter().find(|v| !v.is_finite()) {
            return Err(err(format!("{v} is not a finite number")));
        }
        if vals.len() != 12 {
            return Err(err(format!("{} values, expected 12", vals.len())));
        }
        let m: [f64; 12] = std::array::from_fn(|k| vals[k]);
        out.push(Se3::from_row_major_3x4(&m).ok_or_else(|| err("not a rigid transform".into()))?);
    }
    Ok(out)
}

/// KITTI `times.txt`: one timestamp (seconds) per line.
pub fn read_times(path: &Path) -> Result<Vec<f64>, IoError> {
    let text = std::fs::read_to_string(path).map_err(|e| IoError::io(path, e))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| match l.trim().parse::<f64>() {
            Ok(t) if t.is_finite() => Ok(t),
            _ => Err(IoError::Line {
                path: path.into(),
                line: i + 1,
                reason: format!("not a time: {l:?}"),
            }),
        })
        .collect()
}

/// KITTI `times.txt`: one timestamp (seconds) per line.
pub fn write_times(path: &Path, times: &[f64]) -> Result<(), IoError> {
    let s: String = times.iter().map(|t| format!("{t:.6e}\n")).collect();
    write_atomic(path, s.as_bytes())
}
