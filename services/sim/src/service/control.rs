//! Applying a `<ns>/sim/control` request to the running simulation: plain
//! code, no zenoh, so every fault injection is unit-tested.

use paul_common::msg::{
    BoardPlacement, BoardTruth, ErrorKind, ErrorReply, Occlusion, SimControl, SimFaults,
};

use super::plant::{ArmPlant, Faults};
use paul_twin::physics::Fault;
use paul_twin::render::{default_camera, default_cameras, Checkerboard, AIM_POINT};

/// A JSON error as a sentence for the reply.
pub fn parse_error(e: &serde_json::Error) -> String {
    format!(
        "{e}; expected e.g. {{\"op\":\"puncture\",\"channel\":3}}, {{\"op\":\"leak\",\"channel\":3,\"per_s\":0.01}}, \
         {{\"op\":\"occlude\",\"camera\":\"cam0\",\"sphere\":\"red\"}}, {{\"op\":\"payload\",\"grams\":130}}, {{\"op\":\"flow_noise\",\"relative\":0}}, {{\"op\":\"show_board\",\"board\":{{\"at\":\"mark\"}}}} or {{\"op\":\"faults\"}}"
    )
}

fn bad(detail: String) -> ErrorReply {
    ErrorReply::new(ErrorKind::BadRequest, detail)
}

/// Applies `req`; returns the faults now in force, or an error naming the field.
pub fn apply(
    req: &SimControl,
    plant: &mut ArmPlant,
    faults: &mut Faults,
) -> Result<SimFaults, ErrorReply> {
    let channels = plant.arm.channels();
    let check_channel = |c: usize| {
        if c < channels {
            Ok(())
        } else {
            Err(bad(format!(
                "field `channel`: channel {c} does not exist; the arm has channels 0 to {}",
                channels - 1
            )))
        }
    };
    match req {
        SimControl::Puncture { channel } => {
            check_channel(*channel)?;
            plant
                .arm
                .inject(Fault::Puncture { channel: *channel })
                .map_err(|e| bad(e.to_string()))?;
        }
        SimControl::Leak { channel, per_s } => {
            check_channel(*channel)?;
            if let Some(r) = per_s {
                if !(r.is_finite() && (0.0..=1.0).contains(r)) {
                    return Err(bad(format!(
                        "field `per_s`: expected a fraction of the air per second from 0 to 1, got {r}"
                    )));
                }
            }
            plant
                .arm
                .inject(Fault::SlowLeak {
                    channel: *channel,
                    per_s: *per_s,
                })
                .map_err(|e| bad(e.to_string()))?;
            let rate = per_s.unwrap_or(plant.arm.params().slow_leak_per_s);
            faults.leaking.retain(|(c, _)| c != channel);
            if rate > 0.0 {
                faults.leaking.push((*channel, rate));
                faults.leaking.sort_by_key(|(c, _)| *c);
            }
        }
        SimControl::Occlude { camera, sphere } | SimControl::Reveal { camera, sphere } => {
            if camera.is_empty() {
                return Err(bad(
                    "field `camera`: expected a camera name such as \"cam0\"".into(),
                ));
            }
            let o = Occlusion {
                camera: camera.clone(),
                sphere: *sphere,
            };
            if matches!(req, SimControl::Occlude { .. }) {
                faults.occluded.insert(o);
            } else {
                faults.occluded.remove(&o);
            }
        }
        SimControl::Payload { grams } => {
            if !(grams.is_finite() && (0.0..=500.0).contains(grams)) {
                return Err(bad(format!(
                    "field `grams`: expected a payload from 0 to 500 g, got {grams}"
                )));
            }
            plant.arm.set_payload_g(*grams);
        }
        SimControl::FlowNoise { relative } => {
            if !(relative.is_finite() && (0.0..=0.1).contains(relative)) {
                return Err(bad(format!(
                    "field `relative`: expected a relative std of the flow from 0 to 0.1 (as sim.flow_noise), got {relative}"
                )));
            }
            plant.arm.set_flow_noise(*relative);
        }
        SimControl::Faults => {}
        SimControl::ShowBoard { board } => faults.board = Some(place_board(board)?),
        SimControl::HideBoard => faults.board = None,
    }
    Ok(SimFaults {
        ok: true,
        punctured: plant.arm.punctured(),
        leaking: faults.leaking.clone(),
        occluded: faults.occluded.iter().cloned().collect(),
        payload_g: plant.arm.params().payload_g,
        flow_noise: plant.arm.params().flow_noise,
        board: faults.board,
    })
}

