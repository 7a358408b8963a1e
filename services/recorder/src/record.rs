//! Recording zenoh keys to MCAP, as `rosbag2 record` does: one subscriber
//! per key expression feeding a writer thread that owns the [`Session`]
//! (blocking file I/O stays off the async runtime). A write error (a full
//! disk) stops the recording cleanly: what was flushed stays readable.

use std::path::PathBuf;
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use paul_common::msg::{ErrorKind, ErrorReply, RecordStatus};
use paul_common::now_ns;

use crate::channels::Incoming;
use crate::seal::{is_disk_full, seal, Reserve};
use crate::session::{prefix_of, Session, SplitPolicy};

enum Cmd {
    Msg(Incoming),
    Stop,
}

/// A recording in progress.
pub struct Recording {
    tx: mpsc::Sender<Cmd>,
    thread: Option<std::thread::JoinHandle<()>>,
    status: Arc<Mutex<RecordStatus>>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

fn lock(s: &Mutex<RecordStatus>) -> std::sync::MutexGuard<'_, RecordStatus> {
    s.lock().unwrap_or_else(|e| e.into_inner())
}

/// The status of no recording.
pub fn idle() -> RecordStatus {
    RecordStatus {
        recording: false,
        id: None,
        keys: Vec::new(),
        files: Vec::new(),
        messages: 0,
        bytes: 0,
        error: None,
    }
}

impl Recording {
    /// Starts recording `keys` into files at `out` (a prefix; see
    /// [`crate::session::part_path`]).
    pub async fn start(
        session: &zenoh::Session,
        ns: &str,
        keys: Vec<String>,
        out: PathBuf,
        policy: SplitPolicy,
        scene: paul_common::scene::SceneBuilder,
    ) -> Result<Self, ErrorReply> {
        if keys.is_empty() {
            return Err(ErrorReply::bad_request(
                "keys: name at least one key expression to record, e.g. `paul/**`",
            ));
        }
        for k in &keys {
            zenoh::key_expr::KeyExpr::try_from(k.as_str()).map_err(|e| {
                ErrorReply::bad_request(format!("keys: `{k}` is not a key expression: {e}"))
            })?;
        }
        let prefix = prefix_of(&out);
        if let Some(dir) = prefix.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| {
                ErrorReply::new(
                    ErrorKind::Internal,
                    format!("cannot create {}: {e}", dir.display()),
                )
            })?;
        }
        let writer = Session::create(ns, prefix.clone(), policy, now_ns())
            .map_err(|e| ErrorReply::new(ErrorKind::Internal, e.to_string()))?
            .with_scene(scene);
        let status = Arc::new(Mutex::new(RecordStatus {
            recording: true,
            id: prefix.file_name().map(|n| n.to_string_lossy().into_owned()),
            keys: keys.clone(),
            files: writer.files().to_vec(),
            messages: 0,
            bytes: writer.bytes(),
            error: None,
        }));
        let (tx, rx) = mpsc::channel();
        let thread_status = status.clone();
        let thread = std::thread::Builder::new()
            .name("recorder-writer".into())
            .spawn(move || write_loop(writer, rx, thread_status))
            .map_err(|e| {
                ErrorReply::new(ErrorKind::Internal, format!("cannot start the writer: {e}"))
            })?;
        let mut subscribers = Vec::new();
        for k in keys {
            let tx = tx.clone();
            let sub = session
                .declare_subscriber(k.clone())
                .callback(move |s| {
                    let _ = tx.send(Cmd::Msg(Incoming {
                        key: s.key_expr().as_str().to_owned(),
                        encoding: s.encoding().to_string(),
                        payload: s.payload().to_bytes().into_owned(),
                        received_ns: now_ns(),
                    }));
                })
                .await
                .map_err(|e| {
                    ErrorReply::new(ErrorKind::Internal, format!("cannot subscribe to {k}: {e}"))
                })?;
            subscribers.push(sub);
        }
        tracing::info!(files = ?lock(&status).files, "recording started");
        Ok(Self {
            tx,
            thread: Some(thread),
            status,
            _subscribers: subscribers,
        })
    }

    pub fn status(&self) -> RecordStatus {
        lock(&self.status).clone()
    }

    /// Whether the writer stopped on its own (an error).
    pub fn failed(&self) -> bool {
        !lock(&self.status).recording
    }

    /// Stops and finishes the files; returns the final status.
    pub async fn stop(mut self) -> RecordStatus {
        self._subscribers.clear();
        let _ = self.tx.send(Cmd::Stop);
        if let Some(t) = self.thread.take() {
            let _ = tokio::task::spawn_blocking(move || t.join()).await;
        }
        let s = self.status();
        tracing::info!(files = ?s.files, messages = s.messages, bytes = s.bytes, "recording stopped");
        s
    }
}

fn write_loop(mut writer: Session, rx: mpsc::Receiver<Cmd>, status: Arc<Mutex<RecordStatus>>) {
    let mut reserve = writer.files().first().map(|f| Reserve::beside(f));
    let mut last_stat = now_ns();
    let error = loop {
        let result = match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(Cmd::Msg(m)) => writer.write(&m, now_ns()),
            Ok(Cmd::Stop) | Err(RecvTimeoutError::Disconnected) => break None,
            Err(RecvTimeoutError::Timeout) => writer.tick(now_ns()),
        };
        if let Err(e) = result {
            let full = writer.files().last().is_some_and(|f| is_disk_full(&e, f));
            let e = if full {
                format!(
                    "the disk is full, the recording stopped ({e}); the files so far are readable"
                )
            } else {
                e.to_string()
            };
            tracing::error!("recording stopped: {e}");
            break Some(e);
        }
        let now = now_ns();
        if now - last_stat > 500_000_000 {
            last_stat = now;
            let mut s = lock(&status);
            s.messages = writer.messages();
            s.files = writer.files().to_vec();
            s.bytes = writer.bytes();
        }
    };
    let (files, messages) = (writer.files().to_vec(), writer.messages());
    if let Some(r) = reserve.as_mut() {
        r.release();
    }
    let finished = writer.finish().map_err(|e| {
        // closed without an index, so every reader reads what was written
        let unsealed: Vec<String> = files
            .iter()
            .filter_map(|f| seal(f).err().map(|s| format!("{}: {s}", f.display())))
            .collect();
        if unsealed.is_empty() {
            format!("{e} (closed without its index: the messages so far stay readable)")
        } else {
            format!("{e}; cannot seal {}", unsealed.join(", "))
        }
    });
    let mut s = lock(&status);
    s.recording = false;
    s.files = files;
    s.messages = messages;
    match finished {
        Ok(summaries) => s.bytes = summaries.iter().map(|x| x.bytes).sum(),
        Err(e) => {
            s.bytes = s
                .files
                .iter()
                .filter_map(|f| std::fs::metadata(f).ok())
                .map(|m| m.len())
                .sum();
            if error.is_none() {
                s.error = Some(e);
            }
        }
    }
    if error.is_some() {
        s.error = error;
    }
}
