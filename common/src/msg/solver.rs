//! Kinematics solver: suggest requests and replies, eval reports (solver, `paulctl fk|ik|eval`).

use serde::{Deserialize, Serialize};

use super::Method;

/// `<ns>/solver/suggest` request: how many time vectors, and their `t_max`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuggestRequest {
    pub count: usize,
    /// Longest time, ms (default: the table's `t_max_ms`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_max_ms: Option<f64>,
}

/// `<ns>/solver/suggest` reply: time vectors under the paper's rules (at
/// most two bladders per segment, each below `t_max_ms`), most informative first.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SuggestReply {
    pub times_ms: Vec<Vec<f64>>,
    /// How they were chosen (`stratified_maximin`, or `uniform` with no model yet).
    pub strategy: String,
}

/// What the solver's `info` summary says of its config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolverSummary {
    /// Dataset files loaded at start (resolved paths).
    pub datasets: Vec<String>,
    pub t_max_ms: f64,
}

/// Mean, median and standard deviation of a set of errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    pub mean: f64,
    pub median: f64,
    pub std: f64,
    pub max: f64,
    pub count: usize,
}

/// One method's figures in an evaluation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodEval {
    pub method: Method,
    /// FK position error on held-out samples, mm.
    pub fk_mm: ErrorStats,
    /// IK: distance between each target and the pose the rig reached, mm.
    pub ik_mm: Option<ErrorStats>,
    /// IK answers the solver flagged unreachable.
    pub ik_unreachable: usize,
}

/// `paulctl eval --json`: the paper's validation, both methods in one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Training samples, held-out samples.
    pub train: usize,
    pub holdout: usize,
    pub t_max_ms: f64,
    /// Where reached poses came from: `physics` (in-process simulated
    /// physics), `truth` (`<ns>/sim/truth`) or `none` (FK only).
    pub pose_source: String,
    pub methods: Vec<MethodEval>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T>(text: &str, expected: T)
    where
        T: Serialize + serde::de::DeserializeOwned + PartialEq + std::fmt::Debug,
    {
        let parsed: T = serde_json::from_str(text).expect("literal parses");
        assert_eq!(parsed, expected);
        let back = serde_json::to_value(&parsed).unwrap();
        let literal: serde_json::Value = serde_json::from_str(text).unwrap();
        assert_eq!(back, literal);
    }

    #[test]
    fn suggest() {
        round_trip(
            r#"{"count":2,"t_max_ms":600.0}"#,
            SuggestRequest {
                count: 2,
                t_max_ms: Some(600.0),
            },
        );
        round_trip(
            r#"{"times_ms":[[0.0,1.0,2.0,0.0,1.0,2.0,0.0,1.0,2.0]],"strategy":"stratified_maximin"}"#,
            SuggestReply {
                times_ms: vec![vec![0.0, 1.0, 2.0, 0.0, 1.0, 2.0, 0.0, 1.0, 2.0]],
                strategy: "stratified_maximin".into(),
            },
        );
        assert!(serde_json::from_str::<SuggestRequest>(r#"{"cout":2}"#).is_err());
    }

    #[test]
    fn summary_and_eval() {
        round_trip(
            r#"{"datasets":["/r/sim-1200.mcap"],"t_max_ms":1000.0}"#,
            SolverSummary {
                datasets: vec!["/r/sim-1200.mcap".into()],
                t_max_ms: 1000.0,
            },
        );
        let stats = ErrorStats {
            mean: 2.0,
            median: 1.5,
            std: 0.5,
            max: 4.0,
            count: 40,
        };
        round_trip(
            r#"{"train":1146,"holdout":40,"t_max_ms":1000.0,"pose_source":"physics",
            "methods":[{"method":"paper","fk_mm":{"mean":2.0,"median":1.5,"std":0.5,"max":4.0,"count":40},
            "ik_mm":null,"ik_unreachable":0}]}"#,
            EvalReport {
                train: 1146,
                holdout: 40,
                t_max_ms: 1000.0,
                pose_source: "physics".into(),
                methods: vec![MethodEval {
                    method: Method::Paper,
                    fk_mm: stats,
                    ik_mm: None,
                    ik_unreachable: 0,
                }],
            },
        );
    }
}
