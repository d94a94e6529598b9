//! The cascade as data: which trained networks run, coarse first, for how many passes and with
//! which test-time views. The default is `weights/cascade.toml` ([`BUNDLED_MANIFEST`]); flags
//! compose other cascades from weight files ([`CascadePlan::choose`]).
use crate::checkpoint::LoadedNet;
use crate::error::NetError;
use crate::infer::{stage_views, TestViews};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use unicalib_core::error::IoError;

/// The default cascade's manifest, repository-relative ([`unicalib_core::bundled`] finds it).
pub const BUNDLED_MANIFEST: &str = "weights/cascade.toml";

/// A cascade manifest (`cascade.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CascadeManifest {
    /// Network + PnP passes; pass i runs stage i, the last stage again past the end.
    pub passes: usize,
    /// Test-time views of the last `view_passes` passes.
    #[serde(default)]
    pub views: TestViews,
    #[serde(default)]
    pub view_passes: usize,
    /// The stages, coarse first.
    pub stage: Vec<StageEntry>,
}

/// One stage of a manifest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StageEntry {
    /// The weights file, relative to the manifest's folder.
    pub weights: PathBuf,
    /// The window the stage looks at, full-resolution pixels (checked when loaded).
    pub window: Option<[u32; 2]>,
    /// The factor the stage downscales the image by (checked when loaded).
    pub downscale: Option<u32>,
}

impl CascadeManifest {
    pub fn parse(text: &str, origin: &str) -> Result<CascadeManifest, NetError> {
        let bad = |reason: String| NetError::Config {
            origin: origin.into(),
            reason,
        };
        let m: CascadeManifest = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        if m.stage.is_empty() {
            return Err(bad("a cascade needs at least one [[stage]]".into()));
        }
        if m.passes == 0 {
            return Err(bad("passes must be at least 1".into()));
        }
        if m.view_passes > m.passes.max(m.stage.len()) {
            return Err(bad(format!(
                "view_passes {} is more than the {} passes",
                m.view_passes,
                m.passes.max(m.stage.len())
            )));
        }
        Ok(m)
    }

    /// Reads a manifest file; its stages' weights resolve against its folder.
    pub fn load(path: &Path) -> Result<(CascadeManifest, Vec<PathBuf>), NetError> {
        let text = std::fs::read_to_string(path).map_err(|e| IoError::io(path, e))?;
        let m = CascadeManifest::parse(&text, &path.display().to_string())?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let paths = m.stage.iter().map(|s| dir.join(&s.weights)).collect();
        Ok((m, paths))
    }

    /// The bundled default cascade, found wherever the binary runs; a missing weights file is
    /// an error, not a shorter cascade.
    pub fn bundled() -> Result<(CascadeManifest, Vec<PathBuf>), NetError> {
        let path = unicalib_core::bundled::locate(BUNDLED_MANIFEST)
            .map_err(|e| NetError::Cascade(e.to_string()))?;
        let (m, paths) = CascadeManifest::load(&path)?;
        for p in &paths {
            if !p.is_file() {
                return Err(NetError::Cascade(format!(
                    "{} names {}, which is missing",
                    path.display(),
                    p.display()
                )));
            }
        }
        Ok((m, paths))
    }

    /// Checks that loaded networks are the stages this manifest describes: each stage's window
    /// and downscale, where given, are what its stored config makes of them.
    pub fn check_loaded(&self, nets: &[LoadedNet]) -> Result<(), NetError> {
        if nets.len() != self.stage.len() {
            return Err(NetError::Cascade(format!(
                "the manifest has {} stages, {} networks were loaded",
                self.stage.len(),
                nets.len()
            )));
        }
        let stages: Vec<_> = nets.iter().map(LoadedNet::stage).collect();
        let views = stage_views(&stages)?;
        for (i, (entry, d)) in self.stage.iter().zip(&views).enumerate() {
            let k = d.downscale;
            let window = [d.crop_width * k, d.crop_height * k];
            if entry.window.is_some_and(|w| w != window) || entry.downscale.is_some_and(|e| e != k)
            {
                return Err(NetError::Cascade(format!(
                    "stage {} ({}) looks at a {}x{} window at 1/{k}, the manifest says {:?} at 1/{:?}",
                    i + 1,
                    entry.weights.display(),
                    window[0],
                    window[1],
                    entry.window,
                    entry.downscale
                )));
            }
        }
        Ok(())
    }
}

