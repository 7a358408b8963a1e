//! The UART behind the Due's programming port (PA8 URXD / PA9 UTXD,
//! through the ATmega16U2 USB bridge): 115200 baud, 8N1.
//!
//! Receive and transmit are both interrupt driven, through two
//! single-producer single-consumer rings: the UART interrupt fills `RX` and
//! drains `TX`; the main loop (through the one [`Uart`] value) drains `RX`
//! into the protocol decoder and fills `TX` with whole encoded frames. The
//! main loop never waits for the wire, so sending a long `State` report
//! (about 7 ms at 115200 baud) does not delay valve timing.
//!
//! Baud divisor: CD = MCK / (16 × 115200) = 45 (integer division, as the
//! Arduino core), 116 667 baud. The 16U2 bridge itself runs 115200 as
//! 16 MHz / (8 × 17) = 117 647 baud, so the two ends differ by 0.8 %
//! (CD = 46 would be 114 130 baud, 3 % from the bridge).

use core::cell::UnsafeCell;
use core::sync::atomic::{AtomicU32, AtomicUsize, Ordering};

use atsam3x8e::{Interrupt, PMC, UART};
// `#[interrupt]` checks handler names against an enum called `interrupt`.
use atsam3x8e::Interrupt as interrupt;
use cortex_m::peripheral::NVIC;

use crate::clock::{self, MCK_HZ};
use crate::pins::{UART_RX, UART_TX};

/// Line speed, baud.
pub const BAUD: u32 = 115_200;
/// Baud-rate generator divisor.
const CD: u16 = (MCK_HZ / (16 * BAUD)) as u16;
const _: () = assert!(CD == 45);
/// Peripheral identifier of the UART.
const PID_UART: u32 = 8;

/// Ring sizes (powers of two). RX: ~44 ms of line at full rate; TX: room
/// for several whole frames.
const RX_LEN: usize = 512;
const TX_LEN: usize = 1024;

/// A lock-free single-producer single-consumer byte ring. Each end must be
/// used by one context only (documented at each static below).
struct Ring<const N: usize> {
    buf: UnsafeCell<[u8; N]>,
    /// Bytes pushed, wrapping; written by the producer only.
    head: AtomicUsize,
    /// Bytes popped, wrapping; written by the consumer only.
    tail: AtomicUsize,
}

// SAFETY: the producer writes only the slot at `head` before publishing it
// with a Release store; the consumer reads only slots below `head` (Acquire)
// and releases them by advancing `tail`. With one producer and one consumer
// no slot is read and written at the same time.
unsafe impl<const N: usize> Sync for Ring<N> {}

impl<const N: usize> Ring<N> {
    const OK: () = assert!(N.is_power_of_two());

    const fn new() -> Self {
        #[allow(clippy::let_unit_value)]
        let () = Self::OK;
        Ring {
            buf: UnsafeCell::new([0; N]),
            head: AtomicUsize::new(0),
            tail: AtomicUsize::new(0),
        }
    }

    fn len(&self) -> usize {
        self.head
            .load(Ordering::Acquire)
            .wrapping_sub(self.tail.load(Ordering::Acquire))
    }

    fn free(&self) -> usize {
        N - self.len()
    }

    /// Producer side. Returns false (and drops `b`) when full.
    fn push(&self, b: u8) -> bool {
        let head = self.head.load(Ordering::Relaxed);
        if head.wrapping_sub(self.tail.load(Ordering::Acquire)) == N {
            return false;
        }
        // SAFETY: slot `head` is not readable by the consumer until the
        // Release store below (see the Sync impl).
        unsafe { (*self.buf.get())[head % N] = b };
        self.head.store(head.wrapping_add(1), Ordering::Release);
        true
    }

    /// Consumer side.
    fn pop(&self) -> Option<u8> {
        let tail = self.tail.load(Ordering::Relaxed);
        if tail == self.head.load(Ordering::Acquire) {
            return None;
        }
        // SAFETY: slot `tail` was published by the producer and is not
        // reused until the Release store below.
        let b = unsafe { (*self.buf.get())[tail % N] };
        self.tail.store(tail.wrapping_add(1), Ordering::Release);
        Some(b)
    }
}

/// Received bytes: produced by the UART interrupt, consumed by `Uart::read`.
static RX: Ring<RX_LEN> = Ring::new();
/// Bytes to send: produced by `Uart::write`, consumed by the UART interrupt.
static TX: Ring<TX_LEN> = Ring::new();

// Bytes the board lost before they reached the decoder (for a debugger:
// the protocol has no field for them). A lost byte also spoils its frame,
// which the controller counts in `rx_corrupt`, so the host sees it anyway.

/// Bytes lost because `RX` was full (the main loop fell behind).
static RX_RING_OVERFLOWS: AtomicU32 = AtomicU32::new(0);
/// Overrun, framing and parity errors reported by the UART.
static RX_LINE_ERRORS: AtomicU32 = AtomicU32::new(0);

/// The UART, owned by the main loop.
pub struct Uart {
    uart: UART,
}

