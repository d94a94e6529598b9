//! # unicalib-calib
//!
//! Calibration without the network: the depth maps both sensors become ([`depth`]:
//! projection, IP-Basic completion, camera depth emulation, motion compensation), the
//! perturbations and protocols ([`perturb`], [`eval`]), ground-truth depth flow ([`flow`]) and
//! the oracle flow source ([`oracle`]), flow to 2D-3D matches and PnP + RANSAC ([`pnp`]), the
//! depth-edge refinement ([`edges`]) and the ground's tilt it can also hold ([`ground`]), error metrics ([`metrics`]), overlays ([`overlay`]) and
//! plots ([`plot`]), and the pipeline's benchmark ([`bench`]).
//!
//! It depends on `unicalib-core` only: it runs on real recordings without the simulator, and
//! never links libtorch (the network is `unicalib-net`). Conventions: `unicalib_core`'s crate
//! doc.
pub mod bench;
pub mod confidence;
pub mod depth;
pub mod edges;
pub mod eval;
pub mod extrinsic;
pub mod flow;
pub mod frame;
pub mod ground;
pub mod metrics;
pub mod oracle;
pub mod overlay;
pub mod perturb;
pub mod pipeline;
pub mod plot;
pub mod pnp;
pub mod sample;
pub mod track;
