//! `paulctl fk`, `paulctl ik`, `paulctl eval`, `paulctl solver`: kinematics
//! queries to the solver service, or in-process on dataset files
//! (`--dataset F`), the paper's validation of both methods in one run, and
//! what the solver's table and model hold.
//!
//! `eval` IK answers are run either on the simulated physics in-process
//! (`--pose-source physics`, the default: the generator's path, deterministic,
//! from zero as the dataset's samples were) or on the running rig
//! (`--pose-source truth`: each answer driven from zero through the motion
//! service's `<ns>/motion/drive`, the settled tip from `<ns>/sim/truth`).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context as _;
use paul_common::msg::{FkReply, FkRequest, IkReply, IkRequest, Method, SolverInfo};
use paul_common::runner::ServiceArgs;
use paul_common::session::Participant;
use paul_common::{Keys, LoadedConfig};
use paul_kinematics::eval;
use paul_kinematics::{Solver, SolverConfig};

/// Which method(s).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum MethodArg {
    Paper,
    Default,
    Both,
}

impl MethodArg {
    fn one(self) -> Method {
        match self {
            MethodArg::Paper => Method::Paper,
            _ => Method::Default,
        }
    }
}

/// Where `eval` runs each answer to measure the pose it reaches (not a
/// source of live poses: the rig's is [`paul_common::msg::PoseSource`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum RunOn {
    /// The simulated physics, in-process.
    Physics,
    /// The running (simulated) rig's `<ns>/sim/truth`.
    Truth,
}

/// `paulctl fk`.
#[derive(Debug, Clone, clap::Args)]
pub struct FkArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Nine inflation times, ms.
    #[arg(num_args = 9, required = true, allow_negative_numbers = true)]
    pub times_ms: Vec<f64>,
    /// Which model answers: `default` (the fitted GP) or `paper` (the paper's nearest neighbours).
    #[arg(long, value_enum, default_value = "default")]
    pub method: MethodArg,
    /// Solve in-process on these dataset files instead of asking the service.
    #[arg(long = "dataset")]
    pub datasets: Vec<PathBuf>,
    /// Print the JSON reply instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `paulctl ik`.
#[derive(Debug, Clone, clap::Args)]
pub struct IkArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Target position x y z, mm.
    #[arg(num_args = 3, required = true, allow_negative_numbers = true)]
    pub position_mm: Vec<f64>,
    /// Target orientation, Z-Y-X Euler degrees (yaw pitch roll).
    #[arg(long, num_args = 3, allow_negative_numbers = true)]
    pub euler: Option<Vec<f64>>,
    /// Current times, ms (prefer the solution nearest them).
    #[arg(long, num_args = 9)]
    pub current: Option<Vec<f64>>,
    /// mm one degree of orientation error counts as.
    #[arg(long)]
    pub mm_per_deg: Option<f64>,
    /// Which model answers: `default` (the fitted GP) or `paper` (the paper's nearest neighbours).
    #[arg(long, value_enum, default_value = "default")]
    pub method: MethodArg,
    /// Solve in-process on these dataset files instead of asking the service.
    #[arg(long = "dataset")]
    pub datasets: Vec<PathBuf>,
    /// Print the JSON reply instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `paulctl eval`.
#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Dataset files (MCAP) whose samples are fitted and held out.
    #[arg(long = "dataset", required = true)]
    pub datasets: Vec<PathBuf>,
    /// Samples held out for validation (the paper: 40).
    #[arg(long, default_value_t = 40)]
    pub holdout: usize,
    /// Which methods are evaluated: `default` (the fitted GP), `paper` or `both`.
    #[arg(long, value_enum, default_value = "both")]
    pub method: MethodArg,
    /// Where each method's answer is checked: the simulated physics in-process (`physics`), or the running simulated rig driven there through the motion service (`truth`).
    #[arg(long, value_enum, default_value = "physics")]
    pub pose_source: RunOn,
    /// Seed of the hold-out draw.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the JSON report instead of text.
    #[arg(long)]
    pub json: bool,
}

