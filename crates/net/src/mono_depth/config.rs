//! The learned camera depth's settings: network size and training schedule, one flat TOML.
use serde::{Deserialize, Serialize};

/// Everything that decides a trained depth network (stored in its weights file).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MonoDepthConfig {
    /// Input width and height, pixels: every image is resized to this (area average).
    /// Multiples of 32 (five stride-2 levels).
    pub input_width: u32,
    pub input_height: u32,
    /// Channels of the five encoder levels (1/2 ... 1/32 resolution).
    pub channels: [i64; 5],
    /// The canonical camera's focal length at the input size, pixels (KITTI's 718 px at
    /// 1241 px wide is 241 px at 416).
    pub canonical_focal_px: f64,
    /// Depths beyond this are reported as none, metres (as the emulated estimators).
    pub max_depth: f64,
    /// A pixel whose sky probability exceeds this has no depth.
    pub sky_threshold: f64,
    /// Training: steps, batch size, peak learning rate, weight decay, seed.
    pub steps: u64,
    pub batch_size: usize,
    pub max_lr: f64,
    pub weight_decay: f64,
    pub seed: u64,
    /// The scale-invariant loss's lambda (0: plain log L2; 1: fully scale-invariant).
    pub silog_lambda: f64,
    /// Weights of the gradient-matching and sky terms.
    pub gradient_weight: f64,
    pub sky_weight: f64,
    /// Validate (and keep the best weights by validation AbsRel) every this many steps.
    pub validate_every: u64,
    /// Write a resumable checkpoint every this many steps.
    pub checkpoint_every: u64,
}

impl MonoDepthConfig {
    /// The bundled network's settings.
    pub const DEFAULT: MonoDepthConfig = MonoDepthConfig {
        input_width: 416,
        input_height: 128,
        channels: [24, 32, 64, 96, 128],
        canonical_focal_px: 240.0,
        max_depth: 80.0,
        sky_threshold: 0.5,
        steps: 6000,
        batch_size: 8,
        max_lr: 2e-3,
        weight_decay: 1e-4,
        seed: 0,
        silog_lambda: 0.5,
        gradient_weight: 0.5,
        sky_weight: 0.2,
        validate_every: 250,
        checkpoint_every: 100,
    };

    /// A network small enough for tests (a few seconds of training).
    pub const TINY: MonoDepthConfig = MonoDepthConfig {
        input_width: 128,
        input_height: 64,
        channels: [8, 8, 16, 16, 16],
        steps: 30,
        batch_size: 2,
        validate_every: 10,
        checkpoint_every: 10,
        ..Self::DEFAULT
    };

    /// The config named `name` (`default`, `tiny`) or read from a TOML file; unknown keys and
    /// sizes that are not multiples of 32 are refused.
    pub fn load(name: &str) -> Result<Self, crate::NetError> {
        let cfg = match name {
            "default" => Self::DEFAULT,
            "tiny" => Self::TINY,
            path => {
                let text = std::fs::read_to_string(path).map_err(|e| crate::NetError::Config {
                    origin: path.into(),
                    reason: format!("not a preset (default, tiny) or a readable file: {e}"),
                })?;
                toml::from_str(&text).map_err(|e| crate::NetError::Config {
                    origin: path.into(),
                    reason: e.to_string(),
                })?
            }
        };
        cfg.validate().map_err(|reason| crate::NetError::Config {
            origin: name.into(),
            reason,
        })?;
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), String> {
        let (w, h) = (self.input_width, self.input_height);
        if w == 0 || h == 0 || w % 32 != 0 || h % 32 != 0 || w > 4096 || h > 4096 {
            return Err(format!(
                "input size {w}x{h}: both must be positive multiples of 32, at most 4096"
            ));
        }
        if self.channels.iter().any(|&c| !(1..=1024).contains(&c)) {
            return Err(format!("channels {:?}: each in 1..=1024", self.channels));
        }
        if !(self.canonical_focal_px > 0.0 && self.max_depth > 0.0) {
            return Err("canonical_focal_px and max_depth must be positive".into());
        }
        if self.steps == 0
            || self.batch_size == 0
            || self.validate_every == 0
            || self.checkpoint_every == 0
        {
            return Err(
                "steps, batch_size, validate_every and checkpoint_every must be positive".into(),
            );
        }
        if !(self.max_lr > 0.0 && self.max_lr.is_finite()) {
            return Err(format!("max_lr {}: must be positive", self.max_lr));
        }
        Ok(())
    }
}

impl Default for MonoDepthConfig {
    fn default() -> Self {
        Self::DEFAULT
    }
}
