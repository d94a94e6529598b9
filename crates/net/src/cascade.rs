//! The cascade as data: which trained networks run, coarse first, for how many passes, with
//! which test-time views and how they read the camera depth. The default is
//! `weights/cascade.toml` ([`BUNDLED_MANIFEST`]); flags compose other cascades from weight files
//! ([`CascadePlan::choose`]).
use crate::checkpoint::LoadedNet;
use crate::error::NetError;
use crate::infer::{stage_views, TestViews};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use unicalib_calib::edges::EdgeRefineParams;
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
    /// Whether the camera depth's boundaries move onto the image's silhouettes before the
    /// networks read it (`unicalib_calib::depth::guided`), as the cascade was chosen with.
    #[serde(default)]
    pub guided_boundaries: bool,
    /// The edge step's preset (`EdgeRefineParams::preset`: `default`, `realistic`) the
    /// cascade was chosen with; `default` when absent.
    #[serde(default)]
    pub edge_params: Option<String>,
    /// The first this many passes correct the rotation only
    /// (`PipelineOptions::rotation_only_passes`: a coarse stage's translation can be worse than
    /// the initial guess's); 0 when absent.
    #[serde(default)]
    pub rotation_only_passes: usize,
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
        if let Some(name) = &m.edge_params {
            if EdgeRefineParams::preset(name).is_none() {
                return Err(bad(format!(
                    "edge_params {name:?} is not a preset (default, realistic)"
                )));
            }
        }
        if m.rotation_only_passes >= m.passes.max(m.stage.len()) {
            return Err(bad(format!(
                "rotation_only_passes {} leaves none of the {} passes to correct the translation",
                m.rotation_only_passes,
                m.passes.max(m.stage.len())
            )));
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

    /// The bundled default cascade, found wherever the binary runs.
    pub fn bundled() -> Result<(CascadeManifest, Vec<PathBuf>), NetError> {
        let path = unicalib_core::bundled::locate(BUNDLED_MANIFEST)
            .map_err(|e| NetError::Cascade(e.to_string()))?;
        CascadeManifest::load_checked(&path)
    }

    /// [`CascadeManifest::load`], and every weights file it names is there: a missing one is
    /// an error, not a shorter cascade.
    pub fn load_checked(path: &Path) -> Result<(CascadeManifest, Vec<PathBuf>), NetError> {
        let (m, paths) = CascadeManifest::load(path)?;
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

    /// The edge step's settings the manifest names.
    pub fn edge_refine(&self) -> EdgeRefineParams {
        self.edge_params
            .as_deref()
            .and_then(EdgeRefineParams::preset)
            .unwrap_or_default()
    }
}

/// The cascade a command runs: the weights, coarse first, and the pass, view and camera-depth
/// defaults that go with them (flags may override each).
#[derive(Clone, Debug, PartialEq)]
pub struct CascadePlan {
    pub weights: Vec<PathBuf>,
    pub passes: usize,
    pub views: TestViews,
    pub view_passes: usize,
    /// Whether the camera depth's boundaries are image-guided by default.
    pub guided_boundaries: bool,
    /// The edge step's default settings.
    pub edge_refine: EdgeRefineParams,
    /// The first passes that correct the rotation only (a manifest's whole cascade; 0 for
    /// others).
    pub rotation_only_passes: usize,
    /// The manifest, when the plan is a manifest's whole cascade (for its checks).
    pub manifest: Option<CascadeManifest>,
}

impl CascadePlan {
    /// From `--cascade` (a manifest in place of the bundled one), `--weights` (the first
    /// network; default: the manifest's first stage),
    /// `--refine-weights` (the networks after it; default with no `--weights`: the bundled
    /// later stages) and `--no-refine` (the first network alone). Only a manifest's whole
    /// cascade takes its passes and views; any other runs one pass per network in the trained
    /// window. A cascade that starts with a manifest's first stage reads the camera depth as
    /// the manifest says (guidance, edge step); one from `--weights` with the defaults (no
    /// guidance, the default edge step).
    pub fn choose(
        manifest: Option<&Path>,
        weights: Option<&Path>,
        refine: &[PathBuf],
        no_refine: bool,
    ) -> Result<CascadePlan, NetError> {
        // One pass per network (the pass loop runs at least one per network).
        let single = |weights: Vec<PathBuf>, m: Option<&CascadeManifest>| CascadePlan {
            passes: 1,
            weights,
            views: TestViews::Centre,
            view_passes: 0,
            guided_boundaries: m.is_some_and(|m| m.guided_boundaries),
            edge_refine: m.map(CascadeManifest::edge_refine).unwrap_or_default(),
            rotation_only_passes: 0,
            manifest: None,
        };
        if let (Some(m), Some(w)) = (manifest, weights) {
            return Err(NetError::Cascade(format!(
                "the manifest {} and the first network's weights {} name two cascades",
                m.display(),
                w.display()
            )));
        }
        if let Some(w) = weights {
            let mut all = vec![w.to_path_buf()];
            if !no_refine {
                all.extend(refine.iter().cloned());
            }
            return Ok(single(all, None));
        }
        let (m, paths) = match manifest {
            Some(path) => CascadeManifest::load_checked(path)?,
            None => CascadeManifest::bundled()?,
        };
        if no_refine {
            return Ok(single(vec![paths[0].clone()], Some(&m)));
        }
        if !refine.is_empty() {
            let mut all = vec![paths[0].clone()];
            all.extend(refine.iter().cloned());
            return Ok(single(all, Some(&m)));
        }
        Ok(CascadePlan {
            weights: paths,
            passes: m.passes,
            views: m.views,
            view_passes: m.view_passes,
            guided_boundaries: m.guided_boundaries,
            edge_refine: m.edge_refine(),
            rotation_only_passes: m.rotation_only_passes,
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
        let all = CascadePlan::choose(None, None, &[], false).unwrap();
        assert_eq!(all.weights, bundled);
        assert_eq!(
            (all.passes, all.views, all.view_passes),
            (m.passes, m.views, m.view_passes)
        );
        let a = CascadePlan::choose(None, Some(&p("a")), &[], false).unwrap();
        assert_eq!((a.weights, a.passes), (vec![p("a")], 1));
        let abc = CascadePlan::choose(None, Some(&p("a")), &[p("b"), p("c")], false).unwrap();
        assert_eq!(
            (&abc.weights, abc.passes),
            (&vec![p("a"), p("b"), p("c")], 1)
        );
        let b = CascadePlan::choose(None, None, &[p("b")], false).unwrap();
        assert_eq!(b.weights, vec![bundled[0].clone(), p("b")]);
        let first = CascadePlan::choose(None, None, &[p("b")], true).unwrap();
        assert_eq!(
            (&first.weights, first.passes),
            (&vec![bundled[0].clone()], 1)
        );
        assert!(all.manifest.is_some() && b.manifest.is_none());
        // The bundled first stage reads the depth as the manifest says; other weights do not.
        let depth = |p: &CascadePlan| (p.guided_boundaries, p.edge_refine);
        assert_eq!(depth(&all), (m.guided_boundaries, m.edge_refine()));
        assert_eq!(depth(&first), depth(&all));
        assert_eq!(depth(&abc), (false, EdgeRefineParams::DEFAULT));
        // Only the manifest's whole cascade starts with rotation-only passes.
        assert_eq!(all.rotation_only_passes, m.rotation_only_passes);
        assert!(m.rotation_only_passes > 0);
        assert_eq!(
            (first.rotation_only_passes, abc.rotation_only_passes),
            (0, 0)
        );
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
        let text = "passes = 1\nedge_params = \"wide\"\n[[stage]]\nweights = \"a\"\n";
        let e = CascadeManifest::parse(text, "m").unwrap_err();
        assert!(e.to_string().contains("not a preset"), "{e}");
        let text = "passes = 1\nedge_params = \"realistic\"\nguided_boundaries = true\n[[stage]]\nweights = \"a\"\n";
        let m = CascadeManifest::parse(text, "m").unwrap();
        assert_eq!(
            (m.guided_boundaries, m.edge_refine()),
            (true, EdgeRefineParams::REALISTIC)
        );
        // Some pass must correct the translation.
        let two = "[[stage]]\nweights = \"a\"\n[[stage]]\nweights = \"b\"\n";
        let m =
            CascadeManifest::parse(&format!("passes = 2\nrotation_only_passes = 1\n{two}"), "m");
        assert_eq!(m.unwrap().rotation_only_passes, 1);
        let e =
            CascadeManifest::parse(&format!("passes = 2\nrotation_only_passes = 2\n{two}"), "m");
        assert!(e.unwrap_err().to_string().contains("rotation_only_passes"));
    }
}
