//! Plain value types shared by host and bench messages: valve modes, fill
//! estimates, limits, fault codes, refusal reasons and command outcomes.

use crate::{ERASE_BAUD, MAX_CHANNELS};

/// What one channel's valve pair does. Each channel is a 2/2 valve (air in)
/// in series with a 3/2 valve (to the bladder or to atmosphere).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(rename_all = "snake_case")
)]
#[cfg_attr(feature = "schema", derive(schemars::JsonSchema))]
pub enum ChannelMode {
    /// Both valves closed: the bladder keeps its air. The state after a
    /// timed command ends.
    #[default]
    Hold,
    /// Supply open into the bladder: it fills.
    Inflate,
    /// Bladder open to atmosphere: it empties (slower than it fills).
    Exhaust,
}

impl ChannelMode {
    /// Wire value: 0 hold, 1 inflate, 2 exhaust.
    pub const fn to_wire(self) -> u8 {
        match self {
            ChannelMode::Hold => 0,
            ChannelMode::Inflate => 1,
            ChannelMode::Exhaust => 2,
        }
    }

    /// The JSON spelling: `hold`, `inflate`, `exhaust`.
    pub const fn as_str(self) -> &'static str {
        match self {
            ChannelMode::Hold => "hold",
            ChannelMode::Inflate => "inflate",
            ChannelMode::Exhaust => "exhaust",
        }
    }

    /// Parses a wire value; `None` for anything but 0, 1, 2.
    pub const fn from_wire(v: u8) -> Option<Self> {
        match v {
            0 => Some(ChannelMode::Hold),
            1 => Some(ChannelMode::Inflate),
            2 => Some(ChannelMode::Exhaust),
            _ => None,
        }
    }
}

/// A software version, `major.minor.patch`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Version {
    pub major: u8,
    pub minor: u8,
    pub patch: u8,
}

/// A fill estimate in tenths of a millisecond-equivalent (ms-eq): 1 ms-eq is
/// the air one millisecond of inflation puts into a bladder. `Fill(10000)` is
/// 1000.0 ms-eq. The bench rounds up when it reports, so the value is never
/// below its internal estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Default, Hash)]
pub struct Fill(pub u16);

impl Fill {
    /// Zero fill.
    pub const ZERO: Fill = Fill(0);

    /// Whole ms-eq, rounded up.
    pub const fn ms_ceil(self) -> u16 {
        self.0.div_ceil(10)
    }

    /// The value in ms-eq as a float (for display and JSON).
    pub fn as_ms_f32(self) -> f32 {
        f32::from(self.0) / 10.0
    }
}

/// Largest budget any channel may ever be given, in ms-eq: bladders of the
/// paper's arm punctured beyond about 1500 ms of inflation in a row.
pub const HARD_BUDGET_CAP_MS: u16 = 1500;
/// Default per-channel budget, in ms-eq (the paper never inflated past 1000 ms).
pub const DEFAULT_BUDGET_MS: u16 = 1000;
/// Default host heartbeat timeout, in ms: a host that dies has the bench
/// venting this long after its last frame (the gateway beats every 25 ms).
pub const DEFAULT_HEARTBEAT_TIMEOUT_MS: u16 = 150;
/// Smallest accepted heartbeat timeout, in ms.
pub const MIN_HEARTBEAT_TIMEOUT_MS: u16 = 10;
/// Largest accepted heartbeat timeout, in ms ("a few hundred ms" of no host).
pub const MAX_HEARTBEAT_TIMEOUT_MS: u16 = 1000;
/// Default deflation factor in thousandths (1.45 at 1.2 bar, from the paper).
pub const DEFAULT_DEFLATION_MILLI: u16 = 1450;
/// Smallest accepted deflation factor (1.000): exhaust is never faster than inflation.
pub const MIN_DEFLATION_MILLI: u16 = 1000;
/// Largest accepted deflation factor (10.000).
pub const MAX_DEFLATION_MILLI: u16 = 10_000;

