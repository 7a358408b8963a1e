//! A lab's own Python program moves the arm: the whole simulated rig up
//! (`paulctl up`: cameras, triangulator, solver with the shipped dataset,
//! the motion service), then `examples/python/move.py` (the `eclipse-zenoh`
//! client, none of our code) asks `<ns>/motion/move` for a closed-loop move
//! through the cameras, and `examples/python/random_moves.py` makes three
//! more to random reachable targets, judged by the simulated truth, and
//! `examples/python/shape_path.py` draws a small triangle open loop.

use std::process::{Command, Stdio};
use std::time::Duration;

use paul_common::msg::{MoveEnd, MoveReport};
use paul_integration::*;

#[test]
fn a_python_client_moves_the_arm_closed_loop_through_the_cameras() {
    let _turn = crate::alone();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = sim_config(d);
    let log = std::fs::File::create(d.join("up.log")).unwrap();
    let _up = Guard(
        Command::new(bin("paulctl"))
            .args(["up", "--bin-dir"])
            .arg(bin_dir())
            .arg("--config")
            .arg(&cfg)
            .stdout(Stdio::from(log.try_clone().unwrap()))
            .stderr(Stdio::from(log))
            .spawn()
            .unwrap(),
    );
    let up = wait_until(Duration::from_secs(120), || {
        std::fs::read_to_string(d.join("up.log"))
            .unwrap_or_default()
            .lines()
            .any(|l| l.starts_with("rig ") && l.contains(" up in"))
    });
    assert!(
        up,
        "the rig did not come up:\n{}",
        std::fs::read_to_string(d.join("up.log")).unwrap_or_default()
    );
    let python = |script: &str, args: &[&str]| {
        run_with_timeout(
            Command::new("python3")
                .arg(root().join("examples/python").join(script))
                .arg("--config")
                .arg(&cfg)
                .args(args),
            Duration::from_secs(600),
        )
    };

    let o = python("move.py", &["--position", "20,-30,-375"]);
    assert!(o.status.success(), "{}", output_text(&o));
    let first_line = String::from_utf8_lossy(&o.stdout)
        .lines()
        .next()
        .unwrap()
        .to_string();
    let r: MoveReport = serde_json::from_str(&first_line).unwrap();
    assert!(
        !matches!(r.end, MoveEnd::Stopped(_) | MoveEnd::Unreachable),
        "{r:?}"
    );
    let (open, last) = (r.open_loop().unwrap(), r.last().unwrap());
    println!(
        "move.py: open loop {:.2} mm, then {:.2} mm after {} steps ({:?})",
        open.error_mm,
        last.error_mm,
        r.steps.len(),
        r.end
    );
    assert!(last.error_mm <= 2.0, "{r:?}");
    assert!(
        last.error_mm <= open.error_mm + 0.1,
        "a closed-loop move ends no worse than its open-loop step: {r:?}"
    );

    let o = python("random_moves.py", &["--targets", "3", "--seed", "7"]);
    assert!(o.status.success(), "{}", output_text(&o));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    println!("{out}");
    let summary: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    let mean = summary["summary"]["truth_mean_mm"].as_f64().unwrap();
    let max = summary["summary"]["truth_max_mm"].as_f64().unwrap();
    assert!(mean <= 1.5 && max <= 3.0, "{summary}");
    for line in out.lines().filter(|l| l.contains("open_loop_error_mm")) {
        let m: serde_json::Value = serde_json::from_str(line).unwrap();
        let (open, last) = (
            m["open_loop_error_mm"].as_f64().unwrap(),
            m["measured_error_mm"].as_f64().unwrap(),
        );
        assert!(last <= open + 0.1, "ended worse than its open loop: {m}");
    }

    let o = python(
        "shape_path.py",
        &[
            "--shape",
            "triangle",
            "--size",
            "40",
            "--points",
            "3",
            "--open-loop",
        ],
    );
    assert!(o.status.success(), "{}", output_text(&o));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    println!("{out}");
    let summary: serde_json::Value = serde_json::from_str(out.lines().last().unwrap()).unwrap();
    let s = &summary["summary"];
    assert_eq!(s["moved"].as_u64(), Some(3), "{summary}");
    // Each point is judged by the truth at its last step's stamp: the
    // cameras saw the same settled pose, within their accuracy.
    let (truth, measured) = (
        s["truth_mean_mm"].as_f64().unwrap(),
        s["measured_mean_mm"].as_f64().unwrap(),
    );
    assert!((truth - measured).abs() <= 1.0, "{summary}");
}
