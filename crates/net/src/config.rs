//! Network and training configuration, one file per training stage (`configs/*.toml`), chosen
//! by name (`--config cpu`) or by path. Unknown keys are rejected, so a typo is an error, not a
//! silently ignored setting.
use crate::error::NetError;
use serde::{Deserialize, Serialize};
use std::path::Path;
pub use unicalib_calib::sample::DataConfig;
use unicalib_core::error::IoError;

/// The configs shipped with unicalib, by name: the default cascade's stage chain
/// (`tools/train-cascade.sh`), `cpu-full`, the paper's setup and a tiny network for tests.
pub const BUNDLED: &[(&str, &str)] = &[
    ("world-1", include_str!("../../../configs/world-1.toml")),
    ("world-2", include_str!("../../../configs/world-2.toml")),
    ("world-3", include_str!("../../../configs/world-3.toml")),
    ("world-4", include_str!("../../../configs/world-4.toml")),
    ("world-5", include_str!("../../../configs/world-5.toml")),
    (
        "world-long-1",
        include_str!("../../../configs/world-long-1.toml"),
    ),
    (
        "world-long-4",
        include_str!("../../../configs/world-long-4.toml"),
    ),
    (
        "world-long-5",
        include_str!("../../../configs/world-long-5.toml"),
    ),
    (
        "world-longer-5",
        include_str!("../../../configs/world-longer-5.toml"),
    ),
    (
        "world-guided-1",
        include_str!("../../../configs/world-guided-1.toml"),
    ),
    (
        "world-guided-2",
        include_str!("../../../configs/world-guided-2.toml"),
    ),
    (
        "world-guided-3",
        include_str!("../../../configs/world-guided-3.toml"),
    ),
    (
        "world-guided-4",
        include_str!("../../../configs/world-guided-4.toml"),
    ),
    (
        "world-guided-5",
        include_str!("../../../configs/world-guided-5.toml"),
    ),
    ("cpu", include_str!("../../../configs/cpu.toml")),
    (
        "cpu-variety",
        include_str!("../../../configs/cpu-variety.toml"),
    ),
    ("cpu-fine", include_str!("../../../configs/cpu-fine.toml")),
    (
        "cpu-fine-variety",
        include_str!("../../../configs/cpu-fine-variety.toml"),
    ),
    ("cpu-finer", include_str!("../../../configs/cpu-finer.toml")),
    (
        "cpu-finer-variety",
        include_str!("../../../configs/cpu-finer-variety.toml"),
    ),
    (
        "cpu-finest",
        include_str!("../../../configs/cpu-finest.toml"),
    ),
    (
        "cpu-finest-variety",
        include_str!("../../../configs/cpu-finest-variety.toml"),
    ),
    (
        "cpu-polish",
        include_str!("../../../configs/cpu-polish.toml"),
    ),
    (
        "cpu-polish-mix",
        include_str!("../../../configs/cpu-polish-mix.toml"),
    ),
    (
        "cpu-polish-wide",
        include_str!("../../../configs/cpu-polish-wide.toml"),
    ),
    (
        "cpu-polish-wide-phased",
        include_str!("../../../configs/cpu-polish-wide-phased.toml"),
    ),
    ("cpu-full", include_str!("../../../configs/cpu-full.toml")),
    ("paper", include_str!("../../../configs/paper.toml")),
    ("tiny", include_str!("../../../configs/tiny.toml")),
];

/// How deep `base = ...` chains may go (a loop is an error, not a hang).
const MAX_BASE_DEPTH: usize = 8;

