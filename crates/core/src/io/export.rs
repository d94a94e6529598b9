//! Point-cloud export for PCL, Open3D and CloudCompare users: binary little-endian PLY and
//! PCD v0.7, with x, y, z, intensity and, when the data has them ([`Fields::WithMeta`]), ring,
//! time and instance id: a scan without them is written without those fields, not with zeros.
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

/// Which fields a file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fields {
    /// x, y, z, intensity: what a KITTI `.bin` measures.
    Measured,
    /// Also ring, time and instance id (unicalib's renders, `velodyne_meta/`).
    WithMeta,
}

impl Fields {
    fn props(self) -> &'static [(&'static str, &'static str, &'static str, usize)] {
        match self {
            Fields::Measured => &PROPS[..4],
            Fields::WithMeta => &PROPS,
        }
    }

    fn record_bytes(self) -> usize {
        self.props().iter().map(|p| p.3).sum()
    }
}

fn record(p: &LidarPoint, fields: Fields, out: &mut Vec<u8>) {
    for v in [p.x, p.y, p.z, p.intensity] {
        out.extend(v.to_le_bytes());
    }
    if fields == Fields::WithMeta {
        out.extend(p.ring.to_le_bytes());
        out.extend(p.time.to_le_bytes());
        out.extend(p.instance.to_le_bytes());
    }
}

pub fn write_ply(path: &Path, points: &[LidarPoint], fields: Fields) -> Result<(), IoError> {
    let mut s = format!(
        "ply\nformat binary_little_endian 1.0\ncomment unicalib {}\nelement vertex {}\n",
        env!("CARGO_PKG_VERSION"),
        points.len()
    );
    for (name, ty, _, _) in fields.props() {
        s.push_str(&format!("property {ty} {name}\n"));
    }
    s.push_str("end_header\n");
    let mut bytes = s.into_bytes();
    for p in points {
        record(p, fields, &mut bytes);
    }
    write_atomic(path, &bytes)
}

pub fn write_pcd(path: &Path, points: &[LidarPoint], fields: Fields) -> Result<(), IoError> {
    let props = fields.props();
    let names: Vec<&str> = props.iter().map(|p| p.0).collect();
    let sizes: Vec<String> = props.iter().map(|p| p.3.to_string()).collect();
    let types: Vec<&str> = props.iter().map(|p| p.2).collect();
    let s = format!(
        "# .PCD v0.7 - unicalib {}\nVERSION 0.7\nFIELDS {}\nSIZE {}\nTYPE {}\nCOUNT {}\nWIDTH {}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {}\nDATA binary\n",
        env!("CARGO_PKG_VERSION"),
        names.join(" "),
        sizes.join(" "),
        types.join(" "),
        vec!["1"; props.len()].join(" "),
        points.len(),
        points.len()
    );
    let mut bytes = s.into_bytes();
    for p in points {
        record(p, fields, &mut bytes);
    }
    write_atomic(path, &bytes)
}

/// Reads back files written by [`write_ply`] or [`write_pcd`] (the header is checked), with
/// the fields they hold (ring, time and instance are 0 where a file has none).
pub fn read_points(path: &Path) -> Result<(Vec<LidarPoint>, Fields), IoError> {
    let bytes = std::fs::read(path).map_err(|e| IoError::io(path, e))?;
    let (end, count, fields) = if bytes.starts_with(b"ply\n") {
        let pos = find(&bytes, b"end_header\n")
            .ok_or_else(|| IoError::format(path, "PLY without end_header"))?;
        let header = String::from_utf8_lossy(&bytes[..pos]);
        if !header.contains("binary_little_endian") || !header.contains("property float intensity")
        {
            return Err(IoError::format(path, "not a unicalib binary PLY"));
        }
        let fields = match header.contains("property ushort instance") {
            true => Fields::WithMeta,
            false => Fields::Measured,
        };
        let n = header
            .lines()
            .find_map(|l| l.strip_prefix("element vertex "))
            .and_then(|v| v.trim().parse::<usize>().ok());
        (
            pos + 11,
            n.ok_or_else(|| IoError::format(path, "PLY without a vertex count"))?,
            fields,
        )
    } else if bytes.starts_with(b"# .PCD") || bytes.starts_with(b"VERSION") {
        let pos = find(&bytes, b"DATA binary\n")
            .ok_or_else(|| IoError::format(path, "PCD without binary DATA"))?;
        let header = String::from_utf8_lossy(&bytes[..pos]);
        let fields = if header.contains("FIELDS x y z intensity ring time instance") {
            Fields::WithMeta
        } else if header.contains("FIELDS x y z intensity\n") {
            Fields::Measured
        } else {
            return Err(IoError::format(path, "PCD fields differ from unicalib's"));
        };
        let n = header
            .lines()
            .find_map(|l| l.strip_prefix("POINTS "))
            .and_then(|v| v.trim().parse::<usize>().ok());
        (
            pos + 12,
            n.ok_or_else(|| IoError::format(path, "PCD without a point count"))?,
            fields,
        )
    } else {
        return Err(IoError::format(path, "neither PLY nor PCD"));
    };
    let rec = fields.record_bytes();
    let data = &bytes[end..];
    if Some(data.len()) != count.checked_mul(rec) {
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
    let meta = fields == Fields::WithMeta;
    let points = (data.chunks_exact(rec))
        .map(|c| LidarPoint {
            x: f(c, 0),
            y: f(c, 4),
            z: f(c, 8),
            intensity: f(c, 12),
            ring: if meta { u(c, 16) } else { 0 },
            time: if meta { f(c, 18) } else { 0.0 },
            instance: if meta { u(c, 22) } else { 0 },
        })
        .collect();
    Ok((points, fields))
}

fn find(h: &[u8], n: &[u8]) -> Option<usize> {
    h.windows(n.len()).position(|w| w == n)
}
