//! The pin map — the one table of which SAM3X pin does what on the bench —
//! and the valve outputs, e-stop input and status LED built on it.
//!
//! # Valves
//!
//! Each channel is a 2/2 valve (the *inflate* valve: supply on/off) in series
//! with a 3/2 valve (the *exhaust* valve: it connects the bladder either to the
//! 2/2 valve's outlet or to atmosphere). A pin driven high switches its MOSFET
//! on and energises the valve coil; both valves are normally closed, so a
//! de-energised 3/2 valve opens the bladder to atmosphere.
//!
//! | mode      | inflate (2/2) pin | exhaust (3/2) pin | air                                    |
//! |-----------|-------------------|-------------------|----------------------------------------|
//! | `Exhaust` | low (closed)      | low (to atmosphere) | the bladder vents                    |
//! | `Hold`    | low (closed)      | high (to the 2/2)   | the bladder is sealed, keeps its air |
//! | `Inflate` | high (open)       | high (to the 2/2)   | supply into the bladder              |
//!
//! The fourth combination (2/2 open, 3/2 to atmosphere) is never driven.
//! **Everything low is the safe state**: every bladder vents. It is the state
//! at reset, on power loss, on panic, and of channels past the configured
//! count. Holding air needs power, so losing the board never traps air.
//!
//! Pins go low in `__pre_init` (assembly, below; it runs before RAM is even
//! initialised), because the SAM3X enables every pull-up at reset; the bench
//! still needs gate pull-downs for the time the chip is held in reset or in
//! the boot ROM (see `firmware/README.md`).

use atsam3x8e::pioa;
use paul_protocol::{ChannelMode, MAX_CHANNELS};

/// A PIO controller (port) of the SAM3X8E.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Port {
    A,
    B,
    C,
    D,
}

impl Port {
    /// Every port this table uses, in register-base order.
    pub const ALL: [Port; 4] = [Port::A, Port::B, Port::C, Port::D];

    /// Base address of the port's PIO controller.
    pub const fn base(self) -> u32 {
        match self {
            Port::A => 0x400E_0E00,
            Port::B => 0x400E_1000,
            Port::C => 0x400E_1200,
            Port::D => 0x400E_1400,
        }
    }

    /// Peripheral identifier (PMC clock enable bit).
    pub const fn pid(self) -> u32 {
        match self {
            Port::A => 11,
            Port::B => 12,
            Port::C => 13,
            Port::D => 14,
        }
    }

    const fn index(self) -> usize {
        match self {
            Port::A => 0,
            Port::B => 1,
            Port::C => 2,
            Port::D => 3,
        }
    }

    /// The port's registers. All four PIO controllers share one layout, so
    /// the PAC's PIOA register block describes each of them.
    pub fn regs(self) -> &'static pioa::RegisterBlock {
        // SAFETY: `base` is the address of a PIO controller, whose register
        // block has the PIOA layout; it lives for the whole program.
        unsafe { &*(self.base() as *const pioa::RegisterBlock) }
    }
}

/// One SAM3X pin and its name on the Arduino Due headers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Pin {
    pub port: Port,
    pub bit: u8,
    /// Arduino Due pin number (`D22` is 22).
    pub arduino: u8,
}

impl Pin {
    pub const fn mask(self) -> u32 {
        1 << self.bit
    }
}

const fn pin(port: Port, bit: u8, arduino: u8) -> Pin {
    Pin { port, bit, arduino }
}

/// The two valve pins of one channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelPins {
    /// 2/2 valve: supply open when high.
    pub inflate: Pin,
    /// 3/2 valve: bladder to the 2/2 valve when high, to atmosphere when low.
    pub exhaust: Pin,
}

use Port::{A, B, C, D};

// ---------------------------------------------------------------------------
// THE PIN MAP. firmware/README.md has the same table; change both together.
// ---------------------------------------------------------------------------

