//! The zenoh service: queryables `<ns>/solver/{fk,ik,suggest,info}`, live
//! samples from `<ns>/dataset/sample`.
//!
//! The queryables are declared first and the table loads after (on a
//! blocking thread): a query sent while it loads waits for it instead of
//! finding no one (the runner's liveliness token is out already). A missing, empty or foreign
//! dataset leaves the table empty and every query answers with that error,
//! naming the file (the service stays up: live samples may still come). The `paper` method
//! answers at once; `default` answers `unavailable` until its first fit
//! (seconds) is done. Live samples join the table (trees rebuilt every
//! [`REINDEX`]); once [`refit_due`] says enough arrived, the model is refitted
//! on a blocking thread and swapped in. Queries run on blocking threads, at
//! most [`MAX_IN_FLIGHT`] at once (the receive loop waits for a slot), and
//! shutdown waits for the ones in flight.

use std::future::Future;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, RwLock};
use std::time::Duration;

use paul_common::msg::{
    DatasetSample, ErrorKind, ErrorReply, FkRequest, IkRequest, ServiceInfo, SuggestRequest,
};
use paul_common::query::{parse_json, parse_request, reply};
use paul_common::{Keys, LoadedConfig};
use tokio::sync::Semaphore;
use tokio::task::JoinSet;

use paul_kinematics::gp::Gp;
use paul_kinematics::solver::refit_due;
use paul_kinematics::{load_table, Solver, SolverConfig, SolverError, Table};

/// Queries computed at once.
pub const MAX_IN_FLIGHT: usize = 16;
/// How often new live samples are indexed.
pub const REINDEX: Duration = Duration::from_millis(250);

/// The dataset files to load: `--dataset` ones if any, else the rig file's.
pub fn dataset_paths(config: &LoadedConfig, extra: &[PathBuf]) -> Vec<PathBuf> {
    if extra.is_empty() {
        config
            .rig
            .solver
            .datasets
            .iter()
            .map(|p| config.resolve(p))
            .collect()
    } else {
        extra.to_vec()
    }
}

struct Shared {
    solver: RwLock<Solver>,
    /// What the runner would have answered on `<ns>/solver/info`.
    service: Option<ServiceInfo>,
    fitting: AtomicBool,
    fitted_rows: AtomicU64,
    seed: AtomicU64,
}

enum Kind {
    Fk,
    Ik,
    Suggest,
    Info,
}

/// Runs the solver until `shutdown` resolves. `<ns>/solver/info` answers the
/// table's figures with `service` (the runner's service info) merged in.
pub async fn run(
    config: LoadedConfig,
    session: zenoh::Session,
    datasets: Vec<PathBuf>,
    service: Option<ServiceInfo>,
    shutdown: impl Future<Output = ()>,
) -> Result<(), zenoh::Error> {
    let keys = Keys::new(config.rig.rig.namespace.clone());
    let paths = dataset_paths(&config, &datasets);
    let rig = Some(config.rig.rig.id.clone());
    let cfg = SolverConfig::new(config.rig.rig.t_max_ms);
    let fk = session.declare_queryable(keys.solver_fk()).await?;
    let ik = session.declare_queryable(keys.solver_ik()).await?;
    let suggest = session.declare_queryable(keys.solver_suggest()).await?;
    let info = session.declare_queryable(keys.solver_info()).await?;
    let samples = session.declare_subscriber(keys.dataset_sample()).await?;
    let loading = {
        let (paths, rig) = (paths.clone(), rig.clone());
        tokio::task::spawn_blocking(move || load_table(&paths, rig))
    };
    tokio::pin!(shutdown);
    let loaded = match tokio::select! {
        _ = &mut shutdown => return Ok(()),
        joined = loading => joined,
    } {
        Ok(result) => result,
        Err(e) => Err(SolverError::Read(
            PathBuf::new(),
            format!("loading task: {e}"),
        )),
    };
    let mut solver = match loaded {
        Ok(table) => {
            tracing::info!(samples = table.len(), datasets = ?table.datasets(), "table loaded");
            Solver::new(cfg, table)
        }
        Err(e) => {
            // Stay up: queries say what is wrong, live samples may still fill the table.
            tracing::error!("{e}; answering with this error until samples arrive");
            let mut s = Solver::new(cfg, Table::new(rig));
            s.set_load_error(load_error_reply(&e));
            s
        }
    };
    if paths.is_empty() {
        solver.set_load_error(ErrorReply::new(
            ErrorKind::Unavailable,
            "no datasets configured: set `[solver] datasets` in the rig file or pass --dataset FILE",
        ));
    }
    let shared = Arc::new(Shared {
        solver: RwLock::new(solver),
        service,
        fitting: AtomicBool::new(false),
        fitted_rows: AtomicU64::new(0),
        seed: AtomicU64::new(1),
    });
    let mut fits: JoinSet<()> = JoinSet::new();
    maybe_refit(&shared, &mut fits);
    let slots = Arc::new(Semaphore::new(MAX_IN_FLIGHT));
    let mut tasks: JoinSet<()> = JoinSet::new();
    let mut tick = tokio::time::interval(REINDEX);
    let mut dirty = false;
    loop {
        let (query, kind) = tokio::select! {
            _ = &mut shutdown => break,
            q = fk.recv_async() => (q, Kind::Fk),
            q = ik.recv_async() => (q, Kind::Ik),
            q = suggest.recv_async() => (q, Kind::Suggest),
            q = info.recv_async() => (q, Kind::Info),
            s = samples.recv_async() => {
                if let Ok(s) = s {
                    dirty |= ingest(&shared, &s.payload().to_bytes());
                }
                continue;
            }
            _ = tick.tick() => {
                if std::mem::take(&mut dirty) {
                    if let Ok(mut s) = shared.solver.write() {
                        s.table_mut().reindex();
                    }
                    maybe_refit(&shared, &mut fits);
                }
                while tasks.try_join_next().is_some() {}
                while fits.try_join_next().is_some() {}
                continue;
            }
        };
        let Ok(query) = query else { break };
        let Ok(permit) = slots.clone().acquire_owned().await else {
            break;
        };
        let shared = shared.clone();
        tasks.spawn(async move {
            let result = {
                let shared = shared.clone();
                let q = query.clone();
                tokio::task::spawn_blocking(move || answer(&shared, &q, kind))
                    .await
                    .unwrap_or_else(|e| {
                        Err(ErrorReply::new(
                            ErrorKind::Internal,
                            format!("solver task: {e}"),
                        ))
                    })
            };
            match result {
                Ok(body) => reply_raw(&query, body).await,
                Err(e) => reply::<()>(&query, Err(e)).await,
            }
            drop(permit);
        });
    }
    drop((fk, ik, suggest, info, samples));
    let _ = tokio::time::timeout(Duration::from_secs(5), async {
        while tasks.join_next().await.is_some() {}
    })
    .await;
    fits.abort_all();
    Ok(())
}

