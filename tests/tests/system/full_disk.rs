//! A full disk under the recorder: as root, the test mounts a small tmpfs
//! of its own, runs a campaign (poses from the simulated truth, 10× real
//! time) into it until it fills, then a recording into a second one until
//! that fills. The recorder must stop each cleanly with an error that says the disk is full (no crash, no hang:
//! it still answers afterwards), and the file so far must read back, with
//! our reader and with the Python `mcap` reader. Not root (no mount): the
//! test says loudly that it was skipped. The tmpfs is unmounted when the
//! test ends, failed or not.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use paul_common::dataset::{read_dataset, read_raw};
use paul_integration::*;

/// A tmpfs mounted by the test, unmounted when dropped.
struct Tmpfs(PathBuf);

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let plain = Command::new("umount").arg(&self.0).status();
        if !matches!(plain, Ok(s) if s.success()) {
            // busy (a file still open): detach it now, freed when closed
            let lazy = Command::new("umount").arg("-l").arg(&self.0).status();
            eprintln!("full_disk: umount {} (lazy): {lazy:?}", self.0.display());
        }
    }
}

/// Mounts a tmpfs of `size` at `dir`; `None`, said loudly, when that is
/// impossible (not root, no mount).
fn small_disk(dir: &Path, size: &str) -> Option<Tmpfs> {
    std::fs::create_dir_all(dir).unwrap();
    let uid = Command::new("id").arg("-u").output().unwrap();
    let skip = |why: String| {
        eprintln!("\n*** SKIPPED full_disk: {why}; the full-disk behaviour was NOT tested ***\n");
        println!("SKIPPED full_disk: {why}");
    };
    if String::from_utf8_lossy(&uid.stdout).trim() != "0" {
        skip("not root, so no tmpfs can be mounted".into());
        return None;
    }
    let out = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
        .arg(dir)
        .output()
        .unwrap();
    if !out.status.success() {
        skip(format!(
            "mount -t tmpfs failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        ));
        return None;
    }
    Some(Tmpfs(dir.to_path_buf()))
}

fn paulctl(cfg: &Path, args: &[&str]) -> Output {
    let mut cmd = Command::new(bin("paulctl"));
    cmd.args(args).arg("--config").arg(cfg);
    run_with_timeout(&mut cmd, Duration::from_secs(300))
}

/// The JSON a `paulctl ... --json` printed: the whole output, or (a
/// followed campaign prints one line per update) its last line.
fn json(out: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(&text)
        .or_else(|_| serde_json::from_str(text.lines().last().unwrap_or("null")))
        .unwrap_or_else(|e| panic!("{e}: {out:?}"))
}

/// How many messages of `topic` the Python `mcap` reader finds in `file`
/// (failing the test when it cannot read the file).
fn python_count(file: &Path, topic: &str) -> usize {
    let script = "import sys\nfrom mcap.reader import make_reader\nn=0\nwith open(sys.argv[1],'rb') as f:\n    for _s, c, _m in make_reader(f).iter_messages():\n        n+=c.topic==sys.argv[2]\nprint(n)";
    let out = Command::new("python3")
        .args(["-c", script])
        .arg(file)
        .arg(topic)
        .output()
        .expect("python3");
    assert!(
        out.status.success(),
        "python mcap cannot read {file:?}: {out:?}"
    );
    String::from_utf8_lossy(&out.stdout).trim().parse().unwrap()
}

fn says_full(error: &str) -> bool {
    error.contains("No space left") || error.contains("disk is full")
}

#[test]
fn a_full_disk_stops_the_recorder_cleanly_and_the_file_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let Some(disk) = small_disk(&d.join("small"), "64k") else {
        return;
    };
    let (cfg, [_sim, _valves, mut recorder]) = crate::protocols::campaign_rig(d);
    let log = |name: &str| std::fs::read_to_string(d.join(name)).unwrap_or_default();
    let connected = wait_for(Duration::from_secs(60), Duration::from_millis(200), || {
        let out = paulctl(&cfg, &["valves", "state", "--json"]);
        (out.status.success() && json(&out)["connected"] == true).then_some(())
    });
    assert!(
        connected.is_some(),
        "the gateway never saw the bench\n{}",
        log("paul-valves.log")
    );

    // A campaign until the disk is full.
    let file = disk.0.join("campaign.mcap");
    let out = paulctl(
        &cfg,
        &[
            "campaign",
            "start",
            "--samples",
            "100000",
            "--t-max-ms",
            "1000",
            "--out",
            file.to_str().unwrap(),
            "--pose-source",
            "truth",
            "--follow",
            "--json",
        ],
    );
    let last = json(&out);
    println!("campaign on a full disk: {last}");
    assert!(
        !out.status.success(),
        "a failed campaign exits non-zero: {out:?}"
    );
    assert_eq!(last["state"], "failed", "{last}");
    let error = last["error"].as_str().unwrap_or_default();
    assert!(says_full(error), "the error says the disk is full: {error}");
    assert!(
        recorder.0.try_wait().unwrap().is_none(),
        "the recorder is still running\n{}",
        log("paul-recorder.log")
    );
    let status = json(&paulctl(&cfg, &["campaign", "status", "--json"]));
    assert_eq!(
        status["state"], "failed",
        "the recorder still answers: {status}"
    );
    let ours = read_dataset(&file).unwrap();
    let recorded = last["recorded"].as_u64().unwrap() as usize;
    println!(
        "{} bytes, {} samples read back of {recorded} recorded",
        std::fs::metadata(&file).unwrap().len(),
        ours.samples.len()
    );
    assert!(
        !ours.samples.is_empty(),
        "samples were recorded before the disk filled"
    );
    assert!(
        ours.samples.len() + 1 >= recorded,
        "at most the sample in flight is lost: {} of {recorded}",
        ours.samples.len()
    );
    assert_eq!(
        python_count(&file, "paul/dataset/sample"),
        ours.samples.len(),
        "python reads as we do"
    );

    // A recording of the simulated truth until a disk of its own is full:
    // room beside the recorder's 32 kB reserve for several of its
    // one-second chunks (about 12 kB each), so that some land before the one
    // that does not fit.
    let Some(disk) = small_disk(&d.join("larger"), "128k") else {
        return;
    };
    let rec = disk.0.join("truth.mcap");
    let truth = "paul/sim/truth";
    let out = paulctl(
        &cfg,
        &["record", "start", "-o", rec.to_str().unwrap(), truth],
    );
    assert!(out.status.success(), "{out:?}");
    let stopped = wait_for(Duration::from_secs(120), Duration::from_millis(200), || {
        let s = json(&paulctl(&cfg, &["record", "status", "--json"]));
        (s["recording"] == false).then_some(s)
    });
    let stopped = stopped
        .unwrap_or_else(|| panic!("the recording never stopped\n{}", log("paul-recorder.log")));
    println!("recording on a full disk: {stopped}");
    let error = stopped["error"].as_str().unwrap_or_default();
    assert!(says_full(error), "the error says the disk is full: {error}");
    assert!(
        recorder.0.try_wait().unwrap().is_none(),
        "the recorder is still running"
    );
    let files: Vec<PathBuf> = stopped["files"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| PathBuf::from(f.as_str().unwrap()))
        .collect();
    let raw = read_raw(&files[0]).unwrap();
    let n = raw.messages.iter().filter(|m| m.topic == truth).count();
    assert!(n > 0, "truth was recorded before the disk filled");
    assert_eq!(python_count(&files[0], truth), n, "python reads as we do");
}