/// Valve pins per channel: channel `k` uses Due pins `D(22+2k)` (inflate)
/// and `D(23+2k)` (exhaust), the two rows of the 36-pin double header.
#[rustfmt::skip]
pub const VALVES: [ChannelPins; MAX_CHANNELS] = [
    //            2/2 inflate valve        3/2 exhaust valve
    ChannelPins { inflate: pin(B, 26, 22),  exhaust: pin(A, 14, 23) },   // ch 0
    ChannelPins { inflate: pin(A, 15, 24),  exhaust: pin(D, 0, 25) },    // ch 1
    ChannelPins { inflate: pin(D, 1, 26),   exhaust: pin(D, 2, 27) },    // ch 2
    ChannelPins { inflate: pin(D, 3, 28),   exhaust: pin(D, 6, 29) },    // ch 3
    ChannelPins { inflate: pin(D, 9, 30),   exhaust: pin(A, 7, 31) },    // ch 4
    ChannelPins { inflate: pin(D, 10, 32),  exhaust: pin(C, 1, 33) },    // ch 5
    ChannelPins { inflate: pin(C, 2, 34),   exhaust: pin(C, 3, 35) },    // ch 6
    ChannelPins { inflate: pin(C, 4, 36),   exhaust: pin(C, 5, 37) },    // ch 7
    ChannelPins { inflate: pin(C, 6, 38),   exhaust: pin(C, 7, 39) },    // ch 8
    ChannelPins { inflate: pin(C, 8, 40),   exhaust: pin(C, 9, 41) },    // ch 9
    ChannelPins { inflate: pin(A, 19, 42),  exhaust: pin(A, 20, 43) },   // ch 10
    ChannelPins { inflate: pin(C, 19, 44),  exhaust: pin(C, 18, 45) },   // ch 11
];

/// A beacon LED output: the pin and the PWM channel whose PWML output it is
/// (peripheral B on these pins).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LedPin {
    pub pin: Pin,
    pub pwm_channel: u8,
}

/// Beacon LEDs `[red, green, blue]`, in the order of `Controller::led()`.
#[rustfmt::skip]
pub const LEDS: [LedPin; 3] = [
    LedPin { pin: pin(C, 24, 6), pwm_channel: 7 }, // red:   D6, PWML7
    LedPin { pin: pin(C, 23, 7), pwm_channel: 6 }, // green: D7, PWML6
    LedPin { pin: pin(C, 22, 8), pwm_channel: 5 }, // blue:  D8, PWML5
];

/// E-stop input: internal pull-up, active low (the button or a relay contact
/// pulls it to GND). See [`ESTOP_ACTIVE_LOW`].
pub const ESTOP: Pin = pin(B, 25, 2);
/// Level of the e-stop input that means "stop". With a normally-closed
/// e-stop loop wired the other way (pin to GND through the closed contact,
/// opened by the button or by a broken wire) set this to `false`.
pub const ESTOP_ACTIVE_LOW: bool = true;

/// The Due's on-board "L" LED (D13): on while a fault is latched, blinking
/// (1 Hz) while the main loop runs normally.
pub const STATUS_LED: Pin = pin(B, 27, 13);

/// UART (programming port, through the ATmega16U2): receive, peripheral A.
pub const UART_RX: Pin = pin(A, 8, 0);
/// UART transmit, peripheral A.
pub const UART_TX: Pin = pin(A, 9, 1);

// ---------------------------------------------------------------------------

/// OR of every valve pin mask on `port`.
pub const fn valve_mask(port: Port) -> u32 {
    let mut m = 0;
    let mut k = 0;
    while k < MAX_CHANNELS {
        let ch = VALVES[k];
        if ch.inflate.port as u8 == port as u8 {
            m |= ch.inflate.mask();
        }
        if ch.exhaust.port as u8 == port as u8 {
            m |= ch.exhaust.mask();
        }
        k += 1;
    }
    m
}

/// [`valve_mask`] of each port, indexed by [`Port::index`].
const VALVE_MASKS: [u32; 4] = [valve_mask(A), valve_mask(B), valve_mask(C), valve_mask(D)];

/// Pins driven low (outputs, pull-up off) at the first instruction after
/// reset: every valve, the LED pins (until the PWM takes them) and the
/// status LED.
pub const fn reset_low_mask(port: Port) -> u32 {
    let mut m = valve_mask(port);
    let mut i = 0;
    while i < LEDS.len() {
        if LEDS[i].pin.port as u8 == port as u8 {
            m |= LEDS[i].pin.mask();
        }
        i += 1;
    }
    if STATUS_LED.port as u8 == port as u8 {
        m |= STATUS_LED.mask();
    }
    m
}

// Compile-time checks of the table: no pin used twice, and 24 valve pins.
const PIN_COUNT: usize = 2 * MAX_CHANNELS + 7;

