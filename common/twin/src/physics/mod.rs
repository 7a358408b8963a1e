//! Physics of the simulated PAUL arm (DESIGN §5): valve modes drive air into
//! bladders ([`bladder`]), fill elongates chambers through a play operator
//! ([`chamber`]), chamber lengths give piecewise-constant-curvature segments
//! (`paul_common::backbone`), gravity and a lightly damped second-order response settle
//! the arm ([`dynamics`]), and [`arm`] ties them together behind [`Arm`].
//!
//! Units: lengths mm, masses g, air in ms-equivalents (the fill one lone
//! bladder gets from inflating that many ms at line pressure), time s unless
//! a name says `_ms`.

pub mod arm;
pub mod bladder;
pub mod chamber;
pub mod dynamics;

pub use arm::{Arm, ArmError, Fault, SegmentState};
/// What one valve channel does: inflate, hold or exhaust (the bench
/// protocol's type, the one such enum in the project).
pub use paul_common::msg::ChannelMode;
