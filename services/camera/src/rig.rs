//! What one camera process takes from the rig file: its `[[cameras]]`
//! entry, its zenoh listen endpoint (several camera processes run at once),
//! its virtual camera on a simulated rig, and the calibration file in use.

use std::path::PathBuf;

use paul_common::config::{CameraSection, LoadedConfig};
use paul_common::msg::CalibrationInUse;
use paul_twin::render::{default_camera, Camera};

/// The `[[cameras]]` entry named `cam`, or an error listing the names there are.
pub fn camera_section<'a>(cfg: &'a LoadedConfig, cam: &str) -> Result<&'a CameraSection, String> {
    cfg.rig
        .cameras
        .iter()
        .find(|c| c.name == cam)
        .ok_or_else(|| {
            let names: Vec<&str> = cfg.rig.cameras.iter().map(|c| c.name.as_str()).collect();
            format!(
            "--camera {cam:?}: the rig file {} has no such [[cameras]] entry (it has {names:?})",
            cfg.path.display()
        )
        })
}

/// Where camera `cam` listens for zenoh peers: `[zenoh.listen] camera-<cam>`
/// when the rig file names one; else `[zenoh.listen] camera` for the first
/// camera of `[[cameras]]`, and the same host on a free port (0) for the
/// others (they connect out to every service, so they need no fixed port).
pub fn listen_endpoint(cfg: &LoadedConfig, cam: &str) -> Option<String> {
    let listen = &cfg.rig.zenoh.listen;
    if let Some(ep) = listen.get(&format!("camera-{cam}")) {
        return Some(ep.clone());
    }
    let shared = listen.get("camera")?;
    let first = cfg.rig.cameras.first().is_some_and(|c| c.name == cam);
    if first {
        return Some(shared.clone());
    }
    let (host, _port) = shared.rsplit_once(':')?;
    Some(format!("{host}:0"))
}

/// The simulated rig's virtual camera for `cam`: `cam<N>` is
/// `paul_twin::render::default_camera(N)`; another name takes the camera of
/// its position in `[[cameras]]`.
pub fn virtual_camera(cfg: &LoadedConfig, cam: &str) -> Option<(usize, Camera)> {
    let index = cam
        .strip_prefix("cam")
        .and_then(|n| n.parse::<usize>().ok())
        .filter(|&n| default_camera(n).is_some())
        .or_else(|| cfg.rig.cameras.iter().position(|c| c.name == cam))?;
    default_camera(index).map(|c| (index, c))
}

/// The calibration file of the rig, resolved against the rig file.
pub fn calibration_file(cfg: &LoadedConfig) -> Option<PathBuf> {
    cfg.rig.calibration.file.as_ref().map(|f| cfg.resolve(f))
}

/// Whether the calibration file exists, reads as OpenCV YAML and has an
/// entry for `cam` (a top-level key `cam` or starting with `cam_`, or a
/// `cameras` sequence entry named `cam`).
pub fn calibration_in_use(cfg: &LoadedConfig, cam: &str) -> CalibrationInUse {
    let Some(file) = calibration_file(cfg) else {
        return CalibrationInUse {
            file: None,
            readable: false,
            has_camera: false,
            problem: Some("the rig file names no [calibration] file".into()),
        };
    };
    let shown = file.display().to_string();
    let mut out = CalibrationInUse {
        file: Some(shown.clone()),
        readable: false,
        has_camera: false,
        problem: None,
    };
    if !file.is_file() {
        out.problem = Some(format!("{shown} does not exist: run `paulctl calibrate`"));
        return out;
    }
    match yaml_keys(&shown) {
        Ok(keys) => {
            out.readable = true;
            let prefix = format!("{cam}_");
            out.has_camera = keys.iter().any(|k| k == cam || k.starts_with(&prefix));
            if !out.has_camera {
                out.problem = Some(format!("{shown} has no entry for camera {cam}"));
            }
        }
        Err(e) => out.problem = Some(format!("{shown} is not readable OpenCV YAML: {e}")),
    }
    out
}

