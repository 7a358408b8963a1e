//! The rig as a client drives it over zenoh, shared by every process that
//! moves the arm (the recorder's campaigns, the motion service):
//!
//! - [`rig`]: the valve gateway (set, vent, re-arm), the pose stream, the
//!   rig's clock and the solver's suggestions, waiting for what is absent;
//! - [`settle`]: deciding from the pose stream that the arm has settled;
//! - [`times`]: random time vectors under the paper's rules;
//! - [`held`]: whether the bench held the times a pose was measured at;
//! - [`hold`]: the valves' hold from the holder's side (one driver at a
//!   time): [`Hold::take`] takes the gateway's lease, renews it in a task of
//!   its own, and gives it back on [`Hold::release`] or when dropped.
//!
//! [`settle`], [`times`] and [`held`] are plain and synchronous, unit-tested
//! without zenoh.

pub mod held;
pub mod hold;
pub mod rig;
pub mod settle;
pub mod times;

pub use hold::{Hold, HoldError};
pub use rig::{Abort, Rig};
