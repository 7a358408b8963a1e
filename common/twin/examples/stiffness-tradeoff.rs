//! Why `bending_stiffness_nmm2` sits where it does: sweeps the segments'
//! effective EI and prints, for each value, the two calibration targets it
//! trades off against each other — how much two segments hanging below cost
//! the top segment's bend (target < 10 %), and how much a 155 g tip payload
//! shrinks the x–y bounding box of the workspace (target ≥ 15 %, 55 g less).
//! With linear-elastic segments the two cannot both hold; run it after
//! changing masses or the elongation curve to see where a new rig lands.
//!
//! `cargo run --release -p paul-twin --example stiffness-tradeoff -- [samples] [EI ...]`
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::time::Duration;

use paul_common::config::SimParams;
use paul_twin::generator::{Generator, GeneratorConfig};
use paul_twin::physics::{Arm, ChannelMode};

/// Bend of the top segment of an `segments`-segment arm after 1000 ms on
/// bladder 0, settled, degrees.
fn top_bend(p: &SimParams, segments: usize) -> Result<f64, Box<dyn std::error::Error>> {
    let mut arm = Arm::new(p, segments)?;
    arm.set_quasi_static(true);
    arm.set_valve(0, ChannelMode::Inflate)?;
    arm.advance(Duration::from_millis(1000));
    arm.set_valve(0, ChannelMode::Hold)?;
    arm.relax();
    Ok(arm.segment_states()[0].bend_deg)
}

/// Extents (x, y, z) of the tip over `samples` of the paper's sampling, mm.
fn workspace(
    p: &SimParams,
    payload_g: f64,
    samples: u64,
) -> Result<[f64; 3], Box<dyn std::error::Error>> {
    let mut arm = Arm::new(p, 3)?;
    arm.set_payload_g(payload_g);
    let cfg = GeneratorConfig {
        samples: Some(samples),
        noise_mm: 0.0,
        seed: 11,
        ..GeneratorConfig::default()
    };
    let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
    for s in Generator::new(arm, cfg) {
        for i in 0..3 {
            lo[i] = lo[i].min(s.position_mm[i]);
            hi[i] = hi[i].max(s.position_mm[i]);
        }
    }
    Ok([hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]])
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let samples: u64 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(400);
    let mut stiffnesses: Vec<f64> = args.map(|s| s.parse()).collect::<Result<_, _>>()?;
    if stiffnesses.is_empty() {
        stiffnesses = vec![8.0e5, 7.0e5, 6.0e5, 5.0e5, 4.0e5, 3.0e5];
    }
    println!("{samples} samples per workspace; targets: < 10 % | >= 15 %, 55 g less");
    println!(
        "{:>9} {:>7} {:>7} {:>8} {:>18} {:>9} {:>9}",
        "EI N.mm2", "1 seg", "3 segs", "off", "workspace mm", "55 g", "155 g"
    );
    for ei in stiffnesses {
        let p = SimParams {
            bending_stiffness_nmm2: ei,
            ..SimParams::default()
        };
        p.validate_ranges()?;
        let (one, three) = (top_bend(&p, 1)?, top_bend(&p, 3)?);
        let e0 = workspace(&p, 0.0, samples)?;
        let shrink = |g: f64| -> Result<f64, Box<dyn std::error::Error>> {
            let e = workspace(&p, g, samples)?;
            Ok(100.0 * (1.0 - e[0] * e[1] / (e0[0] * e0[1])))
        };
        println!(
            "{ei:>9.1e} {one:>6.1}° {three:>6.1}° {:>7.1}% {:>18} {:>8.1}% {:>8.1}%",
            100.0 * (one - three) / one,
            format!("{:.0} x {:.0} x {:.0}", e0[0], e0[1], e0[2]),
            shrink(55.0)?,
            shrink(155.0)?
        );
    }
    Ok(())
}
