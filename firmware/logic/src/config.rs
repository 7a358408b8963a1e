//! Controller configuration and its validation.

use paul_protocol::{Limits, LimitsError, Version, MAX_CHANNELS};

/// How a [`crate::Controller`] starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Config {
    /// Channels the bench drives, 1 to 12 (PAUL uses 9). Commands for higher
    /// channels are refused and their outputs stay `Hold`.
    pub channels: u8,
    /// Limits at boot; the host may change them with `SetLimits`.
    pub limits: Limits,
    /// Reported in `HelloReply`.
    pub firmware: Version,
    /// A `State` report every this many ms; 0 for none (only on request).
    pub state_period_ms: u16,
    /// Assume every bladder is at its budget at boot (the bench may have
    /// reset while they were inflated). All channels exhaust from boot, so
    /// the estimate reaches 0 after `budget × deflation factor` ms. Leave this
    /// on for real hardware; an emulator that starts with empty bladders may
    /// turn it off.
    pub assume_full_at_boot: bool,
    /// The value of the caller's millisecond clock at construction.
    pub start_ms: u32,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            channels: paul_protocol::paul::CHANNELS as u8,
            limits: Limits::default(),
            firmware: Version {
                major: 0,
                minor: 1,
                patch: 0,
            },
            state_period_ms: 100,
            assume_full_at_boot: true,
            start_ms: 0,
        }
    }
}

/// Why a [`Config`] was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ConfigError {
    #[error("channel count must be 1 to {MAX_CHANNELS}, got {0}")]
    Channels(u8),
    #[error("invalid limits: {0}")]
    Limits(#[from] LimitsError),
}

impl Config {
    /// Checks the channel count and the limits.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.channels == 0 || usize::from(self.channels) > MAX_CHANNELS {
            return Err(ConfigError::Channels(self.channels));
        }
        self.limits.validate()?;
        Ok(())
    }
}