/// The top-level keys of an OpenCV `FileStorage` file.
fn yaml_keys(file: &str) -> opencv::Result<Vec<String>> {
    use opencv::core::{FileStorage, FileStorage_Mode};
    use opencv::prelude::*;
    let fs = FileStorage::new_def(file, FileStorage_Mode::READ as i32)?;
    if !fs.is_opened()? {
        return Err(opencv::Error::new(
            opencv::core::StsError,
            "cannot open it".to_string(),
        ));
    }
    let mut keys: Vec<String> = fs.root_def()?.keys()?.iter().collect();
    // The triangulator's layout: `cameras:` a sequence of maps with `name`.
    let cameras = fs.get("cameras")?;
    if cameras.is_seq()? {
        for i in 0..cameras.size()? as i32 {
            let name = cameras.at(i)?.get("name")?;
            if name.is_string()? {
                keys.push(name.string()?);
            }
        }
    }
    Ok(keys)
}

#[cfg(test)]
mod tests {
    use super::*;
    use paul_common::RigConfig;

    fn cfg(extra: &str) -> LoadedConfig {
        let text = format!(
            r#"
[rig]
id = "t"
[zenoh]
mode = "peer"
multicast_scouting = false
connect = []
[zenoh.listen]
camera = "tcp/127.0.0.1:7452"
{extra}
[[cameras]]
name = "cam0"
source = "sim"
[[cameras]]
name = "cam1"
source = "sim"
[[cameras]]
name = "side"
source = "sim"
"#
        );
        LoadedConfig {
            path: PathBuf::from("/rig/rig.toml"),
            rig: RigConfig::from_toml(&text).unwrap(),
        }
    }

    #[test]
    fn each_camera_process_gets_its_own_endpoint() {
        let c = cfg("");
        assert_eq!(
            listen_endpoint(&c, "cam0").as_deref(),
            Some("tcp/127.0.0.1:7452")
        );
        assert_eq!(
            listen_endpoint(&c, "cam1").as_deref(),
            Some("tcp/127.0.0.1:0")
        );
        let c = cfg(r#"camera-cam1 = "tcp/127.0.0.1:7460""#);
        assert_eq!(
            listen_endpoint(&c, "cam1").as_deref(),
            Some("tcp/127.0.0.1:7460")
        );
    }

    #[test]
    fn virtual_cameras_follow_the_names() {
        let c = cfg("");
        assert_eq!(virtual_camera(&c, "cam1").map(|v| v.0), Some(1));
        assert_eq!(virtual_camera(&c, "cam0").map(|v| v.0), Some(0));
        // `side` is third in the list and there are two virtual cameras.
        assert!(virtual_camera(&c, "side").is_none());
        assert!(camera_section(&c, "cam9").unwrap_err().contains("cam1"));
    }

    #[test]
    fn calibration_reports_a_missing_file_and_a_present_camera() {
        let dir = std::env::temp_dir().join(format!("paul-camera-cal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut c = cfg("");
        c.path = dir.join("rig.toml");
        c.rig.calibration.file = Some("cal.yaml".into());
        let missing = calibration_in_use(&c, "cam0");
        assert!(!missing.readable && missing.problem.unwrap().contains("does not exist"));
        std::fs::write(
            dir.join("cal.yaml"),
            "%YAML:1.0\n---\ncam0_camera_matrix: !!opencv-matrix\n   rows: 1\n   cols: 1\n   dt: d\n   data: [ 1. ]\n",
        )
        .unwrap();
        let ok = calibration_in_use(&c, "cam0");
        assert!(ok.readable && ok.has_camera, "{ok:?}");
        let other = calibration_in_use(&c, "cam1");
        assert!(other.readable && !other.has_camera, "{other:?}");
        // The triangulator's file: a `cameras` sequence with names.
        std::fs::write(
            dir.join("cal.yaml"),
            "%YAML:1.0\n---\nrig: t\ncameras:\n   -\n      name: cam1\n      image_width: 1920\n",
        )
        .unwrap();
        assert!(calibration_in_use(&c, "cam1").has_camera);
        assert!(!calibration_in_use(&c, "cam0").has_camera);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