impl Uart {
    /// Takes the pins, sets 115200 8N1 and enables the receive interrupt.
    pub fn new(uart: UART, pmc: &PMC) -> Self {
        clock::enable_peripheral(pmc, PID_UART);
        let pio = UART_RX.port.regs();
        let m = UART_RX.mask() | UART_TX.mask();
        // SAFETY: PIO set-up of the two UART pins only: peripheral A (ABSR
        // bit 0), pull-up on (an idle line reads high if the bridge is
        // absent), then handed to the UART.
        unsafe {
            let absr = pio.absr().read().bits();
            pio.absr().write(|w| w.bits(absr & !m));
            pio.puer().write_with_zero(|w| w.bits(m));
            pio.pdr().write_with_zero(|w| w.bits(m));
        }

        // No DMA (PDC), everything reset and off while configuring.
        // SAFETY: documented bit positions of UART_PTCR (RXTDIS 1, TXTDIS 9).
        unsafe { uart.ptcr().write_with_zero(|w| w.bits((1 << 1) | (1 << 9))) };
        // SAFETY (all write_with_zero below): write-only command, enable
        // and disable registers, where a 0 bit means "no change".
        unsafe {
            uart.cr().write_with_zero(|w| {
                w.rstrx()
                    .set_bit()
                    .rsttx()
                    .set_bit()
                    .rxdis()
                    .set_bit()
                    .txdis()
                    .set_bit()
                    .rststa()
                    .set_bit()
            })
        };
        uart.mr().write(|w| w.par().no().chmode().normal());
        // SAFETY: CD is a 16-bit field.
        uart.brgr().write(|w| unsafe { w.cd().bits(CD) });
        // SAFETY: writing ones to IDR disables every interrupt source.
        unsafe { uart.idr().write_with_zero(|w| w.bits(0xFFFF_FFFF)) };
        unsafe {
            uart.ier().write_with_zero(|w| {
                w.rxrdy()
                    .set_bit()
                    .ovre()
                    .set_bit()
                    .frame()
                    .set_bit()
                    .pare()
                    .set_bit()
            })
        };
        // SAFETY: the handler below shares only the lock-free rings and
        // atomics with the main loop.
        unsafe { NVIC::unmask(Interrupt::UART) };
        unsafe {
            uart.cr()
                .write_with_zero(|w| w.rxen().set_bit().txen().set_bit())
        };
        Uart { uart }
    }

    /// Moves received bytes into `buf`; returns how many.
    pub fn read(&mut self, buf: &mut [u8]) -> usize {
        let mut n = 0;
        for slot in buf.iter_mut() {
            match RX.pop() {
                Some(b) => {
                    *slot = b;
                    n += 1;
                }
                None => break,
            }
        }
        n
    }

    /// Bytes that [`Uart::write`] can take now.
    pub fn tx_free(&self) -> usize {
        TX.free()
    }

    /// Queues `bytes` for sending, all or nothing (a frame is never cut).
    /// Returns false if they do not fit now.
    pub fn write(&mut self, bytes: &[u8]) -> bool {
        if bytes.len() > TX.free() {
            return false;
        }
        for &b in bytes {
            let pushed = TX.push(b);
            debug_assert!(pushed);
        }
        // The interrupt handler takes it from here (it disables TXRDY again
        // when the ring is empty). The main loop cannot preempt that handler,
        // so no byte is left behind.
        // SAFETY: IER is write-1-to-enable.
        unsafe { self.uart.ier().write_with_zero(|w| w.txrdy().set_bit()) };
        true
    }
}

#[cortex_m_rt::interrupt]
fn UART() {
    // SAFETY: this handler uses SR, RHR, THR, CR.RSTSTA and IDR only; the
    // main loop's `Uart` touches IER only after set-up, and IER/IDR are
    // write-only set/clear registers.
    let uart = unsafe { &*UART::ptr() };
    let sr = uart.sr().read();
    if sr.ovre().bit_is_set() || sr.frame().bit_is_set() || sr.pare().bit_is_set() {
        RX_LINE_ERRORS.store(
            RX_LINE_ERRORS.load(Ordering::Relaxed).wrapping_add(1),
            Ordering::Relaxed,
        );
        // SAFETY: CR is a write-only command register.
        unsafe { uart.cr().write_with_zero(|w| w.rststa().set_bit()) };
    }
    if sr.rxrdy().bit_is_set() {
        let b = uart.rhr().read().rxchr().bits();
        if !RX.push(b) {
            RX_RING_OVERFLOWS.store(
                RX_RING_OVERFLOWS.load(Ordering::Relaxed).wrapping_add(1),
                Ordering::Relaxed,
            );
        }
    }
    if sr.txrdy().bit_is_set() {
        match TX.pop() {
            // SAFETY: THR holds the 8-bit character; IDR is write-1-to-disable.
            Some(b) => unsafe { uart.thr().write_with_zero(|w| w.txchr().bits(b)) },
            None => unsafe { uart.idr().write_with_zero(|w| w.txrdy().set_bit()) },
        }
    }
}
