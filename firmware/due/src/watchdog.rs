//! The hardware watchdog (WDT). It runs from reset with a 16 s period and its
//! mode register can be written only once per reset, so [`Watchdog::start`]
//! writes it exactly once, early in `main`: a period of 64 / (SLCK / 128),
//! 250 ms nominal, resetting the whole chip (WDRSTEN, processor and
//! peripherals). A reset puts every pin back to an input and
//! `__pre_init` drives the valves low again: a hung main loop ends vented.
//!
//! Only the main loop feeds it: [`Watchdog`] is one non-`Copy` value owned by
//! `main` and never shared with an interrupt handler, so a loop that stops
//! (while interrupts still run) still trips it. It keeps counting while the
//! core sleeps and stops only under a debugger (WDDBGHLT).
//!
//! The slow clock is the internal RC oscillator (20 to 44 kHz by the
//! datasheet), so the real period is 186 to 410 ms.

use atsam3x8e::WDT;

/// Watchdog counter value: 64 ticks of SLCK / 128 (256 Hz nominal) = 250 ms.
pub const WDV: u16 = 64;

/// The running watchdog; feeding it needs `&mut`, and there is one.
pub struct Watchdog {
    wdt: WDT,
}

impl Watchdog {
    /// Sets the period and reset behaviour — the one write of WDT_MR this
    /// reset allows — which also restarts the counter.
    pub fn start(wdt: WDT) -> Self {
        wdt.mr().write(|w| {
            // SAFETY: WDV and WDD are 12-bit fields. WDD = 0xFFF allows a
            // restart at any counter value (no "fed too early" window).
            unsafe {
                w.wdv().bits(WDV);
                w.wdd().bits(0xFFF);
            }
            w.wdrsten()
                .set_bit()
                .wdrproc()
                .clear_bit()
                .wdfien()
                .clear_bit()
                .wddbghlt()
                .set_bit()
                .wdidlehlt()
                .clear_bit()
                .wddis()
                .clear_bit()
        });
        Watchdog { wdt }
    }

    /// Restarts the counter.
    pub fn feed(&mut self) {
        // SAFETY: WDT_CR is write-only; with the key, WDRSTT restarts the counter.
        unsafe {
            self.wdt
                .cr()
                .write_with_zero(|w| w.key().passwd().wdrstt().set_bit())
        };
    }
}