/// `paulctl solver`.
#[derive(Debug, Clone, clap::Args)]
pub struct SolverArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Load and fit these dataset files in-process instead of asking the service.
    #[arg(long = "dataset")]
    pub datasets: Vec<PathBuf>,
    /// Print the JSON summary instead of text.
    #[arg(long)]
    pub json: bool,
}

fn in_process(cfg: &LoadedConfig, datasets: &[PathBuf]) -> anyhow::Result<Solver> {
    let table = paul_kinematics::load_table(datasets, None)?;
    let mut s = Solver::new(SolverConfig::new(cfg.rig.rig.t_max_ms), table);
    s.fit()?;
    Ok(s)
}

async fn session(a: &ServiceArgs, cfg: &LoadedConfig) -> anyhow::Result<zenoh::Session> {
    paul_common::session::open(cfg, Participant::Tool, &a.zenoh)
        .await
        .context("joining the rig's zenoh network")
}

const TIMEOUT: Duration = Duration::from_secs(10);

/// One query to the solver service on `key`, in a session of its own.
async fn ask<R: serde::de::DeserializeOwned>(
    service: &ServiceArgs,
    cfg: &LoadedConfig,
    key: fn(&Keys) -> String,
    body: &impl serde::Serialize,
) -> anyhow::Result<R> {
    let s = session(service, cfg).await?;
    let keys = Keys::new(cfg.rig.rig.namespace.clone());
    let r = paul_common::query::query(&s, &key(&keys), body, TIMEOUT).await;
    let _ = s.close().await;
    Ok(r?)
}

/// `paulctl fk`.
pub async fn fk(a: FkArgs, cfg: &LoadedConfig) -> anyhow::Result<()> {
    let req = FkRequest {
        times_ms: a.times_ms.clone(),
        method: Some(a.method.one()),
        jacobian: false,
    };
    let r: FkReply = if a.datasets.is_empty() {
        ask(&a.service, cfg, Keys::solver_fk, &req).await?
    } else {
        in_process(cfg, &a.datasets)?.fk(&req)?
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        let p = r.position_mm;
        let e = r.euler_zyx_deg;
        println!(
            "position {:.2} {:.2} {:.2} mm, euler zyx {:.2} {:.2} {:.2} deg ({:?}, neighbours {:?})",
            p[0], p[1], p[2], e[0], e[1], e[2], r.method, r.neighbours
        );
    }
    Ok(())
}

/// `paulctl ik`.
pub async fn ik(a: IkArgs, cfg: &LoadedConfig) -> anyhow::Result<()> {
    let req = IkRequest {
        position_mm: [a.position_mm[0], a.position_mm[1], a.position_mm[2]],
        quaternion_wxyz: None,
        euler_zyx_deg: a.euler.as_ref().map(|e| [e[0], e[1], e[2]]),
        current_times_ms: a.current.clone(),
        method: Some(a.method.one()),
        mm_per_deg: a.mm_per_deg,
    };
    let r: IkReply = if a.datasets.is_empty() {
        ask(&a.service, cfg, Keys::solver_ik, &req).await?
    } else {
        in_process(cfg, &a.datasets)?.ik(&req)?
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
    } else {
        let t: Vec<String> = r.times_ms.iter().map(|t| format!("{t:.0}")).collect();
        let p = r.predicted.position_mm;
        println!(
            "times {} ms -> predicted {:.2} {:.2} {:.2} mm, error {:.2} mm, {} ({:?})",
            t.join(" "),
            p[0],
            p[1],
            p[2],
            r.predicted_error_mm,
            if r.reachable {
                "reachable"
            } else {
                "UNREACHABLE: nearest pose"
            },
            r.method
        );
    }
    Ok(())
}

/// `paulctl solver`.
pub async fn solver(a: SolverArgs, cfg: &LoadedConfig) -> anyhow::Result<()> {
    let info: SolverInfo = if a.datasets.is_empty() {
        ask(&a.service, cfg, Keys::solver_info, &()).await?
    } else {
        in_process(cfg, &a.datasets)?.info()
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&info)?);
    } else {
        print!("{}", describe(&info));
    }
    Ok(())
}

