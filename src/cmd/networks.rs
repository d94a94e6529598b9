//! Loading a cascade for a command: the plan's weights, the manifest's checks, the camera
//! depth error override, and the names tables print.
use crate::args::camera_depth_error;
use anyhow::{Context, Result};
use std::path::PathBuf;
use tch::Device;
use unicalib_net::cascade::CascadePlan;
use unicalib_net::checkpoint::{load_cascade, LoadedNet};
use unicalib_net::infer::{InferOptions, TestViews};

/// Loads these weights as one cascade and says what each network is.
pub fn load_nets(weights: &[PathBuf], device: Device) -> Result<Vec<LoadedNet>> {
    let nets = load_cascade(weights, device).with_context(|| {
        let names: Vec<String> = weights.iter().map(|p| p.display().to_string()).collect();
        format!("loading the network weights {}", names.join(", "))
    })?;
    for (w, l) in weights.iter().zip(&nets) {
        eprintln!(
            "weights {}: config {:?}, trained {} steps ({:.1} min) on {}",
            w.display(),
            l.meta.config.name,
            l.meta.step,
            l.meta.train_seconds / 60.0,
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

/// What a table's label adds for `--camera-depth-error` (nothing without it).
pub fn depth_error_label(spec: Option<&str>) -> String {
    spec.map_or(String::new(), |m| format!(", camera depth error {m}"))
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