const fn all_pins() -> [Pin; PIN_COUNT] {
    let mut out = [UART_RX; PIN_COUNT];
    let mut k = 0;
    while k < MAX_CHANNELS {
        out[2 * k] = VALVES[k].inflate;
        out[2 * k + 1] = VALVES[k].exhaust;
        k += 1;
    }
    let n = 2 * MAX_CHANNELS;
    out[n] = LEDS[0].pin;
    out[n + 1] = LEDS[1].pin;
    out[n + 2] = LEDS[2].pin;
    out[n + 3] = ESTOP;
    out[n + 4] = STATUS_LED;
    out[n + 5] = UART_TX;
    out[n + 6] = UART_RX;
    out
}

const _: () = {
    let pins = all_pins();
    let mut i = 0;
    while i < PIN_COUNT {
        let mut j = i + 1;
        while j < PIN_COUNT {
            let same_pin = pins[i].port as u8 == pins[j].port as u8 && pins[i].bit == pins[j].bit;
            assert!(!same_pin, "a SAM3X pin appears twice in the pin map");
            assert!(
                pins[i].arduino != pins[j].arduino,
                "an Arduino pin appears twice"
            );
            j += 1;
        }
        i += 1;
    }
    let total = valve_mask(A).count_ones()
        + valve_mask(B).count_ones()
        + valve_mask(C).count_ones()
        + valve_mask(D).count_ones();
    assert!(total == 2 * MAX_CHANNELS as u32, "24 distinct valve pins");
};

// The very first code after reset, before cortex-m-rt initialises RAM: for
// every port, clear the output latch of the reset-low pins, enable their
// output drivers, hand them to the PIO, and only then turn their pull-ups
// off. Assembly because no Rust may run before RAM initialisation; it only
// stores constants to PIO registers (output configuration needs no PIO
// peripheral clock) and touches r0, r1 only (caller-saved). cortex-m-rt's
// reset handler calls `__pre_init` before it sets up .bss and .data.
macro_rules! pre_init_port {
    ($base:literal, $mask:literal) => {
        concat!(
            "ldr r0, =",
            $base,
            "\n",
            "ldr r1, =",
            $mask,
            "\n",
            "str r1, [r0, #0x34]\n", // PIO_CODR: output latch low
            "str r1, [r0, #0x10]\n", // PIO_OER: drive it
            "str r1, [r0, #0x00]\n", // PIO_PER: the PIO (not a peripheral) owns it
            "str r1, [r0, #0x60]\n", // PIO_PUDR: pull-up off
        )
    };
}

core::arch::global_asm!(
    ".section .text.__pre_init,\"ax\",%progbits",
    ".global __pre_init",
    ".type __pre_init,%function",
    ".thumb_func",
    "__pre_init:",
    pre_init_port!("{base_a}", "{mask_a}"),
    pre_init_port!("{base_b}", "{mask_b}"),
    pre_init_port!("{base_c}", "{mask_c}"),
    pre_init_port!("{base_d}", "{mask_d}"),
    "bx lr",
    ".ltorg",
    ".size __pre_init, . - __pre_init",
    base_a = const Port::A.base(),
    base_b = const Port::B.base(),
    base_c = const Port::C.base(),
    base_d = const Port::D.base(),
    mask_a = const reset_low_mask(Port::A),
    mask_b = const reset_low_mask(Port::B),
    mask_c = const reset_low_mask(Port::C),
    mask_d = const reset_low_mask(Port::D),
);

/// The electrical levels `(inflate, exhaust)` of a channel in `mode`.
pub const fn levels(mode: ChannelMode) -> (bool, bool) {
    match mode {
        ChannelMode::Exhaust => (false, false),
        ChannelMode::Hold => (false, true),
        ChannelMode::Inflate => (true, true),
    }
}

/// De-energises every valve at once (one `PIO_CODR` store per port). Safe
/// to call from anywhere, including the panic and fault handlers: the
/// clear register only ever turns pins off.
pub fn vent_all_now() {
    for port in Port::ALL {
        let m = VALVE_MASKS[port.index()];
        if m != 0 {
            // SAFETY: CODR only clears output latches of the given pins.
            unsafe { port.regs().codr().write_with_zero(|w| w.bits(m)) };
        }
    }
}

/// The 24 valve outputs. Only one exists (made in `main`), so only the main
/// loop switches valves on.
pub struct Valves(());

