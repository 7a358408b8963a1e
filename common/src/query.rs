//! Typed zenoh queries, both ends: a client sends a request type and gets a
//! reply type back ([`query`]); a queryable parses its request
//! ([`parse_request`]) and answers with a type or an [`ErrorReply`]
//! ([`reply`]). Every JSON query of the rig goes through here, so the error
//! body of DESIGN §3 (`{"error","detail"}`) is built and read in one place.

use std::time::Duration;

use serde::de::DeserializeOwned;
use serde::Serialize;
use zenoh::bytes::Encoding;
use zenoh::query::Query;

use crate::msg::{ErrorKind, ErrorReply};

/// Why a query got no good answer.
#[derive(Debug, thiserror::Error)]
pub enum QueryError {
    /// `secs`: how long the query waited (its timeout, or less when the
    /// network gave up sooner, as when the link to the router went).
    #[error("no answer on {key} (waited {secs:.1} s): is the service running? (`paulctl status`)")]
    NoAnswer { key: String, secs: f64 },
    #[error("{key} refused: {}: {}", reply.error, reply.detail)]
    Refused { key: String, reply: ErrorReply },
    #[error("{key}: {message}")]
    Zenoh { key: String, message: String },
    #[error("{key} answered something this version cannot read: {message}")]
    BadReply { key: String, message: String },
}

impl QueryError {
    /// The service's error reply, when it answered with one.
    pub fn reply(&self) -> Option<&ErrorReply> {
        match self {
            QueryError::Refused { reply, .. } => Some(reply),
            _ => None,
        }
    }
}

/// A query zenoh ends this soon with no reply met no queryable it knew of.
const AT_ONCE: Duration = Duration::from_millis(50);
/// How long such a query waits for zenoh to learn of a queryable before it
/// is sent once more (see [`query`]).
pub const DISCOVERY_WAIT: Duration = Duration::from_millis(500);

/// Sends `body` as JSON to the queryable at `key` and reads its one reply as `R`.
///
/// A query zenoh ends at once with no reply met no queryable it knew of;
/// zenoh can be wrong about that for a moment (eclipse-zenoh/zenoh#2767:
/// routes not yet rebuilt after a peer or the router came or went), so it
/// waits up to [`DISCOVERY_WAIT`] for a queryable to be declared to this
/// session and, if one is, is sent once more.
pub async fn query<R: DeserializeOwned>(
    session: &zenoh::Session,
    key: &str,
    body: &impl Serialize,
    timeout: Duration,
) -> Result<R, QueryError> {
    let payload = serde_json::to_vec(body).map_err(|e| QueryError::Zenoh {
        key: key.to_string(),
        message: format!("cannot encode the request: {e}"),
    })?;
    let sent = std::time::Instant::now();
    let mut first = ask(session, key, &payload, timeout).await?;
    if first.is_none()
        && sent.elapsed() < AT_ONCE
        && appears(session, key, DISCOVERY_WAIT.min(timeout)).await
    {
        let left = timeout.saturating_sub(sent.elapsed());
        first = ask(session, key, &payload, left).await?;
    }
    let Some(reply) = first else {
        return Err(QueryError::NoAnswer {
            key: key.to_string(),
            secs: sent.elapsed().as_secs_f64(),
        });
    };
    match reply.result() {
        Ok(sample) => {
            serde_json::from_slice(&sample.payload().to_bytes()).map_err(|e| QueryError::BadReply {
                key: key.to_string(),
                message: e.to_string(),
            })
        }
        Err(err) => {
            let bytes = err.payload().to_bytes();
            match serde_json::from_slice::<ErrorReply>(&bytes) {
                Ok(reply) => Err(QueryError::Refused {
                    key: key.to_string(),
                    reply,
                }),
                // Not a service's answer but zenoh's own: "Timeout" when the
                // queryable went away (or stayed silent) with the query open.
                Err(_) if &bytes[..] == b"Timeout" => Err(QueryError::NoAnswer {
                    key: key.to_string(),
                    secs: sent.elapsed().as_secs_f64(),
                }),
                Err(_) => Err(QueryError::Zenoh {
                    key: key.to_string(),
                    message: String::from_utf8_lossy(&bytes).into_owned(),
                }),
            }
        }
    }
}

