//! Loading a cascade for a command: the plan's weights, the manifest's checks, the camera
//! depth error override, and the names tables print.
use crate::args::{camera_depth_error, CascadeArgs, FlowArgs, FlowChoice, RefineArgs};
use anyhow::{Context, Result};
use std::path::PathBuf;
use tch::Device;
use unicalib_calib::depth::guided::GuidedBoundaries;
use unicalib_calib::oracle::OracleFlow;
use unicalib_calib::pipeline::{FlowSource, PipelineOptions};
use unicalib_net::cascade::CascadePlan;
use unicalib_net::checkpoint::{load_cascade, LoadedNet};
use unicalib_net::infer::{CascadeFlow, InferOptions, Stage, TestViews};

/// A loaded cascade with the options it runs with.
pub struct Networks {
    pub plan: CascadePlan,
    pub loaded: Vec<LoadedNet>,
    pub filter: InferOptions,
    pub device: Device,
}

impl Networks {
    /// The cascade the flags name, loaded ([`load_plan`]).
    pub fn load(c: &CascadeArgs, refine: &RefineArgs, depth_error: Option<&str>) -> Result<Self> {
        let (plan, device) = (c.plan()?, c.device()?);
        let filter = c.infer_options(&plan, refine)?;
        let loaded = load_plan(&plan, device, depth_error)?;
        Ok(Networks {
            plan,
            loaded,
            filter,
            device,
        })
    }

    pub fn stages(&self) -> Vec<Stage<'_>> {
        self.loaded.iter().map(|l| l.stage()).collect()
    }
}

/// The networks when the flags ask for the model flow (None: the oracle).
pub fn networks_for(flow: &FlowArgs, depth_error: Option<&str>) -> Result<Option<Networks>> {
    match flow.source() {
        FlowChoice::Model => Ok(Some(Networks::load(
            &flow.cascade,
            &flow.refine,
            depth_error,
        )?)),
        FlowChoice::Oracle => Ok(None),
    }
}

/// The image-guided boundaries the flags ask for or, where they say nothing, the cascade
/// reads its depth with (none for the oracle flow).
pub fn guided_for(
    refine: &RefineArgs,
    nets: Option<&Networks>,
) -> Result<Option<GuidedBoundaries>> {
    refine.guided(nets.is_some_and(|n| n.plan.guided_boundaries))
}

/// The flow source and the pipeline options a command calibrates with: the cascade when
/// `nets` is loaded (with its `stages`), else the oracle with the flags' noise, passes, edge
/// step and motion compensation.
pub fn flow_source<'a>(
    flow: &FlowArgs,
    nets: Option<&'a Networks>,
    stages: &'a [Stage<'a>],
) -> Result<(Box<dyn FlowSource + 'a>, PipelineOptions)> {
    Ok(match nets {
        Some(n) => (
            Box::new(CascadeFlow::new(stages, &n.filter, n.device)?),
            n.filter.pipeline(),
        ),
        None => (
            Box::new(OracleFlow::new(flow.noise()?)),
            flow.oracle_options()?,
        ),
    })
}

/// Loads these weights as one cascade and says what each network is.
pub fn load_nets(weights: &[PathBuf], device: Device) -> Result<Vec<LoadedNet>> {
    let nets = load_cascade(weights, device).with_context(|| {
        let names: Vec<String> = weights.iter().map(|p| p.display().to_string()).collect();
        format!("loading the network weights {}", names.join(", "))
    })?;
    for (w, l) in weights.iter().zip(&nets) {
        // The time of weights trained since it moved out of the file is in their run folder.
        let seconds = (l.meta.train_seconds).or_else(|| {
            let run = w.parent()?;
            unicalib_net::train::read_time(run, l.meta.step)
        });
        let time = seconds.map_or(String::new(), |s| format!(" ({:.1} min)", s / 60.0));
        eprintln!(
            "weights {}: config {:?}, trained {} steps{time} on {}",
            w.display(),
            l.meta.config.name,
            l.meta.step,
            l.meta.data
        );
    }
    Ok(nets)
}

/// Loads the plan's cascade (checked against its manifest, where it has one) with every stage
/// emulating the camera depth by `--camera-depth-error` `spec` (None: each network's own
/// model, the one it was trained with). The spec is checked before the (slower) loading.
pub fn load_plan(plan: &CascadePlan, device: Device, spec: Option<&str>) -> Result<Vec<LoadedNet>> {
    let model = spec.map(camera_depth_error).transpose()?;
    let mut nets = load_nets(&plan.weights, device)?;
    if let Some(m) = &plan.manifest {
        m.check_loaded(&nets)?;
    }
    if let Some(m) = model {
        for l in &mut nets {
            l.meta.config.data.mono_depth = m.clone();
        }
    }
    Ok(nets)
}

/// The cascade's stage names, coarse first.
pub fn cascade_name(nets: &[LoadedNet]) -> String {
    let names: Vec<&str> = nets.iter().map(|l| l.meta.config.name.as_str()).collect();
    names.join(" + ")
}

/// What a table's label adds for test-time views other than the trained window.
pub fn views_label(o: &InferOptions) -> String {
    match (o.views, o.view_passes) {
        (TestViews::Centre, _) | (_, 0) => String::new(),
        (v, n) if n >= o.passes => format!(", views {v}"),
        (v, 1) => format!(", views {v} in the last pass"),
        (v, n) => format!(", views {v} in the last {n} passes"),
    }
}

/// What a table's label adds for `--camera-depth-error` or `--camera-depth learned`
/// (nothing without them).
pub fn depth_error_label(spec: Option<&str>, learned: bool) -> String {
    match (spec, learned) {
        (_, true) => ", learned camera depth".into(),
        (Some(m), false) => format!(", camera depth error {m}"),
        (None, false) => String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_label_names_the_views_of_the_last_passes() {
        let o = |views, view_passes| InferOptions {
            passes: 7,
            views,
            view_passes,
            ..Default::default()
        };
        assert_eq!(
            views_label(&o(TestViews::Sides, 1)),
            ", views sides in the last pass"
        );
        assert_eq!(
            views_label(&o(TestViews::Flip, 3)),
            ", views flip in the last 3 passes"
        );
        assert_eq!(
            views_label(&o(TestViews::SidesFlip, 7)),
            ", views sides-flip"
        );
        assert_eq!(views_label(&o(TestViews::Centre, 7)), "");
    }
}