impl Valves {
    /// Takes the valve pins: asserts again that every one is a low output
    /// with its pull-up off (the same as `__pre_init`, for the case the
    /// program was entered without a reset).
    pub fn new() -> Self {
        for port in Port::ALL {
            let m = VALVE_MASKS[port.index()];
            if m == 0 {
                continue;
            }
            let r = port.regs();
            // SAFETY: plain PIO configuration of pins that only this module drives.
            unsafe {
                r.codr().write_with_zero(|w| w.bits(m));
                r.oer().write_with_zero(|w| w.bits(m));
                r.per().write_with_zero(|w| w.bits(m));
                r.pudr().write_with_zero(|w| w.bits(m));
                r.mddr().write_with_zero(|w| w.bits(m));
            }
        }
        Valves(())
    }

    /// Drives every channel to `modes[k]`; channels at or past `channels`
    /// stay de-energised (vented) whatever `modes` says. Switches every coil
    /// that goes off before any that comes on, so between the two states
    /// only valves that are on in both are energised. Writes every pin on
    /// every call (a few register stores), so the outputs are re-asserted on
    /// every pass of the main loop rather than trusted to stay as set; a pin
    /// that stays on or off sees no glitch.
    pub fn apply(&mut self, modes: &[ChannelMode; MAX_CHANNELS], channels: usize) {
        let mut want = [0u32; 4];
        for (k, (pins, &mode)) in VALVES.iter().zip(modes).enumerate() {
            if k >= channels {
                continue;
            }
            let (inflate, exhaust) = levels(mode);
            if inflate {
                want[pins.inflate.port.index()] |= pins.inflate.mask();
            }
            if exhaust {
                want[pins.exhaust.port.index()] |= pins.exhaust.mask();
            }
        }
        for port in Port::ALL {
            let off = VALVE_MASKS[port.index()] & !want[port.index()];
            // SAFETY: CODR clears only valve pins.
            unsafe { port.regs().codr().write_with_zero(|w| w.bits(off)) };
        }
        for port in Port::ALL {
            let on = want[port.index()];
            if on != 0 {
                // SAFETY: SODR sets only valve pins (`want` is built from VALVES).
                unsafe { port.regs().sodr().write_with_zero(|w| w.bits(on)) };
            }
        }
    }
}

/// The hardware e-stop input, with the PIO debounce filter on.
pub struct EStop(());

impl EStop {
    /// Configures the pin as an input with pull-up and a ~1 ms debounce
    /// filter (pulses shorter than about 0.5 ms are ignored). Its port's
    /// PIO clock must be on (reading input levels needs it).
    pub fn new() -> Self {
        let r = ESTOP.port.regs();
        let m = ESTOP.mask();
        // SAFETY: configuration of the e-stop pin only (SCDR is per port, and
        // no other pin of this port uses an input filter).
        unsafe {
            r.odr().write_with_zero(|w| w.bits(m));
            r.puer().write_with_zero(|w| w.bits(m));
            r.per().write_with_zero(|w| w.bits(m));
            // Debounce period 2 * (DIV + 1) slow-clock cycles: DIV = 15 is
            // 32 cycles, ~1 ms at 32 kHz.
            r.scdr().write(|w| w.bits(15));
            r.difsr().write_with_zero(|w| w.bits(m));
            r.ifer().write_with_zero(|w| w.bits(m));
        }
        EStop(())
    }

    /// Whether the e-stop is asking to stop.
    pub fn active(&self) -> bool {
        let high = ESTOP.port.regs().pdsr().read().bits() & ESTOP.mask() != 0;
        high != ESTOP_ACTIVE_LOW
    }
}

/// The on-board "L" LED.
pub struct StatusLed(());

impl StatusLed {
    pub fn new() -> Self {
        let r = STATUS_LED.port.regs();
        let m = STATUS_LED.mask();
        // SAFETY: configuration of the status LED pin only.
        unsafe {
            r.codr().write_with_zero(|w| w.bits(m));
            r.oer().write_with_zero(|w| w.bits(m));
            r.per().write_with_zero(|w| w.bits(m));
        }
        StatusLed(())
    }

    pub fn set(&mut self, on: bool) {
        let r = STATUS_LED.port.regs();
        let m = STATUS_LED.mask();
        // SAFETY: SODR/CODR of the status LED pin only.
        if on {
            unsafe { r.sodr().write_with_zero(|w| w.bits(m)) };
        } else {
            unsafe { r.codr().write_with_zero(|w| w.bits(m)) };
        }
    }
}