/// The architecture. Field names follow SEA-RAFT's / the authors' options.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetConfig {
    /// Residual blocks in each of the three encoder stages (ResNet-34: [3, 4, 6]).
    pub encoder_blocks: [usize; 3],
    /// Channels of the stem and of the three encoder stages (the stem has the first's width).
    pub encoder_widths: [i64; 3],
    /// Width of the matching features at 1/8 resolution.
    pub feature_dim: i64,
    /// Hidden-state and context widths of the update block.
    pub hidden_dim: i64,
    pub context_dim: i64,
    /// Correlation pyramid levels and lookup radius (SEA-RAFT: 4 and 4).
    pub corr_levels: i64,
    pub corr_radius: i64,
    /// ConvNeXt blocks in the update block.
    pub update_blocks: usize,
    /// Refinement iterations after the context's initial flow, in training and at inference.
    pub iters: usize,
    /// One feature encoder for both depth maps (the paper's "U"); false gives two encoders.
    pub unified_encoder: bool,
    /// Multiply the LiDAR features by a reliability map from the sparse depth ("R").
    pub reliability_map: bool,
    /// Clamp of the predicted log-variance (log sigma^2).
    pub log_var_min: f64,
    pub log_var_max: f64,
    /// Every encoder residual block scales its residual branch by a learned per-channel factor
    /// (`scale`, as ConvNeXt's layer scale), so that a trained network can grow deeper: blocks
    /// it did not have start at 0, the identity (`checkpoint::load_grown`).
    #[serde(default)]
    pub block_scale: bool,
}

impl NetConfig {
    /// Whether weights of one fit the other: every field but the iteration count, which
    /// changes no parameter (a network may train on with more or fewer refinement steps).
    pub fn same_architecture(&self, other: &NetConfig) -> bool {
        NetConfig {
            iters: other.iters,
            ..self.clone()
        } == *other
    }

    /// Whether a network of this architecture can be grown into `other` without changing its
    /// function: `other` has at least as many encoder blocks in every stage, scales its blocks
    /// (so the new ones can start as the identity), and matches in everything else.
    pub fn grows_into(&self, other: &NetConfig) -> bool {
        other.block_scale
            && (self.encoder_blocks.iter().zip(&other.encoder_blocks)).all(|(a, b)| a <= b)
            && NetConfig {
                encoder_blocks: other.encoder_blocks,
                block_scale: true,
                ..self.clone()
            }
            .same_architecture(other)
    }
}

/// The training loss, `train.loss` (what each is: [`crate::loss`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LossKind {
    Pwsf,
    L1,
    Nll,
    Mixture,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    pub steps: u64,
    pub batch_size: usize,
    /// AdamW with a one-cycle schedule (peak lr, warm-up fraction).
    pub lr: f64,
    pub weight_decay: f64,
    pub pct_start: f64,
    /// Gradient clipping on the global norm.
    pub clip_grad_norm: f64,
    pub loss: LossKind,
    /// Weight of iteration i of N is gamma^(N - i).
    pub gamma: f64,
    pub seed: u64,
    /// Validate and write a checkpoint every this many steps.
    pub validate_every: u64,
    pub checkpoint_every: u64,
    /// Validation samples (from held-out sequences) per validation.
    pub validation_samples: usize,
    /// Libtorch threads (0: leave libtorch's default).
    pub threads: usize,
}

/// One training stage's config file: the network, how its samples are made, how it trains.
/// A file may start from another (`base = "cpu"`, a bundled name or a path relative to the
/// file) and set only what differs; tables merge key by key.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageConfig {
    pub name: String,
    pub model: NetConfig,
    pub data: DataConfig,
    pub train: TrainConfig,
}

impl StageConfig {
    /// Parses a config's text; a `base` is looked up among the bundled configs, or as a file
    /// relative to the working directory.
    pub fn parse(text: &str, origin: &str) -> Result<StageConfig, NetError> {
        Self::parse_in(text, origin, Path::new("."))
    }

    fn parse_in(text: &str, origin: &str, dir: &Path) -> Result<StageConfig, NetError> {
        let table = resolve_base(text, origin, dir, 0)?;
        let c: StageConfig =
            toml::Value::Table(table)
                .try_into()
                .map_err(|e: toml::de::Error| NetError::Config {
                    origin: origin.into(),
                    reason: e.to_string(),
                })?;
        c.validate(origin)?;
        Ok(c)
    }

