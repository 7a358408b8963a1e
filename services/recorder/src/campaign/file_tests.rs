//! Tests of the campaign file: create, recover after a kill, resume.

use super::*;
use paul_common::dataset::read_dataset;
use paul_common::msg::{PoseSource, Protocol, SampleMeta, SampleSource, Spheres};

fn request(out: &Path) -> CampaignRequest {
    CampaignRequest {
        samples: 10,
        t_max_ms: 1000.0,
        seed: 4,
        strategy: Default::default(),
        out: out.to_path_buf(),
        payload_g: None,
        protocol: Protocol::Ours,
        pose_source: PoseSource::Truth,
        dataset: None,
        settle: None,
        wait_s: None,
    }
}

fn info() -> DatasetInfo {
    DatasetInfo::new("sim-paul", "c1", SampleSource::Truth, 1000.0)
}

fn sample(index: u64) -> DatasetSample {
    DatasetSample {
        rig: "sim-paul".into(),
        dataset: "c1".into(),
        index,
        stamp_ns: 1_000 + index,
        t_max_ms: 1000.0,
        times_pct: vec![1.0; 9],
        position_mm: [0.0, 0.0, -390.0],
        quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
        euler_zyx_deg: [0.0; 3],
        spheres_mm: Spheres::default(),
        reprojection_px: 0.0,
        settle_ms: 500.0,
        meta: SampleMeta {
            pressure_bar: 1.2,
            temperature_c: 21.0,
            payload_g: 0.0,
        },
        source: SampleSource::Truth,
    }
}

const T: &str = "paul/dataset/sample";
const E: &str = "paul/recorder/progress";

#[test]
fn a_killed_campaign_is_recovered_and_resumed_without_loss() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("c1.mcap");
    let mut f = CampaignFile::create(&path, &info(), &request(&path), T, E).unwrap();
    for i in 0..3 {
        f.write_sample(&sample(i)).unwrap();
    }
    let ev = CampaignEvent::Discarded {
        index: 3,
        reason: "no pose".into(),
        stamp_ns: 9,
    };
    f.write_event(&ev).unwrap();
    f.write_sample(&sample(4)).unwrap();
    std::mem::forget(f); // killed

    let rec = CampaignFile::recover(&path).unwrap();
    assert!(rec.truncated);
    assert_eq!(rec.samples.len(), 4);
    assert_eq!(rec.events, vec![ev.clone()]);
    assert_eq!(rec.request, request(&path));

    let (mut f, rec) = CampaignFile::resume(&path, T, E).unwrap();
    assert_eq!(rec.samples.len(), 4);
    f.write_sample(&sample(5)).unwrap();
    f.finish().unwrap();
    let d = read_dataset(&path).unwrap();
    assert!(d.report.is_complete());
    let idx: Vec<u64> = d.samples.iter().map(|s| s.index).collect();
    assert_eq!(idx, vec![0, 1, 2, 4, 5]);
    assert_eq!(d.report.info.unwrap().source, SampleSource::Truth);
    // The interrupted file is kept beside it.
    let kept = dir.path().join("c1.interrupted-1.mcap");
    assert_eq!(read_dataset(&kept).unwrap().samples.len(), 4);
    let again = CampaignFile::recover(&path).unwrap();
    assert_eq!(again.events, vec![ev]);
}

#[test]
fn a_campaign_never_replaces_a_file_and_a_foreign_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.mcap");
    std::fs::write(&path, b"not mcap").unwrap();
    assert!(CampaignFile::create(&path, &info(), &request(&path), T, E).is_err());
    let err = CampaignFile::recover(&path).unwrap_err().to_string();
    assert!(err.contains("x.mcap"), "{err}");
}

#[test]
fn each_sample_carries_the_live_views_scene() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scene.mcap");
    let mut f = CampaignFile::create(&path, &info(), &request(&path), T, E).unwrap();
    for i in 0..2 {
        f.write_sample(&sample(i)).unwrap();
    }
    f.finish().unwrap();
    let raw = read_raw(&path).unwrap();
    let of = |topic: &str| {
        raw.messages
            .iter()
            .filter(|m| m.topic == topic)
            .map(|m| m.schema.as_str())
            .collect::<Vec<_>>()
    };
    assert_eq!(of("paul/viz/scene"), ["foxglove.SceneUpdate"; 2]);
    assert_eq!(of("paul/viz/pose"), ["foxglove.PoseInFrame"; 2]);
    // The dataset reads as before.
    let rec = CampaignFile::recover(&path).unwrap();
    assert_eq!(rec.samples.len(), 2);
    assert_eq!(read_dataset(&path).unwrap().samples.len(), 2);
}