/// The cascade a command runs: the weights, coarse first, and the pass and view defaults that
/// go with them (flags may override passes and views).
#[derive(Clone, Debug, PartialEq)]
pub struct CascadePlan {
    pub weights: Vec<PathBuf>,
    pub passes: usize,
    pub views: TestViews,
    pub view_passes: usize,
    /// The bundled manifest, when the plan is the whole default cascade (for its checks).
    pub manifest: Option<CascadeManifest>,
}

impl CascadePlan {
    /// From `--weights` (the first network; default: the bundled first stage),
    /// `--refine-weights` (the networks after it; default with no `--weights`: the bundled
    /// later stages) and `--no-refine` (the first network alone). Only the whole bundled
    /// cascade takes the manifest's passes and views; any other runs one pass per network in
    /// the trained window.
    pub fn choose(
        weights: Option<&Path>,
        refine: &[PathBuf],
        no_refine: bool,
    ) -> Result<CascadePlan, NetError> {
        // One pass per network (the pass loop runs at least one per network).
        let single = |weights: Vec<PathBuf>| CascadePlan {
            passes: 1,
            weights,
            views: TestViews::Centre,
            view_passes: 0,
            manifest: None,
        };
        if let Some(w) = weights {
            let mut all = vec![w.to_path_buf()];
            if !no_refine {
                all.extend(refine.iter().cloned());
            }
            return Ok(single(all));
        }
        let (m, paths) = CascadeManifest::bundled()?;
        if no_refine {
            return Ok(single(vec![paths[0].clone()]));
        }
        if !refine.is_empty() {
            let mut all = vec![paths[0].clone()];
            all.extend(refine.iter().cloned());
            return Ok(single(all));
        }
        Ok(CascadePlan {
            weights: paths,
            passes: m.passes,
            views: m.views,
            view_passes: m.view_passes,
            manifest: Some(m),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(s: &str) -> PathBuf {
        PathBuf::from(s)
    }

    #[test]
    fn flags_compose_a_cascade_and_only_the_bundled_one_takes_the_manifests_passes() {
        let (m, bundled) = CascadeManifest::bundled().unwrap();
        let all = CascadePlan::choose(None, &[], false).unwrap();
        assert_eq!(all.weights, bundled);
        assert_eq!(
            (all.passes, all.views, all.view_passes),
            (m.passes, m.views, m.view_passes)
        );
        let a = CascadePlan::choose(Some(&p("a")), &[], false).unwrap();
        assert_eq!((a.weights, a.passes), (vec![p("a")], 1));
        let abc = CascadePlan::choose(Some(&p("a")), &[p("b"), p("c")], false).unwrap();
        assert_eq!((abc.weights, abc.passes), (vec![p("a"), p("b"), p("c")], 1));
        let b = CascadePlan::choose(None, &[p("b")], false).unwrap();
        assert_eq!(b.weights, vec![bundled[0].clone(), p("b")]);
        let first = CascadePlan::choose(None, &[p("b")], true).unwrap();
        assert_eq!((first.weights, first.passes), (vec![bundled[0].clone()], 1));
        assert!(all.manifest.is_some() && b.manifest.is_none());
    }

    #[test]
    fn a_manifest_without_stages_or_with_too_many_view_passes_is_refused() {
        let e = CascadeManifest::parse("passes = 2\nstage = []\n", "m").unwrap_err();
        assert!(e.to_string().contains("at least one"), "{e}");
        let text = "passes = 1\nview_passes = 3\n[[stage]]\nweights = \"a\"\n";
        let e = CascadeManifest::parse(text, "m").unwrap_err();
        assert!(e.to_string().contains("view_passes"), "{e}");
        let text = "passes = 1\nstages = 3\n";
        assert!(CascadeManifest::parse(text, "m").is_err());
    }
}
