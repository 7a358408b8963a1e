//! The 1 kHz tick: SysTick on the 84 MHz core clock interrupts every
//! millisecond and counts; the main loop reads the count and passes it to
//! `Controller::tick(now_ms)`. The interrupt does nothing else (the
//! controller and the watchdog belong to the main loop only).

use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::peripheral::{syst::SystClkSource, SYST};
use cortex_m_rt::exception;

use crate::clock::MCK_HZ;

/// SysTick reload value for one interrupt per millisecond.
const RELOAD: u32 = MCK_HZ / 1000 - 1;
const _: () = assert!(RELOAD < (1 << 24), "SysTick has a 24-bit counter");

static MS: AtomicU32 = AtomicU32::new(0);

/// Starts the millisecond tick. Call after the clock runs at [`MCK_HZ`].
pub fn start(mut syst: SYST) {
    syst.disable_counter();
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(RELOAD);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
}

/// Milliseconds since [`start`], wrapping after 49.7 days (the controller
/// handles the wrap).
pub fn now_ms() -> u32 {
    MS.load(Ordering::Relaxed)
}

/// Busy-waits for at least `ms` full milliseconds (start-up only).
pub fn delay_ms(ms: u32) {
    let start = now_ms();
    while now_ms().wrapping_sub(start) <= ms {
        core::hint::spin_loop();
    }
}

#[exception]
fn SysTick() {
    // A single writer (this handler), so load + store is enough and cannot
    // lose a count; Relaxed because no other data is published with it.
    MS.store(
        MS.load(Ordering::Relaxed).wrapping_add(1),
        Ordering::Relaxed,
    );
}
