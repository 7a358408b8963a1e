//! The valve gateway (DESIGN §6): owns the bench's serial port, enforces the
//! rig policy, and serves `<ns>/valves/command`, `<ns>/valves/state` and
//! `<ns>/valves/estop` over zenoh.
//!
//! - [`policy`]: the rig policy, plain and deterministic;
//! - [`request`]: request parsing with errors that name the field;
//! - [`hold`]: the hold on the valves (one driver at a time, a lease its
//!   holder renews), plain and deterministic;
//! - [`link`]: the wire protocol's host end as a state machine (handshake,
//!   stop-and-wait resends, heartbeats, completions);
//! - [`exec`]: runs requests over the link, one actuation at a time;
//! - [`driver`]: the serial thread (port, re-open with back-off, never 1200
//!   baud);
//! - [`state`]: the published state and replies;
//! - [`service`]: the zenoh side, [`run`].

pub mod driver;
pub mod exec;
pub mod hold;
pub mod link;
pub mod policy;
pub mod request;
pub mod service;
pub mod state;

pub use service::{run, summary, GatewayError, Overrides, Summary};
