//! Every multi-process test of the rig, one module per capability, in one
//! test binary: each binary links zenoh, OpenCV and the services' libraries,
//! so one binary instead of one per file saves a link (and its disk) each.
//! Run one module with `cargo test -p paul-integration --test system recorder`.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod bad_input;
mod dataset_cli;
mod deploy;
mod full_disk;
mod hold;
mod kinematics_cli;
mod layering;
mod motion;
mod moves;
mod multihost;
mod protocols;
mod recorder;
mod rig_up;
mod router;
mod schemas;
mod sim_and_valves;
mod sim_rig;
mod solver;
mod systemd_notify;
mod zenoh_modes;
