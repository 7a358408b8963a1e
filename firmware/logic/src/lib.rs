//! The valve-bench controller as a pure, `no_std`, allocation-free state
//! machine, shared by the Arduino Due firmware and the host emulator.
//!
//! [`Controller`] takes host frames (or raw bytes), a millisecond tick and the
//! e-stop input; it gives valve modes per channel, LED duties and frames to
//! send. It enforces the bench's safety rules by itself:
//!
//! - at most one channel inflates at a time; further inflations wait in a
//!   queue (16 commands) and start, in order, as soon as the previous ends;
//! - a fill estimate per channel in ms-eq rises 1 per ms of inflation and
//!   falls `1/deflation factor` per ms of exhaust, never below 0;
//! - an inflation that could take a channel past its budget is refused
//!   (`Nak(BudgetExceeded)` and a `Fault(BudgetRefused)`), and budgets are
//!   never above 1500 ms-eq;
//! - no valid host frame for the heartbeat timeout (150 ms by default), the
//!   e-stop input, or a host `EStop` vent every channel and latch a fault;
//!   while latched nothing runs; `Rearm` clears the latch;
//! - a timed command of `d` ms holds its valves for exactly `d` ticks, then
//!   `Hold`, and reports a `Completion`.
//!
//! ```
//! use paul_logic::{Config, Controller};
//! use paul_protocol::{encode, ChannelMode, HostMsg, MAX_ENCODED_LEN};
//!
//! let config = Config { assume_full_at_boot: false, ..Config::default() };
//! let mut bench = Controller::new(config).unwrap();
//! let mut buf = [0u8; MAX_ENCODED_LEN];
//! let cmd = HostMsg::TimedCommand { channel: 2, mode: ChannelMode::Inflate, duration_ms: 3 };
//! let n = encode(&cmd, 1, &mut buf).unwrap();
//! bench.on_bytes(&buf[..n], 0);
//! assert_eq!(bench.outputs()[2], ChannelMode::Inflate);
//! for t in 1..=3 {
//!     bench.tick(t);
//! }
//! assert_eq!(bench.outputs()[2], ChannelMode::Hold);
//! while let Some(n) = bench.poll_transmit(&mut buf) {
//!     // write buf[..n] to the serial port
//! #   assert!(n > 0);
//! }
//! ```
#![cfg_attr(not(test), no_std)]

mod config;
mod controller;
mod fill;
mod fixed;
mod host;
mod run;
mod seq;

#[cfg(test)]
mod tests;

pub use config::{Config, ConfigError};
pub use controller::{Controller, COMMAND_QUEUE_LEN, TX_QUEUE_LEN};
