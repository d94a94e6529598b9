//! Procedural scene generation: seeded worlds written as ordinary glTF 2.0 files.
//!
//! One file per kind (`urban`, `suburban`, `highway`, `parking`, `intersection`); the street
//! kinds share their build in `street`; every kind draws on `props` (materials, meshes) and
//! `actors` (traffic, pedestrians, occluders, the ego's path); `params` is what a world holds
//! apart from its layout; `builder` and `writer` make meshes and glTF files.
mod actors;
pub mod builder;
mod highway;
mod intersection;
mod params;
mod parking;
mod props;
mod street;
mod suburban;
mod urban;
pub mod writer;

pub use actors::DURATION;
pub use params::{Occluder, WorldParams};

use std::path::{Path, PathBuf};
use unicalib_core::error::IoError;

/// Scene kinds the generator knows.
pub const KINDS: &[&str] = &["urban", "suburban", "highway", "parking", "intersection"];

/// Writes a scene of `kind` for `seed` to `out` (a `.gltf` path; `.bin` and textures beside it),
/// with the kind's default world parameters.
pub fn generate_scene(kind: &str, seed: u64, out: &Path) -> Result<PathBuf, IoError> {
    generate_scene_with(kind, seed, out, &WorldParams::for_kind(kind))
}

/// [`generate_scene`] with explicit traffic density, pedestrians, occluders and ego speed
/// (on the `urban` street, any value other than its curated defaults replaces the curated
/// traffic).
pub fn generate_scene_with(
    kind: &str,
    seed: u64,
    out: &Path,
    params: &WorldParams,
) -> Result<PathBuf, IoError> {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .ok_or_else(|| IoError::format(out, "output path has no file name"))?;
    params.validate().map_err(|m| IoError::format(out, m))?;
    if out.extension().and_then(|e| e.to_str()) != Some("gltf") {
        return Err(IoError::format(
            out,
            "the generator writes .gltf files (with a .bin beside)",
        ));
    }
    let writer = match kind {
        // The curated street unless a parameter differs from what it holds.
        "urban" if *params == WorldParams::for_kind("urban") => {
            Some(urban::urban(seed, &stem, None))
        }
        "urban" => Some(urban::urban(seed, &stem, Some(params))),
        "intersection" => Some(intersection::intersection(seed, &stem, params)),
        other => street::world(other, seed, &stem, params),
    };
    let Some(writer) = writer else {
        return Err(IoError::format(
            out,
            format!("unknown scene kind {kind:?} (known: {})", KINDS.join(", ")),
        ));
    };

    let dir = out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let mut extras = serde_json::json!({"unicalib": {"kind": kind, "seed": seed, "ego_node": "ego", "duration_s": DURATION}});
    if kind != "urban" || *params != WorldParams::for_kind("urban") {
        // The curated urban street holds fixed traffic, not parameters.
        extras["unicalib"]["params"] = serde_json::to_value(params).expect("serialises");
    }
    writer.write(dir, extras)
}
