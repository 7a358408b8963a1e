//! The valve gateway (DESIGN §6): owns the bench's serial port, enforces the
//! rig policy, and serves `<ns>/valves/command`, `<ns>/valves/state` and
//! `<ns>/valves/estop` over zenoh.
//!
//! - [`policy`]: the rig policy, plain and deterministic;
//! - [`request`]: request parsing with errors that name the field;

pub mod policy;
pub mod request;