/// `paulctl solver`'s text: the table, then the model.
pub fn describe(info: &SolverInfo) -> String {
    let mut s = format!(
        "table: {} samples from {} (t_max {} ms)\n",
        info.samples,
        if info.datasets.is_empty() {
            "no dataset".to_string()
        } else {
            info.datasets.join(", ")
        },
        info.t_max_ms
    );
    match &info.model {
        None => s.push_str(
            "default model: not fitted yet (it answers `unavailable` until its first fit is done)\n",
        ),
        Some(m) => {
            let basis = if m.basis < m.samples {
                format!("projected on {} of them", m.basis)
            } else {
                "exact GP".to_string()
            };
            s.push_str(&format!(
                "default model: fitted on {} samples ({basis}) in {:.1} s; learnt valve rise {:.1} ms, \
                 measurement scatter {:.2} mm per axis\n",
                m.samples, m.fit_s, m.rise_ms, m.noise_mm
            ));
            if info.samples > m.samples {
                s.push_str(&format!(
                    "  {} samples have joined since; it is refitted once they are 10 % more\n",
                    info.samples - m.samples
                ));
            }
        }
    }
    s
}

/// `paulctl eval`.
pub async fn eval(a: EvalArgs, cfg: &LoadedConfig) -> anyhow::Result<()> {
    let union = paul_common::dataset::read_datasets(&a.datasets)?;
    anyhow::ensure!(
        union.samples.len() > a.holdout + 2,
        "--holdout {}: the datasets hold only {} samples",
        a.holdout,
        union.samples.len()
    );
    let (train, test) = eval::split(&union.samples, a.holdout, a.seed);
    let t_max = train.iter().map(|s| s.t_max_ms).fold(0.0, f64::max);
    let table = paul_kinematics::Table::from_samples(None, &train)?;
    let mut solver = Solver::new(SolverConfig::new(cfg.rig.rig.t_max_ms.max(t_max)), table);
    solver.fit()?;
    let methods: Vec<Method> = match a.method {
        MethodArg::Both => vec![Method::Paper, Method::Default],
        m => vec![m.one()],
    };
    let report = match a.pose_source {
        RunOn::Physics => {
            let mut params = cfg.rig.sim.clone().unwrap_or_default();
            params.payload_g = test.first().map_or(params.payload_g, |s| s.meta.payload_g);
            let arm = paul_twin::physics::Arm::new(&params, cfg.rig.arm.segments)?;
            let mut gen = paul_twin::generator::Generator::new(
                arm,
                paul_twin::generator::GeneratorConfig {
                    t_max_ms: t_max,
                    noise_mm: 0.0,
                    ..Default::default()
                },
            );
            let mut run = |t: &[f64]| Some(gen.measure(t).position_mm);
            eval::evaluate(
                &solver,
                train.len(),
                &test,
                &methods,
                Some(&mut run),
                "physics",
            )
        }
        RunOn::Truth => {
            let mut motion = paul_common::motion::Motion::join(
                &a.service,
                cfg,
                paul_common::msg::PoseSource::Truth,
                10.0,
                &["motion", "valves", "sim"],
            )
            .await?;
            let handle = tokio::runtime::Handle::current();
            // Each answer is a move on the rig and a wait for it to settle.
            let bar = paul_lab::experiment::progress(
                (test.len() * methods.len()) as u64,
                "running IK answers on the rig",
            );
            let report = tokio::task::block_in_place(|| {
                // From zero, as the dataset's samples were measured; the
                // settled tip by the simulated truth.
                let mut run = |t: &[f64]| {
                    bar.inc(1);
                    match handle.block_on(motion.drive_from_zero(t)) {
                        Ok((pose, _)) => Some(pose.position_mm),
                        Err(why) => {
                            bar.println(format!("an IK answer did not run on the rig: {why}"));
                            None
                        }
                    }
                };
                eval::evaluate(
                    &solver,
                    train.len(),
                    &test,
                    &methods,
                    Some(&mut run),
                    "truth",
                )
            });
            bar.finish_and_clear();
            let _ = motion.session().close().await;
            report
        }
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", eval::format_report(&report));
    }
    Ok(())
}
