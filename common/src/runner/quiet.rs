//! zenoh's log lines that say nothing to a user, kept off the terminal:
//! `Received Data for unknown expr_id` is logged (as an error) when a
//! message reaches a key declaration this session has just dropped (a
//! subscriber undeclared while data for it was in flight, as every
//! experiment's step does). Nothing wanted is lost; `PAUL_LOG=trace` still
//! shows everything else zenoh says.

use tracing::field::{Field, Visit};
use tracing::{Event, Metadata};
use tracing_subscriber::layer::{Context, Filter};

/// The messages dropped, by how they start.
const NOISE: &[&str] = &["Received Data for unknown expr_id"];

/// A filter that drops [`NOISE`] from zenoh's session and passes the rest.
pub struct Quiet;

impl<S> Filter<S> for Quiet {
    fn enabled(&self, _meta: &Metadata<'_>, _cx: &Context<'_, S>) -> bool {
        true
    }

    fn event_enabled(&self, event: &Event<'_>, _cx: &Context<'_, S>) -> bool {
        if !event.metadata().target().starts_with("zenoh") {
            return true;
        }
        let mut noise = Noise(false);
        event.record(&mut noise);
        !noise.0
    }
}

/// Whether an event's message is one of [`NOISE`].
struct Noise(bool);

impl Visit for Noise {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            let text = format!("{value:?}");
            self.0 = NOISE.iter().any(|n| text.starts_with(n));
        }
    }

    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0 = NOISE.iter().any(|n| value.starts_with(n));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};
    use tracing_subscriber::layer::SubscriberExt as _;
    use tracing_subscriber::Layer as _;

    /// Collects every event's message that reaches it.
    #[derive(Clone, Default)]
    struct Seen(Arc<Mutex<Vec<String>>>);

    impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for Seen {
        fn on_event(&self, event: &Event<'_>, _cx: tracing_subscriber::layer::Context<'_, S>) {
            struct Msg(String);
            impl Visit for Msg {
                fn record_debug(&mut self, f: &Field, v: &dyn std::fmt::Debug) {
                    if f.name() == "message" {
                        self.0 = format!("{v:?}");
                    }
                }
            }
            let mut m = Msg(String::new());
            event.record(&mut m);
            self.0.lock().unwrap().push(m.0);
        }
    }

    #[test]
    fn the_unknown_expr_id_line_is_dropped_and_everything_else_passes() {
        let seen = Seen::default();
        let subscriber = tracing_subscriber::registry().with(seen.clone().with_filter(Quiet));
        tracing::subscriber::with_default(subscriber, || {
            tracing::error!(target: "zenoh::api::session", "Received Data for unknown expr_id: {}", 7);
            tracing::error!(target: "zenoh::api::session", "Received Data for unknown key_expr: bad");
            tracing::error!(target: "paul_recorder", "Received Data for unknown expr_id: ours");
        });
        assert_eq!(
            *seen.0.lock().unwrap(),
            [
                "Received Data for unknown key_expr: bad",
                "Received Data for unknown expr_id: ours"
            ]
        );
    }
}
