//! One job at a time: the move, path or drive in progress (a second is
//! refused as `busy`, naming the first), the stop that ends it, and the
//! figures of the last ones for `<ns>/motion/info`. Plain, no zenoh.

use std::collections::VecDeque;
use std::time::Instant;

use paul_common::msg::{JobSummary, MotionInfo, ServiceInfo};
use tokio::sync::watch;

/// How many finished jobs `info` remembers.
pub const KEPT: usize = 20;

struct Running {
    job: String,
    what: String,
    started: Instant,
    stop: watch::Sender<bool>,
}

/// The jobs of one motion service.
#[derive(Default)]
pub struct Jobs {
    next: u64,
    running: Option<Running>,
    last: VecDeque<JobSummary>,
}

/// A job that was let start: its name and the watch its stop turns true.
#[derive(Debug)]
pub struct Started {
    pub job: String,
    pub stop: watch::Receiver<bool>,
    pub started: Instant,
}

impl Jobs {
    /// Starts a job of `kind` (`move`, `path`, `drive`) doing `what`, or
    /// says which job runs.
    pub fn start(&mut self, kind: &str, what: String) -> Result<Started, String> {
        if let Some(r) = &self.running {
            return Err(format!(
                "the motion service is busy with {} ({}), started {:.0} s ago; \
                 wait for it, or stop it (put <ns>/motion/stop, or `paulctl motion stop`)",
                r.job,
                r.what,
                r.started.elapsed().as_secs_f64()
            ));
        }
        self.next += 1;
        let job = format!("{kind} {}", self.next);
        let (stop, rx) = watch::channel(false);
        let started = Instant::now();
        self.running = Some(Running {
            job: job.clone(),
            what,
            started,
            stop,
        });
        Ok(Started {
            job,
            stop: rx,
            started,
        })
    }

    /// Stops the running job: its name, or `None` when nothing runs.
    pub fn stop(&mut self) -> Option<String> {
        let r = self.running.as_ref()?;
        r.stop.send_replace(true);
        Some(r.job.clone())
    }

    /// The job `summary.job` has ended.
    pub fn finish(&mut self, summary: JobSummary) {
        if self.running.as_ref().is_some_and(|r| r.job == summary.job) {
            self.running = None;
        }
        self.last.push_back(summary);
        while self.last.len() > KEPT {
            self.last.pop_front();
        }
    }

    /// What `<ns>/motion/info` answers.
    pub fn info(&self, service: &ServiceInfo) -> MotionInfo {
        MotionInfo {
            service: service.clone(),
            running: self
                .running
                .as_ref()
                .map(|r| format!("{}: {}", r.job, r.what)),
            last: self.last.iter().cloned().collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(job: &str) -> JobSummary {
        JobSummary {
            job: job.into(),
            what: "move".into(),
            end: "tolerance".into(),
            steps: 2,
            error_mm: Some(0.7),
            seconds: 3.0,
        }
    }

    #[test]
    fn a_second_job_is_refused_naming_the_first_until_it_ends() {
        let mut jobs = Jobs::default();
        let first = jobs.start("move", "move to 1, 2, 3".into()).unwrap();
        assert_eq!(first.job, "move 1");
        let busy = jobs.start("path", "a square".into()).unwrap_err();
        assert!(
            busy.contains("move 1") && busy.contains("move to 1, 2, 3"),
            "{busy}"
        );
        jobs.finish(summary("move 1"));
        let second = jobs.start("path", "a square".into()).unwrap();
        assert_eq!(second.job, "path 2");
    }

    #[test]
    fn a_stop_reaches_the_running_job_only() {
        let mut jobs = Jobs::default();
        assert_eq!(jobs.stop(), None, "nothing runs");
        let job = jobs.start("move", "m".into()).unwrap();
        assert_eq!(jobs.stop().as_deref(), Some("move 1"));
        assert!(*job.stop.borrow());
        jobs.finish(summary("move 1"));
        let next = jobs.start("move", "m".into()).unwrap();
        assert!(!*next.stop.borrow(), "a new job starts unstopped");
    }

    #[test]
    fn info_keeps_the_last_jobs() {
        let mut jobs = Jobs::default();
        for i in 0..(KEPT + 5) {
            let s = jobs.start("move", "m".into()).unwrap();
            assert_eq!(s.job, format!("move {}", i + 1));
            jobs.finish(summary(&s.job));
        }
        let service = ServiceInfo {
            service: "motion".into(),
            instance: "i".into(),
            version: "0".into(),
            namespace: "paul".into(),
            rig: "r".into(),
            config: Default::default(),
        };
        let info = jobs.info(&service);
        assert_eq!(info.last.len(), KEPT);
        assert_eq!(info.last[0].job, "move 6");
        assert_eq!(info.running, None);
        let _running = jobs.start("path", "square".into()).unwrap();
        assert_eq!(
            jobs.info(&service).running.as_deref(),
            Some("path 26: square")
        );
    }
}
