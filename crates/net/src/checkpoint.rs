//! Checkpoints and weights as safetensors files, written atomically (temp file + rename).
//!
//! A file holds the model's variables under their var-store names, a `__meta__` tensor with
//! the JSON [`CheckpointMeta`] (config, step, seed, ...), and, in a training checkpoint, the
//! optimizer's moments (`optim.m.*`, `optim.v.*`). Loading is strict: a missing, unexpected or
//! mis-shaped tensor, or a file that is not a unicalib checkpoint, is an error naming it.
use super::config::StageConfig;
use super::model::UniCalibNet;
use super::optim::AdamW;
use crate::error::NetError;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;
use tch::{nn, Device, Kind, Tensor};

const META: &str = "__meta__";

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CheckpointMeta {
    pub unicalib_version: String,
    pub config: StageConfig,
    /// Training steps done.
    pub step: u64,
    /// Seconds of training so far, in files written before the time moved to the run's
    /// `time.json` (a file holds nothing that differs between two identical runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub train_seconds: Option<f64>,
    /// Training data folder, for the record.
    pub data: String,
    /// The weights the run started from (`train --init`), for the record.
    #[serde(default)]
    pub init: Option<String>,
    /// FNV-1a 64 of every tensor but `__meta__` (name, shape, values as f32, by name), checked
    /// on load; files written before it have none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub digest: Option<String>,
}

/// The digest [`CheckpointMeta::digest`] records, over `named` sorted by name.
fn digest(named: &[(String, Tensor)]) -> Result<String, tch::TchError> {
    let mut bytes = vec![];
    for (name, t) in named.iter().filter(|(n, _)| n != META) {
        bytes.extend(name.as_bytes());
        for d in t.size() {
            bytes.extend(d.to_le_bytes());
        }
        let v = Vec::<f32>::try_from(t.to_kind(Kind::Float).flatten(0, -1))?;
        bytes.extend(v.iter().flat_map(|x| x.to_le_bytes()));
    }
    Ok(format!("{:016x}", unicalib_core::hash::fnv1a64(&bytes)))
}

fn err(path: &Path, reason: impl Into<String>) -> NetError {
    NetError::Checkpoint {
        path: path.into(),
        reason: reason.into(),
    }
}

/// What a weights file's `__meta__` holds: the stage networks' [`CheckpointMeta`], the
/// depth network's own. It carries the tensors' digest and may refuse what it describes.
pub trait Meta: Serialize + serde::de::DeserializeOwned + Clone {
    fn digest(&self) -> Option<&str>;
    fn with_digest(self, digest: String) -> Self;
    /// A reason to refuse a file whose metadata contradicts itself.
    fn contradiction(&self) -> Option<String> {
        None
    }
}

impl Meta for CheckpointMeta {
    fn digest(&self) -> Option<&str> {
        self.digest.as_deref()
    }
    fn with_digest(self, digest: String) -> Self {
        CheckpointMeta {
            digest: Some(digest),
            ..self
        }
    }
    fn contradiction(&self) -> Option<String> {
        (self.step > self.config.train.steps).then(|| {
            format!(
                "__meta__ says step {}, past its config's schedule of {} steps",
                self.step, self.config.train.steps
            )
        })
    }
}

/// Writes model (and optionally optimizer) state atomically.
pub fn save<M: Meta>(
    path: &Path,
    vs: &nn::VarStore,
    optim: Option<&AdamW>,
    meta: &M,
) -> Result<(), NetError> {
    let mut named: Vec<(String, Tensor)> = vs.variables().into_iter().collect();
    if let Some(o) = optim {
        named.extend(o.state());
    }
    // safetensors are written from host memory.
    let mut named: Vec<(String, Tensor)> = named
        .into_iter()
        .map(|(k, t)| (k, t.to_device(Device::Cpu)))
        .collect();
    named.sort_by(|a, b| a.0.cmp(&b.0));
    let meta = meta
        .clone()
        .with_digest(digest(&named).map_err(|e| err(path, e.to_string()))?);
    let json = serde_json::to_vec(&meta).map_err(|e| err(path, e.to_string()))?;
    named.push((META.into(), Tensor::from_slice(&json)));
    named.sort_by(|a, b| a.0.cmp(&b.0));
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| err(path, e.to_string()))?;
    }
    // safetensors by extension: keep it on the temporary name; a failed write leaves none.
    let tmp = path.with_extension("tmp.safetensors");
    let written = Tensor::write_safetensors(&named, &tmp)
        .map_err(|e| err(path, e.to_string()))
        .and_then(|_| std::fs::rename(&tmp, path).map_err(|e| err(path, e.to_string())));
    if written.is_err() {
        std::fs::remove_file(&tmp).ok();
    }
    written
}

