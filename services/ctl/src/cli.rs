//! The command line's grammar: every `paulctl` command, flag and its help
//! text, parsed by clap (the binary's `main.rs` dispatches on it).

use clap::{Parser, Subcommand};
use paul_common::runner::ServiceArgs;

use crate::dataset::DatasetCmd;
use crate::sim::SimCmd;
use crate::valves::ValvesCmd;

/// Drive and inspect a PAUL soft-arm rig (real or simulated).
///
/// Every command reads the rig file (`--config`, default deploy/sim.toml) and
/// joins the rig's zenoh network as it says; zenoh's `-m/-e/-l` options
/// override it, to reach a rig on another machine.
#[derive(Parser)]
#[command(name = "paulctl", version)]
pub struct Cli {
    #[command(subcommand)]
    pub cmd: Cmd,
}

#[derive(Subcommand)]
pub enum Cmd {
    /// Start the rig's services (the `[launch]` list) as child processes, print
    /// their logs prefixed with their names, start again one that dies (with
    /// back-off), stop them all on Ctrl-C/SIGTERM.
    Up(UpArgs),
    /// Which services are alive, per instance (from liveliness tokens).
    Status(StatusArgs),
    /// Inject faults into the simulated rig, change its payload, read its truth.
    Sim(SimArgs),
    /// Generate a dataset from the simulated physics, or summarise dataset files.
    Dataset(DatasetArgs),
    /// Drive the valve bench by hand: inflate, exhaust, set, vent, e-stop, rearm, LED, state.
    Valves(ValvesArgs),
    /// Forward kinematics: nine times -> pose (the solver, or --dataset in-process).
    Fk(crate::kinematics::FkArgs),
    /// Inverse kinematics: position (and orientation) -> nine times.
    Ik(crate::kinematics::IkArgs),
    /// The paper's validation of both methods on held-out samples.
    Eval(crate::kinematics::EvalArgs),
    /// The solver's table and its `default` model: how many samples, from
    /// which datasets, and what the model was fitted on and learnt.
    Solver(crate::kinematics::SolverArgs),
    /// Record zenoh keys to MCAP with the recorder: start, stop, status.
    Record(crate::record::RecordArgs),
    /// Sampling campaigns run by the recorder: start, status, stop, resume.
    Campaign(crate::campaign::CampaignArgs),
    /// Republish a recording's messages with their recorded timing.
    Replay(crate::replay::ReplayArgs),
    /// Calibrate the cameras from their images: lenses (intrinsics), then
    /// their poses in the rig frame (extrinsics); writes `[calibration] file`.
    Calibrate(crate::calibrate::CalibrateArgs),
    /// Move the tip to a position (and orientation) through the motion
    /// service: IK, the valves, the settled pose measured; `--closed-loop`
    /// corrects from the cameras.
    Move(crate::motion::MoveArgs),
    /// Move through a file of targets (CSV or JSON), or draw a shape
    /// (`--shape square|triangle|circle`), without returning to zero.
    Path(crate::motion::PathArgs),
    /// The motion service: stop the running move or path, or what it is doing.
    Motion(crate::motion::MotionArgs),
    /// Rerun one of the paper's experiments; writes a report folder (plots, CSV, report.md).
    Experiment(paul_lab::experiment::ExperimentArgs),
    /// The zenohd router's files: its config with access control, the users'
    /// passwords, a check of a config; needs no rig.
    Router(crate::router::RouterArgs),
}

#[derive(clap::Args)]
pub struct ValvesArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    #[command(subcommand)]
    pub cmd: ValvesCmd,
}

#[derive(clap::Args)]
pub struct DatasetArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    #[command(subcommand)]
    pub cmd: DatasetCmd,
}

#[derive(clap::Args)]
pub struct SimArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    #[command(subcommand)]
    pub cmd: SimCmd,
}

