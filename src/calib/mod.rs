//! The calibration pipeline around the network: perturbations and protocols, ground-truth
//! depth flow, PnP + RANSAC, metrics, and the oracle (ground-truth flow) self-test.
pub mod edges;
pub mod eval;
pub mod flow;
pub mod metrics;
pub mod oracle;
pub mod perturb;
pub mod pnp;
