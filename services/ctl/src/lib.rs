//! `paulctl`, the command line of the PAUL rig, as a library.
//!
//! - [`cli`]: the command line's grammar (every command, flag and help text);
//! - [`up`]: `paulctl up`, the launcher plus liveliness and supervision;
//! - [`launcher`]: starts the rig's services as child processes, prefixes their
//!   logs, stops them together (`paulctl up`);
//! - [`sim`]: fault injection on the simulated rig (`paulctl sim`);
//! - [`calibrate`]: camera calibration from the cameras' images
//!   (`paulctl calibrate intrinsics|extrinsics`);
//! - [`dataset`]: generated datasets and dataset summaries (`paulctl dataset`);
//! - [`kinematics`]: `paulctl fk|ik|eval`, kinematics queries and validation;
//! - [`valves`]: drive the valve bench by hand (`paulctl valves`);
//! - [`record`], [`campaign`], [`replay`]: recordings, campaigns and replay
//!   through the recorder; [`export`]: `paulctl dataset merge|export`;
//! - [`motion`]: `paulctl move|path|motion`, clients of the motion service;
//! - [`router`]: `paulctl router`, the zenohd router's config, passwords and check.

pub mod calibrate;
pub mod campaign;
pub mod cli;
pub mod dataset;
pub mod export;
pub mod kinematics;
pub mod launcher;
pub mod motion;
pub mod record;
pub mod replay;
pub mod router;
pub mod sim;
pub mod up;
pub mod valves;