/// The error reply for a dataset that did not load.
pub fn load_error_reply(e: &SolverError) -> ErrorReply {
    let kind = match e {
        SolverError::Missing(_) => ErrorKind::NotFound,
        _ => ErrorKind::Unavailable,
    };
    ErrorReply::new(kind, e.to_string())
}

/// Computes one answer as JSON text.
fn answer(shared: &Shared, query: &zenoh::query::Query, kind: Kind) -> Result<Vec<u8>, ErrorReply> {
    let solver = shared
        .solver
        .read()
        .map_err(|_| ErrorReply::new(ErrorKind::Internal, "solver state poisoned"))?;
    let enc = |v: Result<Vec<u8>, serde_json::Error>| {
        v.map_err(|e| ErrorReply::new(ErrorKind::Internal, format!("cannot encode: {e}")))
    };
    match kind {
        Kind::Fk => {
            let req: FkRequest = parse_request(query)?;
            enc(serde_json::to_vec(&solver.fk(&req)?))
        }
        Kind::Ik => {
            let req: IkRequest = parse_request(query)?;
            enc(serde_json::to_vec(&solver.ik(&req)?))
        }
        Kind::Suggest => {
            let req: SuggestRequest = parse_request(query)?;
            let seed = shared.seed.fetch_add(1, Ordering::Relaxed);
            enc(serde_json::to_vec(&paul_kinematics::suggest::suggest(
                &solver, &req, seed,
            )?))
        }
        Kind::Info => {
            let mut info = solver.info();
            info.service = shared.service.clone();
            enc(serde_json::to_vec(&info))
        }
    }
}

async fn reply_raw(query: &zenoh::query::Query, body: Vec<u8>) {
    let sent = query
        .reply(query.key_expr().clone(), body)
        .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
        .await;
    if let Err(e) = sent {
        tracing::warn!(key = %query.key_expr(), "cannot answer a query: {e}");
    }
}

/// Adds one live sample; whether it was taken.
fn ingest(shared: &Shared, bytes: &[u8]) -> bool {
    let sample: DatasetSample = match parse_json(bytes) {
        Ok(s) => s,
        Err(e) => {
            tracing::warn!("live sample ignored: {}", e.detail);
            return false;
        }
    };
    let Ok(mut solver) = shared.solver.write() else {
        return false;
    };
    match solver.table_mut().push(&sample) {
        Ok(()) => true,
        Err(e) => {
            tracing::warn!("live sample ignored: {e}");
            false
        }
    }
}

/// Starts a background refit of the `default` model if one is due.
fn maybe_refit(shared: &Arc<Shared>, fits: &mut JoinSet<()>) {
    let Ok(solver) = shared.solver.read() else {
        return;
    };
    let rows = solver.table().len();
    let fitted = shared.fitted_rows.load(Ordering::Relaxed) as usize;
    if !refit_due(rows, fitted) || shared.fitting.swap(true, Ordering::AcqRel) {
        return;
    }
    let (table, opts) = (solver.table().clone(), solver.cfg.fit);
    drop(solver);
    let shared = shared.clone();
    fits.spawn_blocking(move || {
        let started = std::time::Instant::now();
        match Gp::fit(&table, &opts) {
            Ok(gp) => {
                tracing::info!(
                    samples = rows,
                    secs = started.elapsed().as_secs_f64(),
                    "default model fitted"
                );
                if let Ok(mut s) = shared.solver.write() {
                    s.set_model(Arc::new(gp));
                }
                shared.fitted_rows.store(rows as u64, Ordering::Relaxed);
            }
            Err(e) => tracing::warn!("cannot fit the default model: {e}"),
        }
        shared.fitting.store(false, Ordering::Release);
    });
}
