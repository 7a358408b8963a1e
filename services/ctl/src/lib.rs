//! `paulctl`, the command line of the PAUL rig, as a library.
//!
//! - [`launcher`]: starts the rig's services as child processes, prefixes their
//!   logs, stops them together (`paulctl up`);
//! - [`status`]: which services are alive, per instance, from liveliness
//!   (`paulctl status`);
//! - [`sim`]: fault injection on the simulated rig (`paulctl sim`);
//! - [`dataset`]: generated datasets and dataset summaries (`paulctl dataset`);
//! - [`query`]: one JSON query to a service, errors made readable;
//! - [`valves`]: drive the valve bench by hand (`paulctl valves`).

pub mod dataset;
pub mod launcher;
pub mod query;
pub mod sim;
pub mod status;
pub mod valves;
