//! PAUL valve-bench firmware for the Arduino Due (ATSAM3X8E, Cortex-M3).
//!
//! The board is a thin shell around `paul_logic::Controller`, which holds
//! every rule of the bench (timed commands, fill budgets, heartbeat, latch).
//! This binary only moves bytes, time and levels between it and the pins:
//!
//! - at reset, before anything else, `__pre_init` (`pins.rs`) drives all 24
//!   valve pins low: every bladder vents;
//! - `main` starts the watchdog (once, ~250 ms), the 84 MHz clock, the
//!   e-stop input, the LED PWMs, the UART and the 1 kHz tick, then runs the
//!   loop below for ever;
//! - the loop, on every pass: `tick(now)`, e-stop level, received bytes,
//!   valve outputs and LED duties, then as many outgoing frames as the
//!   transmit ring can take; once per new millisecond it feeds the watchdog;
//! - a panic, a HardFault or an unexpected interrupt vents every valve and
//!   stops feeding the watchdog, which resets the board into the same safe
//!   state it boots in.
#![no_std]
#![no_main]

mod clock;
mod pins;
mod pwm;
mod tick;
mod uart;
mod watchdog;

use core::panic::PanicInfo;

use cortex_m_rt::{entry, exception, ExceptionFrame};
use paul_logic::{Config, Controller};
use paul_protocol::{Version, MAX_ENCODED_LEN};

use crate::pins::Port;
use crate::watchdog::Watchdog;

/// Channels this bench drives: PAUL's 3 segments × 3 bladders. All 12 pairs
/// of the pin map are wired as outputs; those at or past this count are
/// refused by the controller and always de-energised by the board.
const CHANNELS: u8 = paul_protocol::paul::CHANNELS as u8;

/// This firmware's version (from Cargo.toml), reported in `HelloReply`.
const FIRMWARE: Version = Version {
    major: parse_u8(env!("CARGO_PKG_VERSION_MAJOR")),
    minor: parse_u8(env!("CARGO_PKG_VERSION_MINOR")),
    patch: parse_u8(env!("CARGO_PKG_VERSION_PATCH")),
};

const fn parse_u8(s: &str) -> u8 {
    let b = s.as_bytes();
    let mut v: u32 = 0;
    let mut i = 0;
    while i < b.len() {
        assert!(b[i].is_ascii_digit(), "version part is not a number");
        v = v * 10 + (b[i] - b'0') as u32;
        i += 1;
    }
    assert!(v <= 255, "version part above 255");
    v as u8
}

#[entry]
fn main() -> ! {
    // The valve pins are already low outputs (`__pre_init`); take them.
    let mut valves = pins::Valves::new();

    let (Some(dp), Some(cp)) = (
        atsam3x8e::Peripherals::take(),
        cortex_m::Peripherals::take(),
    ) else {
        halt_vented();
    };
    let mut watchdog = Watchdog::start(dp.WDT);
    clock::init(&dp.PMC, &dp.EFC0, &dp.EFC1);
    for port in Port::ALL {
        // Inputs (the e-stop) need their PIO clock; outputs do not.
        clock::enable_peripheral(&dp.PMC, port.pid());
    }
    let estop = pins::EStop::new();
    let mut status = pins::StatusLed::new();
    let mut leds = pwm::Leds::new(dp.PWM, &dp.PMC);
    let mut uart = uart::Uart::new(dp.UART, &dp.PMC);
    tick::start(cp.SYST);
    // Let the e-stop debounce filter (and the line from the 16U2) settle
    // before the first reading, so a released e-stop never reads active at
    // boot. Far inside the watchdog period.
    tick::delay_ms(5);

    let config = Config {
        channels: CHANNELS,
        firmware: FIRMWARE,
        start_ms: tick::now_ms(),
        // A reset may have come while bladders were full: the controller
        // counts them as full until they have had time to vent.
        assume_full_at_boot: true,
        ..Config::default()
    };
    let Ok(mut bench) = Controller::new(config) else {
        halt_vented();
    };

    let mut rx = [0u8; 64];
    let mut frame = [0u8; MAX_ENCODED_LEN];
    let mut fed_at = tick::now_ms();
    loop {
        let now = tick::now_ms();
        bench.tick(now);
        bench.estop_input(estop.active());
        // Bounded, so a flood of bytes cannot starve the rest of the loop.
        for _ in 0..8 {
            let n = uart.read(&mut rx);
            if n == 0 {
                break;
            }
            bench.on_bytes(&rx[..n], now);
        }

        valves.apply(&bench.outputs(), usize::from(CHANNELS));
        leds.set(bench.led());

        while uart.tx_free() >= MAX_ENCODED_LEN {
            let Some(n) = bench.poll_transmit(&mut frame) else {
                break;
            };
            // Cannot fail: there is room for a whole frame.
            let _ = uart.write(&frame[..n]);
        }

        if now != fed_at {
            // Fed only here, and only when the tick has moved on: a stuck
            // loop or a dead SysTick both end in a watchdog reset.
            fed_at = now;
            watchdog.feed();
            status.set(bench.latched().is_some() || (now / 500) % 2 == 0);
        }
    }
}

/// Vents every valve and spins without feeding the watchdog, which resets
/// the board (into the same vented state) within its period.
fn halt_vented() -> ! {
    cortex_m::interrupt::disable();
    loop {
        pins::vent_all_now();
        core::hint::spin_loop();
    }
}

#[panic_handler]
fn panic(_info: &PanicInfo) -> ! {
    halt_vented()
}

#[exception]
unsafe fn HardFault(_frame: &ExceptionFrame) -> ! {
    halt_vented()
}

#[exception]
unsafe fn DefaultHandler(_irqn: i16) {
    halt_vented()
}
