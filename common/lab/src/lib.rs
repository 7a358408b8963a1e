//! The lab: the paper's section 5 experiments on whichever rig a config
//! names, and their reports, over the rig's public zenoh keys only (the
//! motion service, the solver, the recorder, the valves), so `paulctl
//! experiment` and a lab's own program run them alike. They move the arm
//! through [`paul_common::motion`], the client's handle on the motion service.
//!
//! - [`experiment`]: the experiments, each writing a report folder;
//! - [`report`]: experiment reports (PNG plots in the paper's style, CSV,
//!   `report.md`).

pub mod experiment;
pub mod report;