/// Checks a safetensors file's layout before libtorch reads it
/// ([`unicalib_core::io::safetensors::check_layout`]), as a checkpoint error naming the file.
pub fn check_layout(path: &Path) -> Result<(), NetError> {
    unicalib_core::io::safetensors::check_layout(path).map_err(|e| match e {
        unicalib_core::IoError::Format { reason, .. } => err(path, reason),
        other => err(path, format!("not a readable safetensors file: {other}")),
    })
}

/// All tensors of a file, and its metadata.
pub fn read<M: Meta>(path: &Path) -> Result<(M, HashMap<String, Tensor>), NetError> {
    if !path.exists() {
        return Err(err(path, "no such file"));
    }
    check_layout(path)?;
    let tensors: HashMap<String, Tensor> = Tensor::read_safetensors(path)
        .map_err(|e| err(path, format!("not a readable safetensors file ({e})")))?
        .into_iter()
        .collect();
    let meta = tensors
        .get(META)
        .ok_or_else(|| err(path, "no __meta__ entry: not a unicalib checkpoint"))?;
    if meta.kind() != Kind::Uint8 {
        return Err(err(path, "__meta__ is not a byte string"));
    }
    let bytes: Vec<u8> =
        Vec::<u8>::try_from(meta).map_err(|e: tch::TchError| err(path, e.to_string()))?;
    let meta: M =
        serde_json::from_slice(&bytes).map_err(|e| err(path, format!("__meta__: {e}")))?;
    if let Some(why) = meta.contradiction() {
        return Err(err(path, why));
    }
    if let Some(want) = meta.digest() {
        let mut named: Vec<(String, Tensor)> = tensors
            .iter()
            .map(|(k, t)| (k.clone(), t.shallow_clone()))
            .collect();
        named.sort_by(|a, b| a.0.cmp(&b.0));
        let got = digest(&named).map_err(|e| err(path, e.to_string()))?;
        if got != want {
            return Err(err(
                path,
                format!("the tensors' digest is {got}, its __meta__ records {want}: the file is corrupted"),
            ));
        }
    }
    Ok((meta, tensors))
}

/// Copies the model variables strictly from `tensors`.
pub fn load_model(
    path: &Path,
    vs: &mut nn::VarStore,
    tensors: &HashMap<String, Tensor>,
) -> Result<(), NetError> {
    let vars = vs.variables();
    reject_missing(path, vars.keys().filter(|k| !tensors.contains_key(*k)))?;
    reject_unexpected(path, &vars, tensors)?;
    tch::no_grad(|| {
        for (name, mut dst) in vars {
            copy_checked(path, &name, &tensors[&name], &mut dst)?;
        }
        Ok(())
    })
}

fn reject_missing<'a>(
    path: &Path,
    missing: impl Iterator<Item = &'a String>,
) -> Result<(), NetError> {
    let mut missing: Vec<&String> = missing.collect();
    missing.sort();
    match missing.is_empty() {
        true => Ok(()),
        false => Err(err(path, format!("missing tensors: {missing:?}"))),
    }
}

/// Every tensor of the file but its metadata and optimizer state must be a model variable.
fn reject_unexpected(
    path: &Path,
    vars: &HashMap<String, Tensor>,
    tensors: &HashMap<String, Tensor>,
) -> Result<(), NetError> {
    let mut unexpected: Vec<&String> = tensors
        .keys()
        .filter(|k| *k != META && !k.starts_with("optim.") && !vars.contains_key(*k))
        .collect();
    unexpected.sort();
    match unexpected.is_empty() {
        true => Ok(()),
        false => Err(err(path, format!("unexpected tensors: {unexpected:?}"))),
    }
}

/// Copies one tensor into its variable; a shape or kind that differs, or a value that is not
/// finite, is an error.
fn copy_checked(path: &Path, name: &str, src: &Tensor, dst: &mut Tensor) -> Result<(), NetError> {
    if src.size() != dst.size() || src.kind() != dst.kind() {
        return Err(err(
            path,
            format!(
                "{name}: {:?} {:?} in the file, {:?} {:?} in the model",
                src.size(),
                src.kind(),
                dst.size(),
                dst.kind()
            ),
        ));
    }
    // A flipped bit or a run that diverged; caught here, it is not a NaN flow three passes on.
    if src.is_floating_point() {
        let bad = src
            .isfinite()
            .logical_not()
            .sum(Kind::Int64)
            .int64_value(&[]);
        if bad > 0 {
            return Err(err(
                path,
                format!("{name}: {bad} of {} values are not finite", src.numel()),
            ));
        }
    }
    dst.copy_(&src.to_device(dst.device()));
    Ok(())
}

