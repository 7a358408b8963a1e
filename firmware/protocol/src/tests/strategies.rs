//! proptest strategies producing every message variant with any field values
//! the wire can carry.

use crate::*;
use proptest::prelude::*;

fn version() -> impl Strategy<Value = Version> {
    any::<(u8, u8, u8)>().prop_map(|(major, minor, patch)| Version {
        major,
        minor,
        patch,
    })
}

fn mode() -> impl Strategy<Value = ChannelMode> {
    prop_oneof![
        Just(ChannelMode::Hold),
        Just(ChannelMode::Inflate),
        Just(ChannelMode::Exhaust)
    ]
}

/// Any limits, valid or not (the codec carries both).
pub fn limits() -> impl Strategy<Value = Limits> {
    (
        any::<[u16; MAX_CHANNELS]>(),
        any::<u16>(),
        any::<u16>(),
        any::<bool>(),
    )
        .prop_map(|(budget_ms, hb, d, together)| Limits {
            budget_ms,
            heartbeat_timeout_ms: hb,
            deflation_milli: d,
            fill_together: together,
        })
}

fn fault() -> impl Strategy<Value = FaultCode> {
    (1u8..=5).prop_map(|v| FaultCode::from_wire(v).unwrap())
}

fn nak_reason() -> impl Strategy<Value = NakReason> {
    (1u8..=10).prop_map(|v| NakReason::from_wire(v).unwrap())
}

fn outcome() -> impl Strategy<Value = Outcome> {
    prop_oneof![
        Just(Outcome::Done),
        Just(Outcome::Vented),
        fault().prop_map(Outcome::Faulted)
    ]
}

pub fn host_msg() -> impl Strategy<Value = HostMsg> {
    prop_oneof![
        (version(), any::<u16>()).prop_map(|(host, protocol)| HostMsg::Hello { host, protocol }),
        Just(HostMsg::Heartbeat),
        (any::<u8>(), mode(), any::<u16>()).prop_map(|(channel, mode, duration_ms)| {
            HostMsg::TimedCommand {
                channel,
                mode,
                duration_ms,
            }
        }),
        Just(HostMsg::VentAll),
        Just(HostMsg::EStop),
        Just(HostMsg::Rearm),
        any::<(u8, u8, u8)>().prop_map(|(r, g, b)| HostMsg::Led { r, g, b }),
        limits().prop_map(HostMsg::SetLimits),
        Just(HostMsg::RequestState),
    ]
}

fn state() -> impl Strategy<Value = State> {
    (
        any::<u32>(),
        proptest::array::uniform12((mode(), any::<u16>())),
        proptest::option::of(fault()),
        any::<bool>(),
        any::<u8>(),
        any::<(u32, u32, u32)>(),
    )
        .prop_map(|(uptime_ms, ch, latched, estop_input, queued, c)| State {
            uptime_ms,
            channels: ch.map(|(mode, f)| ChannelState {
                mode,
                fill: Fill(f),
            }),
            latched,
            estop_input,
            queued,
            counters: Counters {
                rx_corrupt: c.0,
                rx_dropped: c.1,
                tx_dropped: c.2,
            },
        })
}

pub fn bench_msg() -> impl Strategy<Value = BenchMsg> {
    prop_oneof![
        (version(), any::<u16>(), any::<u8>(), limits()).prop_map(
            |(firmware, protocol, channels, limits)| BenchMsg::HelloReply {
                firmware,
                protocol,
                channels,
                limits,
            }
        ),
        any::<u16>().prop_map(|seq| BenchMsg::Ack { seq }),
        (any::<u16>(), nak_reason()).prop_map(|(seq, reason)| BenchMsg::Nak { seq, reason }),
        (any::<(u16, u8, u16, u16, u16)>(), mode(), outcome()).prop_map(
            |((seq, channel, req, act, fill), mode, outcome)| {
                BenchMsg::Completion(Completion {
                    seq,
                    channel,
                    mode,
                    requested_ms: req,
                    actual_ms: act,
                    fill: Fill(fill),
                    outcome,
                })
            }
        ),
        state().prop_map(BenchMsg::State),
        (fault(), proptest::option::of(0u8..MAX_CHANNELS as u8))
            .prop_map(|(code, channel)| BenchMsg::Fault { code, channel }),
    ]
}