/// The bench's safety limits. The bench enforces these by itself, whatever
/// the host asks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Most air each channel may hold, in ms-eq; each at most [`HARD_BUDGET_CAP_MS`].
    pub budget_ms: [u16; MAX_CHANNELS],
    /// No valid host frame for this long (ms) vents everything and latches a fault.
    pub heartbeat_timeout_ms: u16,
    /// Exhaust is this much slower than inflation, in thousandths (1450 = 1.45):
    /// one ms of exhaust removes `1000 / deflation_milli` ms-eq.
    pub deflation_milli: u16,
    /// Channels may inflate at the same time, as many as are asked (the rig
    /// file's `[safety] fill_together`). Off: one inflation at a time. Either way every open inflation
    /// millisecond counts as a full-flow millisecond in the fill estimate.
    pub fill_together: bool,
}

impl Default for Limits {
    fn default() -> Self {
        Limits::uniform(DEFAULT_BUDGET_MS)
    }
}

impl Limits {
    /// The default timeout and deflation factor with one budget for every
    /// channel, one inflation at a time.
    pub const fn uniform(budget_ms: u16) -> Self {
        Limits {
            budget_ms: [budget_ms; MAX_CHANNELS],
            heartbeat_timeout_ms: DEFAULT_HEARTBEAT_TIMEOUT_MS,
            deflation_milli: DEFAULT_DEFLATION_MILLI,
            fill_together: false,
        }
    }

    /// Checks every field against its allowed range (the bench refuses a
    /// `SetLimits` that fails this).
    pub fn validate(&self) -> Result<(), LimitsError> {
        if let Some(ch) = self.budget_ms.iter().position(|&b| b > HARD_BUDGET_CAP_MS) {
            return Err(LimitsError::BudgetAboveCap { channel: ch as u8 });
        }
        if !(MIN_HEARTBEAT_TIMEOUT_MS..=MAX_HEARTBEAT_TIMEOUT_MS)
            .contains(&self.heartbeat_timeout_ms)
        {
            return Err(LimitsError::HeartbeatTimeout);
        }
        if !(MIN_DEFLATION_MILLI..=MAX_DEFLATION_MILLI).contains(&self.deflation_milli) {
            return Err(LimitsError::DeflationFactor);
        }
        Ok(())
    }
}

/// Why a set of [`Limits`] is not acceptable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum LimitsError {
    #[error("budget of channel {channel} is above the hard cap of {HARD_BUDGET_CAP_MS} ms-eq")]
    BudgetAboveCap { channel: u8 },
    #[error(
        "heartbeat timeout outside {MIN_HEARTBEAT_TIMEOUT_MS}..={MAX_HEARTBEAT_TIMEOUT_MS} ms"
    )]
    HeartbeatTimeout,
    #[error("deflation factor outside {MIN_DEFLATION_MILLI}..={MAX_DEFLATION_MILLI} thousandths")]
    DeflationFactor,
}

/// A bench fault. Latching faults vent every channel and refuse all valve
/// commands until a `Rearm`; the others only report a refused command.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultCode {
    /// No valid host frame within the heartbeat timeout. Latches.
    HeartbeatTimeout,
    /// The hardware e-stop input went active. Latches.
    EStopInput,
    /// The host sent `EStop`. Latches.
    HostEStop,
    /// A command would have taken a channel past its budget; it was refused
    /// and nothing moved. Does not latch.
    BudgetRefused,
    /// A channel's fill estimate reached its budget while inflating (a safety
    /// net that should never trigger). Latches.
    BudgetOverrun,
}

impl FaultCode {
    /// Whether this fault vents everything and latches.
    pub const fn latches(self) -> bool {
        !matches!(self, FaultCode::BudgetRefused)
    }

    /// Wire value (never 0: 0 means "no fault" where a fault is optional).
    pub const fn to_wire(self) -> u8 {
        match self {
            FaultCode::HeartbeatTimeout => 1,
            FaultCode::EStopInput => 2,
            FaultCode::HostEStop => 3,
            FaultCode::BudgetRefused => 4,
            FaultCode::BudgetOverrun => 5,
        }
    }

    /// Parses a wire value.
    pub const fn from_wire(v: u8) -> Option<Self> {
        match v {
            1 => Some(FaultCode::HeartbeatTimeout),
            2 => Some(FaultCode::EStopInput),
            3 => Some(FaultCode::HostEStop),
            4 => Some(FaultCode::BudgetRefused),
            5 => Some(FaultCode::BudgetOverrun),
            _ => None,
        }
    }
}