    /// A bundled config by name, or a TOML file by path.
    pub fn load(name_or_path: &str) -> Result<StageConfig, NetError> {
        if let Some((_, text)) = BUNDLED.iter().find(|(n, _)| *n == name_or_path) {
            return StageConfig::parse(text, &format!("configs/{name_or_path}.toml"));
        }
        let path = Path::new(name_or_path);
        if !path.exists() && path.extension().is_none() && path.components().count() == 1 {
            // A bare word is meant as a bundled name: say which ones there are, not "no such file".
            let names: Vec<&str> = BUNDLED.iter().map(|(n, _)| *n).collect();
            return Err(NetError::Config {
                origin: name_or_path.into(),
                reason: format!(
                    "no bundled config of that name ({}) and no such file",
                    names.join(", ")
                ),
            });
        }
        let text = std::fs::read_to_string(path).map_err(|e| IoError::io(path, e))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        StageConfig::parse_in(&text, name_or_path, dir)
    }

    fn validate(&self, origin: &str) -> Result<(), NetError> {
        let bad = |m: String| {
            Err(NetError::Config {
                origin: origin.into(),
                reason: m,
            })
        };
        let d = &self.data;
        if !d.crop_width.is_multiple_of(8)
            || !d.crop_height.is_multiple_of(8)
            || d.crop_width == 0
            || d.crop_height == 0
        {
            return bad(format!(
                "crop {}x{} must be a non-zero multiple of 8",
                d.crop_width, d.crop_height
            ));
        }
        if d.downscale == 0 {
            return bad("downscale must be at least 1".into());
        }
        if let Some(g) = &d.guided_boundaries {
            if let Err(e) = g.validate() {
                return bad(format!("data.guided_boundaries: {e}"));
            }
        }
        let m = &self.model;
        if m.corr_levels < 1 || m.corr_radius < 1 {
            return bad("corr_levels and corr_radius must be at least 1".into());
        }
        if m.encoder_blocks.contains(&0) {
            return bad("every encoder stage needs at least one block".into());
        }
        let t = &self.train;
        if t.batch_size == 0 || t.steps == 0 {
            return bad("batch_size and steps must be at least 1".into());
        }
        if !(0.0..1.0).contains(&t.pct_start) {
            return bad("pct_start must be in [0, 1)".into());
        }
        Ok(())
    }
}

/// The TOML table of a config with its `base` chain merged in (the file's own keys win).
fn resolve_base(
    text: &str,
    origin: &str,
    dir: &Path,
    depth: usize,
) -> Result<toml::Table, NetError> {
    let err = |reason: String| NetError::Config {
        origin: origin.into(),
        reason,
    };
    let mut table: toml::Table = toml::from_str(text).map_err(|e| err(e.to_string()))?;
    let Some(base) = table.remove("base") else {
        return Ok(table);
    };
    let base = base
        .as_str()
        .ok_or_else(|| err("base must be a config name or a path".into()))?
        .to_string();
    if depth >= MAX_BASE_DEPTH {
        return Err(err(format!(
            "base chain deeper than {MAX_BASE_DEPTH} (a loop?) at {base:?}"
        )));
    }
    let mut merged = match BUNDLED.iter().find(|(n, _)| *n == base) {
        Some((_, t)) => resolve_base(t, &format!("configs/{base}.toml"), dir, depth + 1)?,
        None => {
            let path = dir.join(&base);
            let t = std::fs::read_to_string(&path).map_err(|e| IoError::io(&path, e))?;
            let parent = path.parent().unwrap_or(Path::new("."));
            resolve_base(&t, &path.display().to_string(), parent, depth + 1)?
        }
    };
    merge(&mut merged, table);
    Ok(merged)
}