/// The residual block a variable belongs to (`fnet.layer2.1.` of `fnet.layer2.1.conv1.weight`),
/// if it is in one.
fn block_prefix(name: &str) -> Option<String> {
    let parts: Vec<&str> = name.split('.').collect();
    let i = parts.windows(2).position(|w| {
        w[0].starts_with("layer") && !w[1].is_empty() && w[1].bytes().all(|b| b.is_ascii_digit())
    })?;
    Some(parts[..i + 2].join(".") + ".")
}

/// Copies the variables of a shallower network into a deeper one that grows from it
/// ([`NetConfig::grows_into`](super::config::NetConfig::grows_into)), keeping its function:
/// every tensor of the file must find its variable, the blocks the file has get their
/// residual scale at 1, the blocks it lacks keep their random weights behind a scale of 0
/// (so each new block is the identity until training moves its scale). Anything else
/// missing, or a shape that differs, is an error, as in [`load_model`].
pub fn load_grown(
    path: &Path,
    vs: &mut nn::VarStore,
    tensors: &HashMap<String, Tensor>,
) -> Result<(), NetError> {
    let vars = vs.variables();
    reject_unexpected(path, &vars, tensors)?;
    let in_file = |prefix: &str| tensors.keys().any(|k| k.starts_with(prefix));
    // What growing may leave out of the file: a block's scale (1 for a block the file has, 0
    // for a new one), and a new block's own weights, which keep their random values.
    let grown = |name: &str| -> Option<Option<f64>> {
        let block = block_prefix(name)?;
        match (name.ends_with(".scale"), in_file(&block)) {
            (true, has) => Some(Some(if has { 1.0 } else { 0.0 })),
            (false, false) => Some(None),
            (false, true) => None,
        }
    };
    reject_missing(
        path,
        (vars.keys()).filter(|k| !tensors.contains_key(*k) && grown(k).is_none()),
    )?;
    tch::no_grad(|| {
        for (name, mut dst) in vars {
            match (tensors.get(&name), grown(&name)) {
                (Some(src), _) => copy_checked(path, &name, src, &mut dst)?,
                (None, Some(Some(scale))) => {
                    let _ = dst.fill_(scale);
                }
                _ => {}
            }
        }
        Ok(())
    })
}

/// A trained network ready for inference.
pub struct LoadedNet {
    pub vs: nn::VarStore,
    pub net: UniCalibNet,
    pub meta: CheckpointMeta,
}

/// Builds the network from the file's own config and loads its weights strictly.
pub fn load_weights(path: &Path, device: Device) -> Result<LoadedNet, NetError> {
    let (meta, tensors) = read::<CheckpointMeta>(path)?;
    let (mut vs, net) = {
        let _generator = crate::torch_rng();
        let vs = nn::VarStore::new(device);
        let net = UniCalibNet::new(&vs.root(), &meta.config.model);
        (vs, net)
    };
    load_model(path, &mut vs, &tensors)?;
    Ok(LoadedNet { vs, net, meta })
}

impl LoadedNet {
    /// This network as a cascade stage, with the data config it was trained with.
    pub fn stage(&self) -> super::infer::Stage<'_> {
        super::infer::Stage {
            net: &self.net,
            data: &self.meta.config.data,
            loss: self.meta.config.train.loss,
        }
    }
}

/// The networks of a cascade (coarse first: [`super::infer::calibrate_frame`] runs network i
/// in pass i), loaded strictly. Each pass prepares its inputs with its own network's data
/// config (resolution, completion), all looking at the first network's window: a network that
/// cannot is an error here ([`super::infer::stage_views`]).
pub fn load_cascade(
    paths: &[std::path::PathBuf],
    device: Device,
) -> Result<Vec<LoadedNet>, NetError> {
    if paths.is_empty() {
        return Err(NetError::Cascade("no weights given".into()));
    }
    let nets = paths
        .iter()
        .map(|p| load_weights(p, device))
        .collect::<Result<Vec<_>, _>>()?;
    let stages: Vec<_> = nets.iter().map(LoadedNet::stage).collect();
    super::infer::stage_views(&stages).map_err(|e| match e {
        NetError::Cascade(m) => {
            let names: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
            NetError::Cascade(format!("{m} (weights: {})", names.join(", ")))
        }
        e => e,
    })?;
    Ok(nets)
}
