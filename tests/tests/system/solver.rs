//! The kinematics solver as a process: the real `paul-solver` on loopback
//! zenoh with the shipped dataset answers fk, ik and info; under 1 000
//! queries/s of mixed good and malformed requests for 10 s it answers every
//! one (a result or an error reply) and stays up.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use paul_common::msg::{ErrorKind, FkReply, FkRequest, IkReply, IkRequest, Method, SolverInfo};
use paul_common::query::{query, QueryError};
use paul_integration::*;

/// A `paul-solver` process on a rig file of its own, loading one dataset.
struct Solver {
    dir: tempfile::TempDir,
    config: RigFile,
    child: Guard,
}

/// The rig file the solver was started with.
struct RigFile(paul_common::LoadedConfig);

impl RigFile {
    /// A zenoh session of a tool on this rig.
    async fn tool_session(&self) -> zenoh::Session {
        paul_common::session::open(
            &self.0,
            paul_common::session::Participant::Tool,
            &Default::default(),
        )
        .await
        .unwrap()
    }
}

impl Solver {
    /// Starts the solver with `--dataset` set to `dataset(dir)`.
    fn start(dataset: impl FnOnce(&std::path::Path) -> std::path::PathBuf) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let cfg = sim_config(dir.path());
        let child = Guard(
            Command::new(bin("paul-solver"))
                .arg("--config")
                .arg(&cfg)
                .arg("--dataset")
                .arg(dataset(dir.path()))
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        );
        let config = RigFile(paul_common::RigConfig::load(&cfg).unwrap());
        Self { dir, config, child }
    }
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

fn fk(times_ms: Vec<f64>, method: Method) -> FkRequest {
    FkRequest {
        times_ms,
        method: Some(method),
        jacobian: false,
    }
}

fn ik(position_mm: [f64; 3], method: Method) -> IkRequest {
    IkRequest {
        position_mm,
        quaternion_wxyz: None,
        euler_zyx_deg: None,
        current_times_ms: None,
        method: Some(method),
        mm_per_deg: None,
    }
}

/// Sends raw bytes; whether any reply (a result or an error) came back.
async fn answered(session: &zenoh::Session, key: &str, body: Vec<u8>) -> bool {
    let Ok(replies) = session
        .get(key)
        .payload(body)
        .timeout(Duration::from_secs(10))
        .await
    else {
        return false;
    };
    replies.recv_async().await.is_ok()
}

/// `<ns>/solver/info`: exactly one answer (every reply asked for, not
/// zenoh's latest), the table's figures with the service info merged in.
async fn solver_info(session: &zenoh::Session, key: &str) -> Option<SolverInfo> {
    let replies = session
        .get(key)
        .consolidation(zenoh::query::ConsolidationMode::None)
        .timeout(Duration::from_secs(5))
        .await
        .ok()?;
    let mut answers = Vec::new();
    while let Ok(r) = replies.recv_async().await {
        if let Ok(s) = r.result() {
            answers.push(serde_json::from_slice::<SolverInfo>(&s.payload().to_bytes()).ok()?);
        }
    }
    assert!(answers.len() <= 1, "{} answers on {key}", answers.len());
    let info = answers.pop()?;
    let service = info
        .service
        .as_ref()
        .expect("the service info is merged in");
    assert_eq!(service.service, "solver");
    Some(info)
}