/// Where the board goes: in front of a virtual camera (`cam<N>`), or on the
/// calibration mark in view of every camera.
fn place_board(at: &BoardPlacement) -> Result<BoardTruth, ErrorReply> {
    let board = Checkerboard::default();
    let pose = match at {
        BoardPlacement::Camera {
            camera,
            distance_mm,
            offset_mm,
            tilt_deg,
            spin_deg,
        } => {
            let cam = camera
                .strip_prefix("cam")
                .and_then(|n| n.parse::<usize>().ok())
                .and_then(default_camera)
                .ok_or_else(|| {
                    bad(format!(
                        "field `camera`: the simulated rig has cameras cam0 and cam1, got {camera:?}"
                    ))
                })?;
            if !(distance_mm.is_finite() && (200.0..=2000.0).contains(distance_mm)) {
                return Err(bad(format!(
                    "field `distance_mm`: expected 200 to 2000 mm, got {distance_mm}"
                )));
            }
            let finite = offset_mm.iter().chain(tilt_deg).all(|v| v.is_finite());
            if !finite || !spin_deg.is_finite() || tilt_deg.iter().any(|t| t.abs() > 80.0) {
                return Err(bad(
                    "fields `offset_mm`, `tilt_deg`, `spin_deg`: expected finite numbers, tilts within ±80°"
                        .into(),
                ));
            }
            board.in_front_of(&cam, *distance_mm, *offset_mm, *tilt_deg, *spin_deg)
        }
        BoardPlacement::Mark => board.on_mark(&default_cameras(), AIM_POINT),
    };
    Ok(pose.into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use paul_common::config::SimParams;
    use paul_common::msg::Sphere;

    fn plant() -> ArmPlant {
        ArmPlant::new(paul_twin::physics::Arm::new(&SimParams::default(), 3).unwrap())
    }

    #[test]
    fn the_board_is_shown_in_view_and_taken_away() {
        let (mut p, mut f) = (plant(), Faults::default());
        let show = |at| SimControl::ShowBoard { board: at };
        let r = apply(
            &show(BoardPlacement::Camera {
                camera: "cam1".into(),
                distance_mm: 600.0,
                offset_mm: [0.0, 0.0],
                tilt_deg: [15.0, -10.0],
                spin_deg: 0.0,
            }),
            &mut p,
            &mut f,
        )
        .unwrap();
        let b = r.board.expect("the board is shown");
        assert_eq!(p.truth(0, &f).board, Some(b));
        // In front of cam1: every corner in its view.
        let cam = default_camera(1).unwrap();
        let view = Checkerboard::default().view(&cam, &b.into());
        assert!(view.all_visible, "{view:?}");
        // On the mark: seen by both cameras.
        let r = apply(&show(BoardPlacement::Mark), &mut p, &mut f).unwrap();
        for cam in default_cameras() {
            let view = Checkerboard::default().view(&cam, &r.board.unwrap().into());
            assert!(view.all_visible, "{view:?}");
        }
        let r = apply(&SimControl::HideBoard, &mut p, &mut f).unwrap();
        assert!(r.board.is_none() && p.truth(0, &f).board.is_none());
        let e = apply(
            &show(BoardPlacement::Camera {
                camera: "cam7".into(),
                distance_mm: 600.0,
                offset_mm: [0.0, 0.0],
                tilt_deg: [0.0, 0.0],
                spin_deg: 0.0,
            }),
            &mut p,
            &mut f,
        )
        .unwrap_err();
        assert!(e.detail.contains("`camera`"), "{e:?}");
    }

    #[test]
    fn puncture_shows_in_faults_and_truth() {
        let (mut p, mut f) = (plant(), Faults::default());
        let r = apply(&SimControl::Puncture { channel: 4 }, &mut p, &mut f).unwrap();
        assert_eq!(r.punctured, vec![4]);
        assert_eq!(p.truth(0, &f).punctured, vec![4]);
    }

    #[test]
    fn a_channel_that_does_not_exist_is_refused() {
        let (mut p, mut f) = (plant(), Faults::default());
        let e = apply(&SimControl::Puncture { channel: 9 }, &mut p, &mut f).unwrap_err();
        assert!(
            e.detail.contains("`channel`") && e.detail.contains("0 to 8"),
            "{e:?}"
        );
        let e = apply(
            &SimControl::Leak {
                channel: 12,
                per_s: None,
            },
            &mut p,
            &mut f,
        )
        .unwrap_err();
        assert!(e.detail.contains("`channel`"), "{e:?}");
        assert!(p.arm.punctured().is_empty());
    }

    #[test]
    fn occlusion_comes_and_goes_and_bad_spheres_are_named() {
        let (mut p, mut f) = (plant(), Faults::default());
        let occ = SimControl::Occlude {
            camera: "cam0".into(),
            sphere: Sphere::Red,
        };
        apply(&occ, &mut p, &mut f).unwrap();
        assert_eq!(p.truth(0, &f).occluded.len(), 1);
        let rev = SimControl::Reveal {
            camera: "cam0".into(),
            sphere: Sphere::Red,
        };
        apply(&rev, &mut p, &mut f).unwrap();
        assert!(p.truth(0, &f).occluded.is_empty());
        let bad = r#"{"op":"occlude","camera":"cam0","sphere":"purple"}"#;
        let e = serde_json::from_str::<SimControl>(bad).unwrap_err();
        assert!(parse_error(&e).contains("purple"), "{e:?}");
    }

    #[test]
    fn flow_noise_is_set_reported_and_checked() {
        let (mut p, mut f) = (plant(), Faults::default());
        let was = apply(&SimControl::Faults, &mut p, &mut f)
            .unwrap()
            .flow_noise;
        let r = apply(&SimControl::FlowNoise { relative: 0.0 }, &mut p, &mut f).unwrap();
        assert_eq!(r.flow_noise, 0.0);
        let r = apply(&SimControl::FlowNoise { relative: was }, &mut p, &mut f).unwrap();
        assert_eq!(r.flow_noise, was);
        for wrong in [-0.01, 0.5, f64::NAN] {
            let e = apply(&SimControl::FlowNoise { relative: wrong }, &mut p, &mut f).unwrap_err();
            assert!(e.detail.contains("field `relative`"), "{e:?}");
        }
        assert_eq!(
            p.arm.params().flow_noise,
            was,
            "a refused request changes nothing"
        );
    }

    #[test]
    fn payload_and_leak_are_reported() {
        let (mut p, mut f) = (plant(), Faults::default());
        let r = apply(&SimControl::Payload { grams: 155.0 }, &mut p, &mut f).unwrap();
        assert_eq!(r.payload_g, 155.0);
        assert!(apply(&SimControl::Payload { grams: -1.0 }, &mut p, &mut f).is_err());
        let r = apply(
            &SimControl::Leak {
                channel: 2,
                per_s: Some(0.02),
            },
            &mut p,
            &mut f,
        )
        .unwrap();
        assert_eq!(r.leaking, vec![(2, 0.02)]);
        let r = apply(
            &SimControl::Leak {
                channel: 2,
                per_s: Some(0.0),
            },
            &mut p,
            &mut f,
        )
        .unwrap();
        assert!(r.leaking.is_empty());
    }
}
