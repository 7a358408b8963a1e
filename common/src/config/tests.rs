//! Tests of rig-config parsing and validation.

use super::*;

const MINIMAL: &str = r#"
[rig]
id = "test-rig"
"#;

#[test]
fn minimal_file_gets_the_papers_defaults() {
    let c = RigConfig::from_toml(MINIMAL).unwrap();
    assert_eq!(c.rig.namespace, "paul");
    assert_eq!(c.rig.t_max_ms, 1000.0);
    assert_eq!(c.arm.channels(), 9);
    assert_eq!(c.safety.deflation_factor, 1.45);
    assert_eq!(c.safety.transition_factor, 1.2);
    assert_eq!(c.safety.budget_ms, 1000.0);
    assert!(!c.safety.fill_together);
    assert!(!c.safety.bench_limits().fill_together);
    assert_eq!(c.zenoh.mode, ZenohMode::Peer);
    assert!(!c.zenoh.multicast_scouting);
}

#[test]
fn bladders_fill_together_only_when_asked() {
    let on = format!("{MINIMAL}[safety]\nbudget_ms = 1000.0\nmax_inflated_per_segment = 2\ndeflation_factor = 1.45\ntransition_factor = 1.2\nheartbeat_timeout_ms = 150\nfill_together = true\n");
    let c = RigConfig::from_toml(&on).unwrap();
    assert!(c.safety.fill_together);
    assert!(c.safety.bench_limits().fill_together);
}

#[test]
fn unknown_key_is_named() {
    let err = RigConfig::from_toml("[rig]\nid = \"x\"\ncolour = 3\n").unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("colour"), "{msg}");
    assert!(!msg.contains('\n'), "one line: {msg}");
}

#[test]
fn out_of_range_value_names_field_and_range() {
    let err = RigConfig::from_toml("[rig]\nid = \"x\"\n[safety]\nbudget_ms = 1600.0\nmax_inflated_per_segment = 2\ndeflation_factor = 1.45\ntransition_factor = 1.2\nheartbeat_timeout_ms = 300\n").unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("safety.budget_ms"), "{msg}");
    assert!(msg.contains("1500"), "{msg}");
}

#[test]
fn wrong_type_is_reported() {
    let err = RigConfig::from_toml("[rig]\nid = \"x\"\nt_max_ms = \"long\"\n").unwrap_err();
    assert!(err.to_string().contains("t_max_ms"), "{err}");
}

#[test]
fn due_erasing_baud_is_refused() {
    let err =
        RigConfig::from_toml("[rig]\nid = \"x\"\n[valves]\nport = \"/dev/x\"\nbaud = 1200\nheartbeat_ms = 50\nstate_period_ms = 100\n")
            .unwrap_err();
    let err = err.to_string();
    assert!(
        err.contains("baud = 1200") && err.contains("erases its flash"),
        "{err}"
    );
}

#[test]
fn bad_endpoint_and_mode_are_refused() {
    let err = RigConfig::from_toml(
        "[rig]\nid = \"x\"\n[zenoh]\nmode = \"peer\"\nlisten = { sim = \"127.0.0.1:7447\" }\nconnect = []\nmulticast_scouting = false\n",
    )
    .unwrap_err();
    assert!(err.to_string().contains("zenoh.listen.sim"), "{err}");
    let err = RigConfig::from_toml(
        "[rig]\nid = \"x\"\n[zenoh]\nmode = \"bridge\"\nlisten = {}\nconnect = []\nmulticast_scouting = false\n",
    )
    .unwrap_err();
    assert!(
        err.to_string().contains("mode") && err.to_string().contains("bridge"),
        "{err}"
    );
}

#[test]
fn load_names_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("rig.toml");
    std::fs::write(&p, "[rig]\nid = 3\n").unwrap();
    let err = RigConfig::load(&p).unwrap_err().to_string();
    assert!(err.contains("rig.toml"), "{err}");
    let err = RigConfig::load(&dir.path().join("missing.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("missing.toml"), "{err}");
}

#[test]
fn shipped_configs_are_valid() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy");
    for name in ["sim.toml", "paul.toml"] {
        let p = root.join(name);
        if let Err(e) = RigConfig::load(&p) {
            panic!("{name}: {e}");
        }
    }
}

#[test]
fn the_default_heartbeat_beats_six_times_per_timeout_and_a_slow_one_is_refused() {
    let c = RigConfig::from_toml(MINIMAL).unwrap();
    assert_eq!(c.safety.heartbeat_timeout_ms, 150);
    assert_eq!(c.valves.heartbeat_ms * 6, c.safety.heartbeat_timeout_ms);
    assert_eq!(c.safety.bench_limits().heartbeat_timeout_ms, 150);
    let slow = format!("{MINIMAL}[valves]\nport = \"/dev/x\"\nbaud = 115200\nheartbeat_ms = 80\nstate_period_ms = 100\n");
    let err = RigConfig::from_toml(&slow).unwrap_err().to_string();
    assert!(err.contains("valves.heartbeat_ms"), "{err}");
    assert!(
        err.contains("half of safety.heartbeat_timeout_ms (150 ms)"),
        "{err}"
    );
}
