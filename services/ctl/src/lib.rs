//! `paulctl`, the command line of the PAUL rig, as a library.
//!
//! - [`alive`]: who is alive, from a liveliness subscriber; waits for
//!   services and refuses early when one a command needs is absent;
//! - [`up`]: `paulctl up`, the launcher plus liveliness and supervision;
//! - [`launcher`]: starts the rig's services as child processes, prefixes their
//!   logs, stops them together (`paulctl up`);
//! - [`status`]: which services are alive, per instance, from liveliness
//!   (`paulctl status`);
//! - [`sim`]: fault injection on the simulated rig (`paulctl sim`);
//! - [`calibrate`]: camera calibration from the cameras' images
//!   (`paulctl calibrate intrinsics|extrinsics`);
//! - [`dataset`]: generated datasets and dataset summaries (`paulctl dataset`);
//! - [`kinematics`]: `paulctl fk|ik|eval`, kinematics queries and validation;
//! - [`query`]: one JSON query to a service, errors made readable;
//! - [`valves`]: drive the valve bench by hand (`paulctl valves`);
//! - [`record`], [`campaign`], [`replay`]: recordings, campaigns and replay
//!   through the recorder; [`export`]: `paulctl dataset merge|export`;
//! - [`experiment`]: `paulctl experiment NAME`, the paper's experiments with reports;
//! - [`motion`]: `paulctl move|path|motion`, clients of the motion service,
//!   and the experiments' handle on it;
//! - [`report`]: experiment reports (PNG plots, CSV, `report.md`);
//! - [`router`]: `paulctl router`, the zenohd router's config, passwords and check.

pub mod alive;
pub mod calibrate;
pub mod campaign;
pub mod dataset;
pub mod experiment;
pub mod export;
pub mod kinematics;
pub mod launcher;
pub mod motion;
pub mod query;
pub mod record;
pub mod replay;
pub mod report;
pub mod router;
pub mod sim;
pub mod status;
pub mod up;
pub mod valves;
