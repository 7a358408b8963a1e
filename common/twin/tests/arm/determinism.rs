//! The simulated arm is deterministic for a seed: the same seed and the same
//! valve commands give the same arm to the last bit (gain spread, flow noise,
//! swing), a different seed gives a different one; the dataset generator
//! likewise.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::time::Duration;

use paul_common::config::SimParams;
use paul_twin::generator::{Generator, GeneratorConfig};
use paul_twin::physics::{Arm, ChannelMode};

fn run(seed: u64) -> (Vec<f64>, [f64; 3]) {
    let params = SimParams {
        seed,
        ..SimParams::default()
    };
    let mut a = Arm::new(&params, 3).unwrap();
    for (c, ms) in [(0, 400), (4, 250), (8, 600), (0, 120)] {
        a.set_valve(c, ChannelMode::Inflate).unwrap();
        a.advance(Duration::from_millis(ms));
        a.set_valve(c, ChannelMode::Hold).unwrap();
        a.advance(Duration::from_millis(300));
    }
    a.set_valve(4, ChannelMode::Exhaust).unwrap();
    a.advance(Duration::from_millis(200));
    (a.fills_ms(), a.tip_mm())
}

#[test]
fn the_same_seed_gives_the_same_arm() {
    let (fa, ta) = run(7);
    let (fb, tb) = run(7);
    assert_eq!(fa, fb);
    assert_eq!(ta, tb);
    let (fc, tc) = run(8);
    assert!(fa != fc || ta != tc, "a different seed changes the arm");
}

#[test]
fn the_same_seed_gives_the_same_dataset() {
    let gen = |seed: u64| {
        let arm = Arm::new(&SimParams::default(), 3).unwrap();
        Generator::new(
            arm,
            GeneratorConfig {
                samples: Some(20),
                seed,
                ..GeneratorConfig::default()
            },
        )
        .map(|s| (s.times_pct, s.position_mm, s.quaternion_wxyz))
        .collect::<Vec<_>>()
    };
    let a = gen(3);
    assert_eq!(a.len(), 20);
    assert_eq!(a, gen(3));
    assert_ne!(a, gen(4));
}
