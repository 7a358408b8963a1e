//! Why zenoh could not connect. `zenoh::open` returns only "Unable to
//! connect to any of [...]" and logs the cause (a certificate expired or made
//! for another name, the router closing the link on a refused sign-in);
//! [`Catch`] is a tracing layer that keeps the last such cause, so a refusal
//! can be reported with its reason rather than retried in silence.

use std::sync::Mutex;

use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::layer::{Context, Layer};

static LAST: Mutex<Option<String>> = Mutex::new(None);

/// Keeps the last connection failure zenoh logs (any level, any filter).
pub struct Catch;

struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
}

impl<S: Subscriber> Layer<S> for Catch {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let meta = event.metadata();
        if *meta.level() > Level::WARN || !meta.target().starts_with("zenoh") {
            return;
        }
        let mut m = Message(String::new());
        event.record(&mut m);
        if let Some(why) = cause(&m.0) {
            *LAST.lock().unwrap_or_else(|e| e.into_inner()) = Some(why);
        }
    }
}

/// The cause in one of zenoh's connection-failure messages, if it is one.
pub fn cause(message: &str) -> Option<String> {
    let text = crate::one_line(message);
    let text = text
        .split(" at /")
        .next()
        .unwrap_or(&text)
        .trim_end_matches('.');
    if text.contains("close message") && text.contains("Syn") {
        return Some(
            "the router closed the connection while signing in: \
             a wrong password, an unknown user, or no credentials"
                .into(),
        );
    }
    let rest = text.strip_prefix("Unable to connect to ")?;
    if rest.starts_with("any of") {
        return None;
    }
    // "tls/h:p! Can not create a new TLS link bound to …: invalid peer certificate: Expired"
    let (_endpoint, why) = rest.split_once("! ")?;
    let why = match why.rsplit_once(": ") {
        Some((_, last)) if why.contains("invalid peer certificate") => {
            format!("the router's certificate is not accepted: {last}")
        }
        _ => why.replace('[', ""),
    };
    Some(why)
}

/// Whether a cause says nothing answered at all (the router not started,
/// its host unreachable), rather than a router that refused.
pub fn is_absence(cause: &str) -> bool {
    const ABSENT: [&str; 5] = [
        "Connection refused",
        "timed out",
        "No route to host",
        "Network is unreachable",
        "Host is unreachable",
    ];
    ABSENT.iter().any(|a| cause.contains(a))
}

/// What [`Catch`] needs to see: zenoh's warnings and errors only, so no
/// other event is ever made for it.
pub fn filter() -> tracing_subscriber::filter::Targets {
    tracing_subscriber::filter::Targets::new().with_target("zenoh", Level::WARN)
}

/// Takes the last cause caught (and forgets it).
pub fn take() -> Option<String> {
    LAST.lock().unwrap_or_else(|e| e.into_inner()).take()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenoh_messages_give_their_cause() {
        let tls = "Unable to connect to tls/127.0.0.1:7601! Can not create a new TLS link bound to \
                   IpAddress(V4(Ipv4Addr([127, 0, 0, 1]))): invalid peer certificate: Expired at /root/x.rs:378.";
        assert_eq!(
            cause(tls).unwrap(),
            "the router's certificate is not accepted: Expired"
        );
        let refused = "Received a close message (reason GENERIC) in response to an OpenSyn on: \
                       TransportLinkUnicast { .. } at /root/open.rs:526.";
        assert!(cause(refused).unwrap().contains("wrong password"));
        assert!(cause("Unable to connect to any of [Single(tcp/127.0.0.1:7600)]!").is_none());
        let absent =
            "Unable to connect to tcp/10.1.1.1:7447! Can not create a new TCP link bound to \
                      tcp/10.1.1.1:7447: [10.1.1.1:7447: Connection refused (os error 111)";
        assert!(is_absence(&cause(absent).unwrap()));
        assert!(!is_absence(&cause(tls).unwrap()));
        assert!(cause("Some other warning").is_none());
    }
}