/// Why the bench refused a host frame (in a `Nak`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NakReason {
    /// A latched fault is active; `Rearm` first.
    Latched,
    /// The command would take the channel past its budget.
    BudgetExceeded,
    /// The command queue is full; retry after a completion.
    QueueFull,
    /// The channel number is not below the bench's channel count.
    BadChannel,
    /// A timed command of 0 ms.
    BadDuration,
    /// `SetLimits` failed [`Limits::validate`], or would put a budget below a
    /// channel's current fill.
    BadLimits,
    /// `SetLimits` while commands are running or queued.
    Busy,
    /// The sequence number is older than recent ones and not a known resend.
    Stale,
    /// `Rearm` while the e-stop input is still active.
    EStopActive,
    /// `Hello` with a protocol version this firmware does not speak.
    ProtocolMismatch,
}

impl NakReason {
    /// Wire value.
    pub const fn to_wire(self) -> u8 {
        match self {
            NakReason::Latched => 1,
            NakReason::BudgetExceeded => 2,
            NakReason::QueueFull => 3,
            NakReason::BadChannel => 4,
            NakReason::BadDuration => 5,
            NakReason::BadLimits => 6,
            NakReason::Busy => 7,
            NakReason::Stale => 8,
            NakReason::EStopActive => 9,
            NakReason::ProtocolMismatch => 10,
        }
    }

    /// Parses a wire value.
    pub const fn from_wire(v: u8) -> Option<Self> {
        Some(match v {
            1 => NakReason::Latched,
            2 => NakReason::BudgetExceeded,
            3 => NakReason::QueueFull,
            4 => NakReason::BadChannel,
            5 => NakReason::BadDuration,
            6 => NakReason::BadLimits,
            7 => NakReason::Busy,
            8 => NakReason::Stale,
            9 => NakReason::EStopActive,
            10 => NakReason::ProtocolMismatch,
            _ => return None,
        })
    }
}

/// How a timed command ended (in a `Completion`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Ran for its full duration.
    Done,
    /// Cut short (or never started) by a host `VentAll`.
    Vented,
    /// Cut short (or never started) by a latching fault.
    Faulted(FaultCode),
}

/// One channel in a periodic `State` report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ChannelState {
    pub mode: ChannelMode,
    pub fill: Fill,
}

/// Link counters in a `State` report (all wrap around).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counters {
    /// Frames received that failed COBS, CRC, length or value checks.
    pub rx_corrupt: u32,
    /// Frames received that were too long for the buffer (garbage), dropped.
    pub rx_dropped: u32,
    /// Outgoing frames dropped because the transmit queue was full.
    pub tx_dropped: u32,
}

/// A baud rate a host may open the bench's port at: never [`ERASE_BAUD`]
/// (that erases a Due), never 0. The one place that ban is checked: the rig
/// file's `valves.baud` and the gateway's `--baud` both parse into this.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(
    feature = "serde",
    derive(serde::Serialize, serde::Deserialize),
    serde(try_from = "u32", into = "u32")
)]
pub struct Baud(u32);

/// Why a number is not a [`Baud`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum BaudError {
    #[error("1200 baud is refused: opening a Due at 1200 baud erases its flash; use 115200")]
    Erase,
    #[error("{0} is not a baud rate; use 115200")]
    Invalid(u32),
    #[error("not a number; use 115200")]
    NotANumber,
}

impl Baud {
    /// The bench's rate.
    pub const DEFAULT: Baud = Baud(115_200);

    pub const fn new(baud: u32) -> Result<Baud, BaudError> {
        if baud == ERASE_BAUD {
            Err(BaudError::Erase)
        } else if baud == 0 {
            Err(BaudError::Invalid(baud))
        } else {
            Ok(Baud(baud))
        }
    }

    pub const fn get(self) -> u32 {
        self.0
    }
}

impl TryFrom<u32> for Baud {
    type Error = BaudError;
    fn try_from(baud: u32) -> Result<Self, BaudError> {
        Baud::new(baud)
    }
}

impl From<Baud> for u32 {
    fn from(b: Baud) -> u32 {
        b.0
    }
}

impl core::str::FromStr for Baud {
    type Err = BaudError;
    fn from_str(s: &str) -> Result<Self, BaudError> {
        Baud::new(s.trim().parse().map_err(|_| BaudError::NotANumber)?)
    }
}