#[test]
fn solver_answers_and_survives_a_mixed_flood() {
    let solver = Solver::start(|_| root().join("recordings/sim-1200.mcap"));
    let mut child = solver.child;
    let keys = paul_common::Keys::new("paul");
    rt().block_on(async {
        let session = solver.config.tool_session().await;
        let good_times = vec![200.0, 0.0, 500.0, 0.0, 300.0, 100.0, 700.0, 0.0, 50.0];
        // The default model is fitted in the background: wait for it, with a deadline.
        let t0 = Instant::now();
        let reply = loop {
            let r = query::<FkReply>(
                &session,
                &keys.solver_fk(),
                &fk(good_times.clone(), Method::Default),
                Duration::from_secs(3),
            )
            .await;
            match r {
                Ok(r) => break r,
                Err(e) => {
                    assert!(
                        t0.elapsed() < Duration::from_secs(120),
                        "no default fk: {e}"
                    );
                    tokio::time::sleep(Duration::from_millis(300)).await;
                }
            }
        };
        assert_eq!(reply.method, Method::Default);
        assert!(reply.position_mm[2] < -200.0, "{reply:?}");
        assert_eq!(reply.jacobian, None, "not asked for");
        // The model's Jacobian, against central differences of two more queries.
        let with_jacobian = FkRequest {
            jacobian: true,
            ..fk(good_times.clone(), Method::Default)
        };
        let jac = query::<FkReply>(
            &session,
            &keys.solver_fk(),
            &with_jacobian,
            Duration::from_secs(5),
        )
        .await
        .unwrap()
        .jacobian
        .expect("the Jacobian asked for");
        for rows in [&jac.position_mm_per_ms, &jac.rotation_deg_per_ms] {
            assert_eq!(rows.len(), 9, "{jac:?}");
            assert!(rows.iter().flatten().all(|v| v.is_finite()), "{jac:?}");
        }
        let (c, h) = (2, 0.5);
        let mut around = Vec::new();
        for step in [-h, h] {
            let mut t = good_times.clone();
            t[c] += step;
            let r: FkReply = query(
                &session,
                &keys.solver_fk(),
                &fk(t, Method::Default),
                Duration::from_secs(5),
            )
            .await
            .unwrap();
            around.push(r);
        }
        let q = |r: &FkReply| paul_common::geometry::quat_from_wxyz(r.quaternion_wxyz);
        let turn = (q(&around[1]) * q(&around[0]).inverse()).scaled_axis();
        let close = |analytic: [f64; 3], numeric: [f64; 3], what: &str| {
            let norm = |v: [f64; 3]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
            let diff = norm(std::array::from_fn(|i| analytic[i] - numeric[i]));
            println!(
                "fk jacobian, {what} by channel {c}: {:.1e} relative to central differences",
                diff / norm(numeric)
            );
            assert!(
                diff <= 1e-4 + 0.05 * norm(numeric),
                "{what} by channel {c}: {analytic:?} analytic, {numeric:?} numeric"
            );
        };
        close(
            jac.position_mm_per_ms[c],
            std::array::from_fn(|i| {
                (around[1].position_mm[i] - around[0].position_mm[i]) / (2.0 * h)
            }),
            "position",
        );
        close(
            jac.rotation_deg_per_ms[c],
            std::array::from_fn(|i| turn[i].to_degrees() / (2.0 * h)),
            "rotation",
        );
        let paper: FkReply = query(
            &session,
            &keys.solver_fk(),
            &fk(good_times.clone(), Method::Paper),
            Duration::from_secs(5),
        )
        .await
        .unwrap();
        assert_eq!(paper.neighbours.len(), 3);
        let target = reply.position_mm;
        let inv: IkReply = query(
            &session,
            &keys.solver_ik(),
            &ik(target, Method::Default),
            Duration::from_secs(5),
        )
        .await
        .unwrap();
        assert_eq!(inv.times_ms.len(), 9);
        assert!(inv.predicted_error_mm < 10.0, "{inv:?}");
        let info = solver_info(&session, &keys.solver_info())
            .await
            .expect("solver info");
        assert_eq!(info.samples, 1200);
        // The default model answered, so info says what it was fitted on.
        let model = info.model.expect("the fitted model in the info");
        assert_eq!((model.samples, model.basis), (1200, 1200), "{model:?}");
        assert!(model.rise_ms > 0.0 && model.rise_ms < 1000.0, "{model:?}");
        // The dataset's 0.3 mm sphere noise and the rig's repeatability.
        assert!(model.noise_mm > 0.1 && model.noise_mm < 5.0, "{model:?}");
        // Bad input: named errors.
        let e = query::<FkReply>(
            &session,
            &keys.solver_fk(),
            &fk(vec![0.0; 4], Method::Paper),
            Duration::from_secs(5),
        )
        .await
        .unwrap_err();
        let QueryError::Refused { reply, .. } = e else {
            panic!("{e}")
        };
        assert_eq!(reply.error, ErrorKind::BadRequest);
        assert!(reply.detail.contains("times_ms"), "{}", reply.detail);

        // The flood: 10 s at 1 000 queries/s, half of them malformed.
        let good_fk = serde_json::to_vec(&fk(good_times.clone(), Method::Default)).unwrap();
        let paper_fk = serde_json::to_vec(&fk(good_times.clone(), Method::Paper)).unwrap();
        let good_ik = serde_json::to_vec(&ik(target, Method::Default)).unwrap();
        let paper_ik = serde_json::to_vec(&ik(target, Method::Paper)).unwrap();
        let bodies: Vec<(String, Vec<u8>)> = vec![
            (keys.solver_fk(), good_fk),
            (keys.solver_fk(), paper_fk),
            (keys.solver_fk(), br#"{"times_ms":[1,2,3]}"#.to_vec()),
            (
                keys.solver_fk(),
                br#"{"times_ms":[NaN,0,0,0,0,0,0,0,0]}"#.to_vec(),
            ),
            (
                keys.solver_fk(),
                br#"{"times_ms":[0,0,0,0,0,0,0,0,1e9]}"#.to_vec(),
            ),
            (keys.solver_ik(), br#"{"position_mm":[1,2]}"#.to_vec()),
            (keys.solver_ik(), b"\xff\xfe garbage".to_vec()),
            (
                keys.solver_fk(),
                br#"{"times_ms":[0,0,0,0,0,0,0,0,0],"bogus":1}"#.to_vec(),
            ),
            (keys.solver_suggest(), br#"{"count":0}"#.to_vec()),
            (
                keys.solver_fk(),
                serde_json::to_vec(&fk(vec![0.0; 9], Method::Paper)).unwrap(),
            ),
        ];
        let sent = Arc::new(AtomicU64::new(0));
        let ok = Arc::new(AtomicU64::new(0));
        let mut tasks = tokio::task::JoinSet::new();
        let mut tick = tokio::time::interval(Duration::from_millis(10));
        let start = Instant::now();
        let mut i = 0usize;
        while start.elapsed() < Duration::from_secs(10) {
            tick.tick().await;
            for _ in 0..10 {
                // one IK in 20 (half paper, half default), the rest from the list
                let (key, body) = match i % 40 {
                    0 => (keys.solver_ik(), good_ik.clone()),
                    20 => (keys.solver_ik(), paper_ik.clone()),
                    n => bodies[n % bodies.len()].clone(),
                };
                i += 1;
                let (s, sent, ok) = (session.clone(), sent.clone(), ok.clone());
                sent.fetch_add(1, Ordering::Relaxed);
                tasks.spawn(async move {
                    if answered(&s, &key, body).await {
                        ok.fetch_add(1, Ordering::Relaxed);
                    }
                });
            }
        }
        while tasks.join_next().await.is_some() {}
        let (sent, ok) = (sent.load(Ordering::Relaxed), ok.load(Ordering::Relaxed));
        assert!(sent >= 5_000, "sent {sent}");
        assert_eq!(ok, sent, "every query answered");
        assert!(child.0.try_wait().unwrap().is_none(), "the solver stays up");
        let info = solver_info(&session, &keys.solver_info())
            .await
            .expect("info after the flood");
        assert_eq!(info.samples, 1200);
        let _ = session.close().await;
    });
}

#[test]
fn a_missing_dataset_is_named_in_every_answer() {
    let solver = Solver::start(|dir| dir.join("no-such.mcap"));
    let keys = paul_common::Keys::new("paul");
    rt().block_on(async {
        let session = solver.config.tool_session().await;
        let t0 = Instant::now();
        let reply = loop {
            let r = query::<FkReply>(
                &session,
                &keys.solver_fk(),
                &fk(vec![0.0; 9], Method::Paper),
                Duration::from_secs(3),
            )
            .await;
            match r {
                Err(QueryError::Refused { reply, .. }) => break reply,
                other => {
                    assert!(t0.elapsed() < Duration::from_secs(60), "{other:?}");
                    tokio::time::sleep(Duration::from_millis(300)).await;
                }
            }
        };
        assert_eq!(reply.error, ErrorKind::NotFound);
        let missing = solver.dir.path().join("no-such.mcap");
        assert!(
            reply.detail.contains(&missing.display().to_string()),
            "{}",
            reply.detail
        );
        let _ = session.close().await;
    });
}