/// One get: its first reply, or none when zenoh ended it without one.
async fn ask(
    session: &zenoh::Session,
    key: &str,
    payload: &[u8],
    timeout: Duration,
) -> Result<Option<zenoh::query::Reply>, QueryError> {
    let replies = session
        .get(key)
        .payload(payload.to_vec())
        .encoding(Encoding::APPLICATION_JSON)
        .timeout(timeout)
        .await
        .map_err(|e| QueryError::Zenoh {
            key: key.to_string(),
            message: e.to_string(),
        })?;
    Ok(replies.recv_async().await.ok())
}

/// Whether a queryable for `key` is (or, within `within`, becomes) known to
/// this session.
async fn appears(session: &zenoh::Session, key: &str, within: Duration) -> bool {
    let Ok(querier) = session.declare_querier(key.to_string()).await else {
        return false;
    };
    let Ok(changes) = querier.matching_listener().await else {
        return false;
    };
    if querier.matching_status().await.is_ok_and(|m| m.matching()) {
        return true;
    }
    let until_matching = async {
        while let Ok(m) = changes.recv_async().await {
            if m.matching() {
                return true;
            }
        }
        false
    };
    tokio::time::timeout(within, until_matching)
        .await
        .unwrap_or(false)
}

/// Parses a query's JSON payload as `T`; an absent payload parses as `{}`.
/// The error names the field serde stopped at.
pub fn parse_request<T: DeserializeOwned>(query: &Query) -> Result<T, ErrorReply> {
    let bytes = query
        .payload()
        .map(|p| p.to_bytes().into_owned())
        .unwrap_or_default();
    parse_json(if bytes.is_empty() { b"{}" } else { &bytes })
}

/// Parses `bytes` as `T`, with an error reply a person can act on: it
/// names the field serde stopped at (`target.position_mm`), when not the top.
pub fn parse_json<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, ErrorReply> {
    let name = short_type_name::<T>();
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let field = if path == "." {
            String::new()
        } else {
            format!("field `{path}`: ")
        };
        ErrorReply::bad_request(format!(
            "the request is not a valid {name}: {field}{}",
            e.inner()
        ))
    })?;
    de.end()
        .map_err(|e| ErrorReply::bad_request(format!("the request is not a valid {name}: {e}")))?;
    Ok(value)
}

fn short_type_name<T>() -> &'static str {
    let full = std::any::type_name::<T>();
    full.rsplit("::").next().unwrap_or(full)
}

/// Answers `query` with `result`: the value as JSON, or the error as a
/// `reply_err`. A failure to send is logged, never fatal.
pub async fn reply<T: Serialize>(query: &Query, result: Result<T, ErrorReply>) {
    let sent = match result {
        Ok(value) => match serde_json::to_vec(&value) {
            Ok(body) => {
                query
                    .reply(query.key_expr().clone(), body)
                    .encoding(Encoding::APPLICATION_JSON)
                    .await
            }
            Err(e) => {
                let err = ErrorReply::new(ErrorKind::Internal, format!("cannot encode: {e}"));
                send_error(query, &err).await
            }
        },
        Err(err) => {
            tracing::info!(key = %query.key_expr(), "request refused: {err}");
            send_error(query, &err).await
        }
    };
    if let Err(e) = sent {
        tracing::warn!(key = %query.key_expr(), "cannot answer a query: {e}");
    }
}

async fn send_error(query: &Query, err: &ErrorReply) -> zenoh::Result<()> {
    let body = serde_json::to_vec(err).unwrap_or_default();
    query
        .reply_err(body)
        .encoding(Encoding::APPLICATION_JSON)
        .await
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, serde::Deserialize)]
    #[allow(dead_code)] // the fields are only parsed
    struct Req {
        target: Target,
    }

    #[derive(Debug, serde::Deserialize)]
    #[allow(dead_code)]
    struct Target {
        position_mm: [f64; 3],
    }

    #[test]
    fn a_malformed_request_names_the_field() {
        let e = parse_json::<Req>(br#"{"target": {"position_mm": [0, 0]}}"#).unwrap_err();
        assert_eq!(e.error, ErrorKind::BadRequest);
        assert!(e.detail.contains("field `target.position_mm`"), "{e}");
        let e = parse_json::<Req>(b"{").unwrap_err();
        assert!(
            e.detail.starts_with("the request is not a valid Req: "),
            "{e}"
        );
        let e = parse_json::<Req>(br#"{"target": {"position_mm": [0, 0, 1]}} x"#).unwrap_err();
        assert!(e.detail.contains("trailing"), "{e}");
        assert!(parse_json::<Req>(br#"{"target": {"position_mm": [0, 0, 1]}}"#).is_ok());
    }
}