#[derive(clap::Args)]
pub struct UpArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Folder of the paul-* binaries (default: beside paulctl).
    #[arg(long)]
    pub bin_dir: Option<std::path::PathBuf>,
    /// How long to wait for every service to come alive, seconds.
    #[arg(long, default_value_t = 30)]
    pub alive_timeout: u64,
    /// How long a service gets to stop after SIGTERM before SIGKILL, seconds.
    #[arg(long, default_value_t = 5)]
    pub grace: u64,
    /// Start a zenohd router with this config first (`paulctl router config`)
    /// and make every service its client, at the config's first listen endpoint.
    #[arg(long, value_name = "ROUTER_CONFIG")]
    pub router: Option<std::path::PathBuf>,
    /// A folder of `<user>.cred` files (`paulctl router passwords`): each
    /// service signs in as `<service>@<namespace>`, paulctl as `operator@<namespace>`.
    #[arg(long, value_name = "DIR")]
    pub credentials: Option<std::path::PathBuf>,
}

#[derive(clap::Args)]
pub struct StatusArgs {
    #[command(flatten)]
    pub service: ServiceArgs,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// How long to collect liveliness answers, milliseconds.
    #[arg(long, default_value_t = 1500)]
    pub wait_ms: u64,
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    /// Every argument of every command, as `paulctl <path> --<flag>`, that
    /// `--help` would list without a word of explanation.
    fn undocumented(cmd: &clap::Command, path: &str, out: &mut Vec<String>) {
        for arg in cmd.get_arguments() {
            let name = arg.get_id().as_str();
            if matches!(name, "help" | "version") {
                continue;
            }
            if arg.get_help().is_none() && arg.get_long_help().is_none() {
                out.push(format!("{path} {name}"));
            }
        }
        for sub in cmd.get_subcommands() {
            undocumented(sub, &format!("{path} {}", sub.get_name()), out);
        }
    }

    #[test]
    fn every_flag_and_argument_has_help_text() {
        let mut missing = Vec::new();
        undocumented(&Cli::command(), "paulctl", &mut missing);
        assert!(missing.is_empty(), "without help text: {missing:#?}");
    }

    #[test]
    fn the_command_line_is_well_formed() {
        Cli::command().debug_assert();
    }

    fn parse(line: &str) -> Result<Cmd, clap::Error> {
        Cli::try_parse_from(line.split_whitespace()).map(|c| c.cmd)
    }

    /// The error clap gives for `line`, which must not parse.
    fn refused(line: &str) -> String {
        match parse(line) {
            Ok(_) => panic!("`{line}` was accepted"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn a_closed_loop_move_parses_as_written_in_the_readme() {
        let Ok(Cmd::Move(m)) =
            parse("paulctl move --position 20,-30,-375 --closed-loop --tol-mm 0.5")
        else {
            panic!("not a move");
        };
        assert_eq!(m.position, vec![20.0, -30.0, -375.0]);
        assert!(m.steer.closed_loop);
        assert_eq!((m.steer.tol_mm, m.steer.max_steps), (0.5, 4));
        assert_eq!(m.steer.pose_source, paul_common::msg::PoseSource::Beacon);
    }

    #[test]
    fn a_shape_path_needs_its_size_and_centre() {
        let Ok(Cmd::Path(p)) =
            parse("paulctl path --shape square --size 60 --center 0,0,-385 --points 20")
        else {
            panic!("not a path");
        };
        assert_eq!((p.size, p.points), (Some(60.0), Some(20)));
        assert_eq!(p.center, Some(vec![0.0, 0.0, -385.0]));
        let e = refused("paulctl path --shape square --size 60");
        assert!(e.to_string().contains("--center"), "{e}");
        refused("paulctl path deploy/paths/demo.csv --shape circle");
    }

    #[test]
    fn bad_values_are_refused_naming_the_flag() {
        let e = refused("paulctl move --position 1,2,x");
        assert!(e.to_string().contains("--position"), "{e}");
        let e = refused("paulctl move --position 1,2,3 --pose-source sky");
        assert!(e.to_string().contains("--pose-source"), "{e}");
        refused("paulctl fly");
    }
}
