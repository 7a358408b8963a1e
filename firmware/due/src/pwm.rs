//! Beacon LED brightness on the SAM3X PWM peripheral: three PWML outputs
//! (Due pins D6, D7, D8 = PWML7, PWML6, PWML5, peripheral B), left aligned,
//! period 255 counts of MCK / 16 = 5.25 MHz, i.e. 20.6 kHz, far above any
//! camera frame or exposure rate so the spheres do not flicker or band.
//!
//! With CPOL = 0 and dead time off, PWMLx is the complement of the channel
//! waveform, which is high for `CPRD - CDTY` counts: PWMLx is high for
//! `CDTY` of 255 counts, so CDTY is the duty directly — 0 is constantly low
//! (LED off), 255 constantly high (full). This is the Arduino core's
//! `analogWrite` set-up on the same pins.

use atsam3x8e::{PMC, PWM};

use crate::clock;
use crate::pins::LEDS;

const PID_PWM: u32 = 36;
/// Period in counts: one count per duty step.
const PERIOD: u32 = 255;

// `configure` and `set` handle PWM channels 5, 6 and 7 (the PWML outputs on
// D8, D7, D6); the pin map must not name any other.
const _: () = {
    let mut i = 0;
    while i < LEDS.len() {
        let ch = LEDS[i].pwm_channel;
        assert!(ch >= 5 && ch <= 7, "LED PWM channels are 5, 6, 7");
        i += 1;
    }
};

/// The three LED channels.
pub struct Leds {
    pwm: PWM,
    duty: [u8; 3],
}

impl Leds {
    /// Configures and starts the channels at duty 0, then hands the pins
    /// (driven low since reset) to the PWM.
    pub fn new(pwm: PWM, pmc: &PMC) -> Self {
        clock::enable_peripheral(pmc, PID_PWM);
        let leds = Leds { pwm, duty: [0; 3] };
        for led in LEDS {
            leds.configure(led.pwm_channel);
        }
        let mut ena = 0;
        for led in LEDS {
            ena |= 1 << led.pwm_channel;
        }
        // SAFETY: PWM_ENA is write-1-to-enable per channel.
        unsafe { leds.pwm.ena().write_with_zero(|w| w.bits(ena)) };
        for led in LEDS {
            let pio = led.pin.port.regs();
            let m = led.pin.mask();
            // SAFETY: PIO set-up of the LED pins: peripheral B, no pull-up.
            unsafe {
                let absr = pio.absr().read().bits();
                pio.absr().write(|w| w.bits(absr | m));
                pio.pudr().write_with_zero(|w| w.bits(m));
                pio.pdr().write_with_zero(|w| w.bits(m));
            }
        }
        leds
    }

    fn configure(&self, ch: u8) {
        // Channel mode: MCK/16, left aligned, CPOL 0, no dead time; period
        // 255; duty 0. Written while the channel is disabled (CPOL and the
        // first period/duty must be).
        macro_rules! set {
            ($cmr:ident, $cprd:ident, $cdty:ident) => {{
                self.pwm.$cmr().write(|w| {
                    w.cpre()
                        .mck_div_16()
                        .calg()
                        .clear_bit()
                        .cpol()
                        .clear_bit()
                        .dte()
                        .clear_bit()
                });
                // SAFETY: CPRD and CDTY are 24-bit fields; 0 <= CDTY <= CPRD.
                self.pwm.$cprd().write(|w| unsafe { w.cprd().bits(PERIOD) });
                self.pwm.$cdty().write(|w| unsafe { w.cdty().bits(0) });
            }};
        }
        match ch {
            5 => set!(cmr5, cprd5, cdty5),
            6 => set!(cmr6, cprd6, cdty6),
            7 => set!(cmr7, cprd7, cdty7),
            _ => unreachable!("LED PWM channels are 5, 6, 7 (pins::LEDS)"),
        }
    }

    /// Sets the duties `[red, green, blue]` (0 off, 255 full); each change
    /// takes effect at the start of the channel's next period.
    pub fn set(&mut self, duty: [u8; 3]) {
        for (i, led) in LEDS.iter().enumerate() {
            if self.duty[i] == duty[i] {
                continue;
            }
            self.duty[i] = duty[i];
            let v = u32::from(duty[i]);
            // SAFETY: CDTYUPD is a 24-bit field; v <= PERIOD.
            match led.pwm_channel {
                5 => unsafe { self.pwm.cdtyupd5().write_with_zero(|w| w.cdtyupd().bits(v)) },
                6 => unsafe { self.pwm.cdtyupd6().write_with_zero(|w| w.cdtyupd().bits(v)) },
                7 => unsafe { self.pwm.cdtyupd7().write_with_zero(|w| w.cdtyupd().bits(v)) },
                _ => unreachable!("LED PWM channels are 5, 6, 7 (pins::LEDS)"),
            }
        }
    }
}
