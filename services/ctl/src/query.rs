//! One JSON query to a rig service, as every `paulctl` command that asks
//! something does: send a body, wait for the one reply, turn a `reply_err`
//! (`{"error","detail"}`) into an error a person can read.

use std::time::Duration;

use paul_common::msg::ErrorReply;
use zenoh::bytes::Encoding;

/// Why a query got no good answer.
#[derive(Debug, thiserror::Error)]
pub enum QueryError {
    #[error("no answer on {key} within {secs:.1} s: is the service running? (`paulctl status`)")]
    NoAnswer { key: String, secs: f64 },
    #[error("{key} refused: {error}: {detail}")]
    Refused {
        key: String,
        error: String,
        detail: String,
    },
    #[error("{key}: {message}")]
    Zenoh { key: String, message: String },
    #[error("{key} answered something that is not JSON: {message}")]
    NotJson { key: String, message: String },
}

/// Sends `body` (JSON) to the queryable at `key` and returns its JSON reply.
pub async fn query_json(
    session: &zenoh::Session,
    key: &str,
    body: &serde_json::Value,
    timeout: Duration,
) -> Result<serde_json::Value, QueryError> {
    let replies = session
        .get(key)
        .payload(serde_json::to_vec(body).expect("JSON value serialises"))
        .encoding(Encoding::APPLICATION_JSON)
        .timeout(timeout)
        .await
        .map_err(|e| QueryError::Zenoh {
            key: key.to_string(),
            message: e.to_string(),
        })?;
    let Ok(reply) = replies.recv_async().await else {
        return Err(QueryError::NoAnswer {
            key: key.to_string(),
            secs: timeout.as_secs_f64(),
        });
    };
    match reply.result() {
        Ok(sample) => {
            serde_json::from_slice(&sample.payload().to_bytes()).map_err(|e| QueryError::NotJson {
                key: key.to_string(),
                message: e.to_string(),
            })
        }
        Err(err) => {
            let bytes = err.payload().to_bytes();
            let (error, detail) = match serde_json::from_slice::<ErrorReply>(&bytes) {
                Ok(e) => (e.error, e.detail),
                Err(_) => ("error".into(), String::from_utf8_lossy(&bytes).into_owned()),
            };
            Err(QueryError::Refused {
                key: key.to_string(),
                error,
                detail,
            })
        }
    }
}
