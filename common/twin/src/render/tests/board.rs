//! The checkerboard: its pattern sits exactly where the ground-truth corners
//! say, through the distortion, and visibility is reported honestly.

use crate::render::{
    default_cameras, BoardPose, CameraRenderer, Checkerboard, Frame, RenderParams, AIM_POINT,
};

fn grey(frame: &Frame, x: f64, y: f64) -> f64 {
    let p = frame.bgr(x.round() as u32, y.round() as u32);
    p.iter().map(|&v| v as f64).sum::<f64>() / 3.0
}

/// Renders the board at a tilted pose in front of camera `cam`.
fn setup(
    cam: usize,
    tilt: [f64; 2],
    roll: f64,
) -> (
    CameraRenderer,
    Checkerboard,
    BoardPose,
    Frame,
    Vec<[f64; 2]>,
) {
    let r =
        CameraRenderer::new(default_cameras()[cam].clone(), RenderParams::with_seed(1)).unwrap();
    let board = Checkerboard::default();
    let pose = BoardPose::facing(&board, r.camera(), AIM_POINT, tilt, roll);
    let mut frame = Frame::new(0, 0);
    let view = r.render_checkerboard(&board, &pose, 0, &mut frame).unwrap();
    assert!(view.all_visible);
    assert_eq!(view.corners_px.len(), 70);
    assert_eq!(board.pattern_size(), (10, 7));
    (r, board, pose, frame, view.corners_px)
}

#[test]
fn squares_around_each_corner_have_the_right_parity() {
    for (cam, tilt, roll) in [(0, [25.0, -20.0], 10.0), (1, [-30.0, 15.0], -25.0)] {
        let (r, board, pose, frame, corners) = setup(cam, tilt, roll);
        let s = board.square_mm;
        for (j, i) in [(0, 0), (0, 9), (6, 0), (6, 9), (3, 4), (2, 7)] {
            let k = j * 10 + i;
            let truth = r
                .camera()
                .project(pose.to_rig([i as f64 * s, j as f64 * s, 0.0]))
                .unwrap();
            assert!(
                (corners[k][0] - truth[0]).abs() < 1e-9 && (corners[k][1] - truth[1]).abs() < 1e-9
            );
            // The square whose top-left corner is this one is black when i + j is even.
            let even = (i + j) % 2 == 0;
            for (dx, dy) in [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)] {
                let p = pose.to_rig([i as f64 * s + 2.5 * dx, j as f64 * s + 2.5 * dy, 0.0]);
                let px = r.camera().project(p).unwrap();
                let dark = grey(&frame, px[0], px[1]) < 100.0;
                let same_as_top_left = dx * dy > 0.0;
                assert_eq!(
                    dark,
                    even == same_as_top_left,
                    "corner ({i},{j}) quadrant ({dx},{dy})"
                );
            }
        }
    }
}

#[test]
fn edges_lie_where_the_camera_model_puts_them() {
    let (r, board, pose, frame, _) = setup(0, [20.0, 10.0], 0.0);
    let s = board.square_mm;
    let mut worst: f64 = 0.0;
    // Horizontal-ish edges between rows j − 1 and j, halfway along square i.
    for (i, j) in [(1, 1), (4, 3), (8, 5), (5, 6), (9, 2)] {
        let e = [(i as f64 + 0.5) * s, j as f64 * s, 0.0];
        let pe = r.camera().project(pose.to_rig(e)).unwrap();
        let pf = r
            .camera()
            .project(pose.to_rig([e[0] + 1.0, e[1], 0.0]))
            .unwrap();
        let x = pe[0].round();
        let expected = pe[1] + (x - pe[0]) * (pf[1] - pe[1]) / (pf[0] - pe[0]);
        // Down column x, each pixel's value is the fraction of it on the
        // top side of the edge: summed, they give the edge's position.
        let lo = (expected - 6.0).round();
        let profile: Vec<f64> = (0..13).map(|k| grey(&frame, x, lo + k as f64)).collect();
        let (top, bottom) = (
            (profile[0] + profile[1]) / 2.0,
            (profile[11] + profile[12]) / 2.0,
        );
        assert!(
            (top - bottom).abs() > 100.0,
            "an edge between a black and a white square"
        );
        let found = lo - 0.5
            + profile
                .iter()
                .map(|v| (v - bottom) / (top - bottom))
                .sum::<f64>();
        worst = worst.max((found - expected).abs());
    }
    assert!(
        worst < 0.3,
        "an edge is {worst} px from where the model puts it"
    );
}

#[test]
fn a_board_turned_away_or_out_of_view_is_not_all_visible() {
    let r = CameraRenderer::new(default_cameras()[1].clone(), RenderParams::with_seed(2)).unwrap();
    let board = Checkerboard::default();
    let mut frame = Frame::new(0, 0);
    let away = BoardPose::facing(&board, r.camera(), AIM_POINT, [0.0, 180.0], 0.0);
    assert!(
        !r.render_checkerboard(&board, &away, 0, &mut frame)
            .unwrap()
            .all_visible
    );
    let off = BoardPose::facing(&board, r.camera(), [-400.0, -400.0, 400.0], [0.0, 0.0], 0.0);
    assert!(
        !r.render_checkerboard(&board, &off, 0, &mut frame)
            .unwrap()
            .all_visible
    );
}
