//! Clock set-up: 84 MHz master clock from the Due's 12 MHz crystal through
//! PLLA, the sequence of the SAM3X datasheet (PMC, "Programming Sequence")
//! and of the Arduino core's `SystemInit`:
//!
//! 1. flash wait states FWS = 4 on both flash banks, before going faster;
//! 2. start the 12 MHz crystal oscillator (start-up 8 × 8 slow clocks) and
//!    wait for MOSCXTS;
//! 3. select it as MAINCK (MOSCSEL) and wait for MOSCSELS; MCK = MAINCK;
//! 4. PLLA = 12 MHz × (MULA + 1) / DIVA = 12 × 14 / 1 = 168 MHz, wait LOCKA;
//! 5. set the prescaler to /2 while still on MAINCK, wait MCKRDY;
//! 6. switch MCK to PLLA: 168 / 2 = 84 MHz, wait MCKRDY.
//!
//! Every wait is unbounded: a dead crystal or PLL hangs here until the
//! watchdog resets the board, with every valve still off.

use atsam3x8e::{EFC0, EFC1, PMC};

/// Master clock (MCK, also the core clock HCLK) after [`init`].
pub const MCK_HZ: u32 = 84_000_000;

/// Crystal on the Arduino Due.
const XTAL_HZ: u32 = 12_000_000;
/// PLLA multiplier field (multiplies by MULA + 1).
const MULA: u16 = 13;
const DIVA: u8 = 1;
/// PLLA output divided by 2 (PMC_MCKR.PRES = CLK_2).
const PLLA_HZ: u32 = XTAL_HZ * (MULA as u32 + 1) / DIVA as u32;
const _: () = assert!(PLLA_HZ / 2 == MCK_HZ);

/// Brings MCK to 84 MHz. Call once, early (after the valve pins are safe).
pub fn init(pmc: &PMC, efc0: &EFC0, efc1: &EFC1) {
    // 1. Flash: 4 wait states (5 cycles per access) for 84 MHz.
    // SAFETY: FWS is a 4-bit field; 4 is the datasheet value for 84 MHz.
    efc0.fmr().write(|w| unsafe { w.fws().bits(4) });
    efc1.fmr().write(|w| unsafe { w.fws().bits(4) });

    // 2. Crystal oscillator on (keep the RC on until the switch is done).
    if pmc.ckgr_mor().read().moscsel().bit_is_clear() {
        pmc.ckgr_mor().write(|w| {
            // SAFETY: MOSCXTST is an 8-bit start-up count (× 8 slow clocks).
            unsafe { w.moscxtst().bits(8) };
            w.key().passwd().moscrcen().set_bit().moscxten().set_bit()
        });
        while pmc.pmc_sr().read().moscxts().bit_is_clear() {}
    }

    // 3. MAINCK = crystal.
    pmc.ckgr_mor().write(|w| {
        // SAFETY: as above.
        unsafe { w.moscxtst().bits(8) };
        w.key()
            .passwd()
            .moscrcen()
            .set_bit()
            .moscxten()
            .set_bit()
            .moscsel()
            .set_bit()
    });
    while pmc.pmc_sr().read().moscsels().bit_is_clear() {}
    pmc.pmc_mckr().modify(|_, w| w.css().main_clk());
    while pmc.pmc_sr().read().mckrdy().bit_is_clear() {}

    // 4. PLLA = 168 MHz (ONE must be written 1; PLLACOUNT = 0x3F slow clocks).
    pmc.ckgr_pllar().write(|w| {
        // SAFETY: field values within their widths (11, 6 and 8 bits).
        unsafe {
            w.mula().bits(MULA);
            w.pllacount().bits(0x3F);
            w.diva().bits(DIVA);
        }
        w.one().set_bit()
    });
    while pmc.pmc_sr().read().locka().bit_is_clear() {}

    // 5. Prescaler /2 first, still on MAINCK.
    pmc.pmc_mckr().write(|w| w.pres().clk_2().css().main_clk());
    while pmc.pmc_sr().read().mckrdy().bit_is_clear() {}

    // 6. Then the source: PLLA / 2 = 84 MHz.
    pmc.pmc_mckr().write(|w| w.pres().clk_2().css().plla_clk());
    while pmc.pmc_sr().read().mckrdy().bit_is_clear() {}
}

/// Enables the peripheral clock of peripheral `pid` (0..=44).
pub fn enable_peripheral(pmc: &PMC, pid: u32) {
    // SAFETY: PCERx are write-1-to-enable; other bits are unaffected.
    unsafe {
        if pid < 32 {
            pmc.pmc_pcer0().write_with_zero(|w| w.bits(1 << pid));
        } else {
            pmc.pmc_pcer1().write_with_zero(|w| w.bits(1 << (pid - 32)));
        }
    }
}
