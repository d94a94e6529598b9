//! Point-cloud export for PCL, Open3D and CloudCompare users: binary little-endian PLY and
//! PCD v0.7, with x, y, z, intensity and, when known, ring, time and instance id.
use super::atomic::write_atomic;
use crate::error::IoError;
use crate::measurement::LidarPoint;
use std::path::Path;

const PROPS: [(&str, &str, &str, usize); 7] = [
    ("x", "float", "F", 4),
    ("y", "float", "F", 4),
    ("z", "float", "F", 4),
    ("intensity", "float", "F", 4),
    ("ring", "ushort", "U", 2),
    ("time", "float", "F", 4),
    ("instance", "ushort", "U", 2),
];

fn record(p: &LidarPoint, out: &mut Vec<u8>) {
    for v in [p.x, p.y, p.z, p.intensity] {
        out.extend(v.to_le_bytes());
    }
    out.extend(p.ring.to_le_bytes());
    out.extend(p.time.to_le_bytes());
    out.extend(p.instance.to_le_bytes());
}

pub fn write_ply(path: &Path, points: &[LidarPoint]) -> Result<(), IoError> {
    let mut s = format!(
        "ply\nformat binary_little_endian 1.0\ncomment unicalib {}\nelement vertex {}\n",
        env!("CARGO_PKG_VERSION"),
        points.len()
    );
    for (name, ty, _, _) in PROPS {
        s.push_str(&format!("property {ty} {name}\n"));
    }
    s.push_str("end_header\n");
    let mut bytes = s.into_bytes();
    for p in points {
        record(p, &mut bytes);
    }
    write_atomic(path, &bytes)
}

pub fn write_pcd(path: &Path, points: &[LidarPoint]) -> Result<(), IoError> {
    let names: Vec<&str> = PROPS.iter().map(|p| p.0).collect();
    let sizes: Vec<String> = PROPS.iter().map(|p| p.3.to_string()).collect();
    let types: Vec<&str> = PROPS.iter().map(|p| p.2).collect();
    let s = format!(
        "# .PCD v0.7 - unicalib {}\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {}\nDATA binary\n",
        env!("CARGO_PKG_VERSION"),
        names.join(" "),
        sizes.join(" "),
        types.join(" "),
        vec!["1"; PROPS.len()].join(" "),
        points.len(),
        points.len()
    );
    let mut bytes = s.into_bytes();
    for p in points {
        record(p, &mut bytes);
    }
    write_atomic(path, &bytes)
}

/// Reads back files written by [`write_ply`] or [`write_pcd`] (the header is checked).
pub fn read_points(path: &Path) -> Result<Vec<LidarPoint>, IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
    let (end, count) = if bytes.starts_with(b"ply\n") {
        let pos = find(&bytes, b"end_header\n")
            .ok_or_else(|| IoError::format(path, "PLY without end_header"))?;
        let header = String::from_utf8_lossy(&bytes[..pos]);
        if !header.contains("binary_little_endian") || !header.contains("property ushort instance")
        {
            return Err(IoError::format(path, "not a unicalib binary PLY"));
        }
        let n = header
            .lines()
            .find_map(|l| l.strip_prefix("element vertex "))
            .and_then(|v| v.trim().parse::<usize>().ok());
        (
            pos + 11,
            n.ok_or_else(|| IoError::format(path, "PLY without a vertex count"))?,
        )
    } else if bytes.starts_with(b"# .PCD") || bytes.starts_with(b"VERSION") {
        let pos = find(&bytes, b"DATA binary\n")
            .ok_or_else(|| IoError::format(path, "PCD without binary DATA"))?;
        let header = String::from_utf8_lossy(&bytes[..pos]);
        if !header.contains("FIELDS x y z intensity ring time instance") {
            return Err(IoError::format(path, "PCD fields differ from unicalib's"));
        }
        let n = header
            .lines()
            .find_map(|l| l.strip_prefix("POINTS "))
            .and_then(|v| v.trim().parse::<usize>().ok());
        (
            pos + 12,
            n.ok_or_else(|| IoError::format(path, "PCD without a point count"))?,
        )
    } else {
        return Err(IoError::format(path, "neither PLY nor PCD"));
    };
    let rec = 24usize;
    let data = &bytes[end..];
    if data.len() != count * rec {
        return Err(IoError::format(
            path,
            format!(
                "{} data bytes for {count} points of {rec} bytes: truncated?",
                data.len()
            ),
        ));
    }
    let f = |c: &[u8], o: usize| f32::from_le_bytes(c[o..o + 4].try_into().unwrap());
    let u = |c: &[u8], o: usize| u16::from_le_bytes(c[o..o + 2].try_into().unwrap());
    Ok(data
        .chunks_exact(rec)
        .map(|c| LidarPoint {
            x: f(c, 0),
            y: f(c, 4),
            z: f(c, 8),
            intensity: f(c, 12),
            ring: u(c, 16),
            time: f(c, 18),
            instance: u(c, 22),
        })
        .collect())
}

fn find(h: &[u8], n: &[u8]) -> Option<usize> {
    h.windows(n.len()).position(|w| w == n)
}
