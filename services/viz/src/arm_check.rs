//! Checks the scene's arm against the simulated rig's own body: the backbone
//! `paul_common::scene` draws from a simulated truth (its reported bends) is
//! the sim's `Arm::backbone` (its internal curvatures), point for point, bent
//! or straight.

use std::time::Duration;

use paul_common::config::SimParams;
use paul_common::msg::ChannelMode;
use paul_common::scene::{backbone_mm, RigGeometry};
use paul_twin::physics::Arm;

fn geometry(p: &SimParams) -> RigGeometry {
    RigGeometry {
        cube_side_mm: p.cube_side_mm,
        connector_length_mm: p.connector_length_mm,
        ..RigGeometry::default()
    }
}

fn compare(arm: &Arm) -> f64 {
    const PER_SEGMENT: usize = 9;
    let truth = arm.truth(1);
    let mut drawn = backbone_mm(&truth, &geometry(arm.params()));
    assert_eq!(
        drawn.pop(),
        Some(truth.spheres_mm.green),
        "the line ends at the beacon"
    );
    let body = arm.backbone(PER_SEGMENT);
    assert_eq!(drawn.len(), body.len());
    let dist =
        |a: &[f64; 3], b: &[f64; 3]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
    drawn
        .iter()
        .zip(&body)
        .map(|(d, b)| dist(d, b))
        .fold(0.0, f64::max)
}

#[test]
fn the_drawn_arm_follows_the_simulated_body() {
    let params = SimParams::default();
    let mut arm = Arm::new(&params, 3).unwrap();
    arm.set_quasi_static(true);
    assert!(compare(&arm) < 1e-6, "at rest: {}", compare(&arm));
    for c in [0, 4, 8] {
        arm.set_valve(c, ChannelMode::Inflate).unwrap();
    }
    arm.advance(Duration::from_millis(300));
    arm.set_valve(4, ChannelMode::Hold).unwrap();
    arm.advance(Duration::from_millis(300));
    arm.set_valves(&[ChannelMode::Hold; 9]).unwrap();
    arm.relax();
    let bend: f64 = arm.truth(1).segments.iter().map(|s| s.bend_deg.abs()).sum();
    assert!(bend > 10.0, "the arm bent: {bend} deg");
    let worst = compare(&arm);
    assert!(worst < 1e-6, "the drawn arm is {worst:.3} mm off the body");
}
