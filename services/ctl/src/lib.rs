//! `paulctl`, the command line of the PAUL rig, as a library.
//!
//! - [`cli`]: the command line's grammar (every command, flag and help text);
//! - [`up`]: `paulctl up`, the launcher plus liveliness and supervision;
//! - [`launcher`]: starts the rig's services as child processes, prefixes their
//!   logs, stops them together (`paulctl up`);
//! - [`sim`]: fault injection on the simulated rig (`paulctl sim`);
//! - [`calibrate`]: camera calibration from the cameras' images
//!   (`paulctl calibrate intrinsics|extrinsics`);
//! - [`dataset`]: generated datasets and dataset summaries (`paulctl dataset`);
//! - [`kinematics`]: `paulctl fk|ik|eval`, kinematics queries and validation;
//! - [`valves`]: drive the valve bench by hand (`paulctl valves`);
//! - [`record`], [`campaign`], [`replay`]: recordings, campaigns and replay
//!   through the recorder; [`export`]: `paulctl dataset merge|export`;
//! - [`motion`]: `paulctl move|path|motion`, clients of the motion service;
//! - [`router`]: `paulctl router`, the zenohd router's config, passwords and check;
//! - [`error_line`]: how a failed command says why.

pub mod calibrate;
pub mod campaign;
pub mod cli;
pub mod dataset;
pub mod export;
pub mod kinematics;
pub mod launcher;
pub mod motion;
pub mod record;
pub mod replay;
pub mod router;
pub mod sim;
pub mod up;
pub mod valves;

/// A failed command's error and its causes on one line, each said once: our
/// errors name their cause in their own sentence ("F: cannot read the file:
/// no such file"), so a cause already said is not said again.
pub fn error_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let said = cause.to_string();
        if line.contains(&said) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&said);
    }
    line
}

#[cfg(test)]
mod tests {
    use anyhow::Context as _;

    #[test]
    fn an_error_says_each_cause_once() {
        let read = paul_common::dataset::read_raw("/nonexistent/run.mcap").unwrap_err();
        let e = Err::<(), _>(read).context("replaying").unwrap_err();
        let line = super::error_line(&e);
        assert!(
            line.starts_with("replaying: /nonexistent/run.mcap: cannot read the file: "),
            "{line}"
        );
        assert_eq!(line.matches("No such file").count(), 1, "{line}");
    }
}
