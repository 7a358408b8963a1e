//! Tests of the recording session: splitting, flushing, never overwriting.

use super::*;
use paul_common::dataset::read_raw;

const S: u64 = 1_000_000_000;

fn msg(key: &str, i: u64) -> Incoming {
    Incoming {
        key: key.into(),
        encoding: "application/json".into(),
        payload: format!(r#"{{"stamp_ns":{},"i":{i}}}"#, 1000 + i).into_bytes(),
        received_ns: 2000 + i,
    }
}

#[test]
fn writes_every_message_on_its_key() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Session::create("paul", dir.path().join("r"), SplitPolicy::default(), 0).unwrap();
    for i in 0..10 {
        let key = if i % 2 == 0 { "paul/a" } else { "paul/b/c" };
        s.write(&msg(key, i), i).unwrap();
    }
    assert_eq!(s.messages(), 10);
    let files = s.finish().unwrap();
    assert_eq!(files.len(), 1);
    assert_eq!(files[0].path, dir.path().join("r.mcap"));
    let rec = read_raw(&files[0].path).unwrap();
    assert!(rec.truncated.is_none());
    assert_eq!(rec.messages.len(), 10);
    assert_eq!(rec.messages[3].topic, "paul/b/c");
    assert_eq!(rec.messages[3].publish_time_ns, 1003);
    assert_eq!(rec.messages[3].log_time_ns, 2003);
    assert_eq!(rec.messages[3].encoding, "json");
}

#[test]
fn splits_by_size_and_by_duration() {
    let dir = tempfile::tempdir().unwrap();
    let policy = SplitPolicy {
        max_bytes: Some(100),
        ..SplitPolicy::default()
    };
    let mut s = Session::create("paul", dir.path().join("big"), policy, 0).unwrap();
    for i in 0..20 {
        s.write(&msg("paul/a", i), i).unwrap();
    }
    let files = s.finish().unwrap();
    assert!(files.len() > 3, "{files:?}");
    assert_eq!(files[1].path, dir.path().join("big-001.mcap"));
    let total: usize = files
        .iter()
        .map(|f| read_raw(&f.path).unwrap().messages.len())
        .sum();
    assert_eq!(total, 20);

    let policy = SplitPolicy {
        max_duration_ns: Some(10 * S),
        ..SplitPolicy::default()
    };
    let mut s = Session::create("paul", dir.path().join("long"), policy, 0).unwrap();
    for i in 0..30 {
        s.write(&msg("paul/a", i), i * S).unwrap();
    }
    let files = s.finish().unwrap();
    assert_eq!(files.len(), 3, "{files:?}");
    assert!(files.iter().all(|f| f.messages == 10));
}

#[test]
fn never_overwrites_an_old_file() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("r.mcap"), b"old").unwrap();
    std::fs::write(dir.path().join("r-001.mcap"), b"older").unwrap();
    let s = Session::create("paul", dir.path().join("r"), SplitPolicy::default(), 0).unwrap();
    assert_eq!(s.files(), &[dir.path().join("r-002.mcap")]);
    s.finish().unwrap();
    assert_eq!(std::fs::read(dir.path().join("r.mcap")).unwrap(), b"old");
    assert_eq!(
        std::fs::read(dir.path().join("r-001.mcap")).unwrap(),
        b"older"
    );
}

#[test]
fn a_killed_recorder_loses_at_most_the_last_second() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Session::create("paul", dir.path().join("k"), SplitPolicy::default(), 0).unwrap();
    // 25 messages over 2.4 s, then the process "dies" (the writer is leaked,
    // so nothing more reaches the file).
    for i in 0..25 {
        s.write(&msg("paul/a", i), i * S / 10).unwrap();
    }
    let path = s.files()[0].clone();
    std::mem::forget(s);
    let rec = read_raw(&path).unwrap();
    assert!(rec.truncated.is_some());
    // Flushed at 1.0 s and 2.0 s: messages up to 2.0 s are on disk.
    assert!(rec.messages.len() >= 21, "{}", rec.messages.len());
}

#[test]
fn idle_ticks_flush_what_waits() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = Session::create("paul", dir.path().join("t"), SplitPolicy::default(), 0).unwrap();
    s.write(&msg("paul/a", 0), 0).unwrap();
    s.tick(S / 2).unwrap();
    let path = s.files()[0].clone();
    assert_eq!(read_raw(&path).unwrap().messages.len(), 0);
    s.tick(S).unwrap();
    assert_eq!(read_raw(&path).unwrap().messages.len(), 1);
    assert!(s.bytes() > 0);
    s.finish().unwrap();
}

#[test]
fn prefixes_and_parts() {
    assert_eq!(prefix_of(Path::new("a/b.mcap")), PathBuf::from("a/b"));
    assert_eq!(prefix_of(Path::new("a/b")), PathBuf::from("a/b"));
    assert_eq!(part_path(Path::new("x"), 0), PathBuf::from("x.mcap"));
    assert_eq!(part_path(Path::new("x"), 12), PathBuf::from("x-012.mcap"));
}