/// Merges `over` into `under`, table by table; any other value of `over` replaces `under`'s.
fn merge(under: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (under.get_mut(&k), v) {
            (Some(toml::Value::Table(u)), toml::Value::Table(o)) => merge(u, o),
            (_, v) => {
                under.insert(k, v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every file in configs/ loads by its name (so `--config NAME` works for all of them) and
    /// names itself: a config added without its `BUNDLED` entry, or copied without renaming, fails.
    #[test]
    fn every_config_file_is_bundled_under_its_own_name() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs");
        let mut files: Vec<String> = std::fs::read_dir(&dir)
            .expect("configs/")
            .filter_map(|e| {
                let p = e.expect("entry").path();
                if p.extension()? != "toml" {
                    return None;
                }
                p.file_stem()?.to_str().map(String::from)
            })
            .collect();
        files.sort();
        let mut bundled: Vec<String> = BUNDLED.iter().map(|(n, _)| n.to_string()).collect();
        bundled.sort();
        assert_eq!(files, bundled, "configs/*.toml and config::BUNDLED differ");
        for (name, _) in BUNDLED {
            let c = StageConfig::load(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(c.name, *name, "configs/{name}.toml names itself {}", c.name);
        }
    }

    #[test]
    fn an_unknown_name_lists_the_bundled_configs_and_a_missing_file_is_an_io_error() {
        let e = StageConfig::load("cpu-nosuch").unwrap_err().to_string();
        assert!(
            e.contains("no bundled config") && e.contains("cpu-polish-wide"),
            "{e}"
        );
        let e = StageConfig::load("no/such/file.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("file.toml") && !e.contains("bundled"), "{e}");
    }

    /// A stage that names a base equals the base with its own keys on top; a base loop and
    /// an unknown key in the child are errors.
    #[test]
    fn a_base_supplies_every_key_the_stage_does_not_set() {
        let cpu = StageConfig::load("cpu").unwrap();
        let fine = StageConfig::load("cpu-polish-wide").unwrap();
        assert_eq!(fine.model, cpu.model);
        assert_eq!(fine.train.batch_size, cpu.train.batch_size);
        assert_eq!((fine.data.crop_width, fine.data.crop_height), (616, 184));
        assert_eq!(fine.data.downscale, cpu.data.downscale);
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.toml");
        std::fs::write(&a, "base = \"b.toml\"\nname = \"a\"\n").unwrap();
        std::fs::write(dir.path().join("b.toml"), "base = \"a.toml\"\n").unwrap();
        let e = StageConfig::load(a.to_str().unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("base chain"), "{e}");
        std::fs::write(&a, "base = \"cpu\"\nname = \"a\"\n[train]\nstepz = 3\n").unwrap();
        let e = StageConfig::load(a.to_str().unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("stepz"), "{e}");
        std::fs::write(&a, "base = \"cpu\"\nname = \"a\"\n[train]\nsteps = 3\n").unwrap();
        let c = StageConfig::load(a.to_str().unwrap()).unwrap();
        assert_eq!(
            (c.name.as_str(), c.train.steps, c.train.lr),
            ("a", 3, cpu.train.lr)
        );
    }

    /// `[data.guided_boundaries]` guides the training frames (an empty table: the default
    /// settings); absent it does not, and impossible settings are refused by name.
    #[test]
    fn guided_boundaries_are_a_data_section_with_defaults_and_checked_settings() {
        use unicalib_calib::depth::guided::GuidedBoundaries;
        assert_eq!(
            StageConfig::load("cpu").unwrap().data.guided_boundaries,
            None
        );
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("a.toml");
        std::fs::write(
            &a,
            "base = \"cpu\"\nname = \"a\"\n[data.guided_boundaries]\n",
        )
        .unwrap();
        let c = StageConfig::load(a.to_str().unwrap()).unwrap();
        assert_eq!(c.data.guided_boundaries, Some(GuidedBoundaries::DEFAULT));
        let text = "base = \"cpu\"\nname = \"a\"\n[data.guided_boundaries]\nreach_px = -1.0\n";
        std::fs::write(&a, text).unwrap();
        let e = StageConfig::load(a.to_str().unwrap())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("guided_boundaries") && e.contains("reach_px"),
            "{e}"
        );
    }
}
