//! The rig's status (`paulctl status`): which services are alive, per
//! instance, read from the liveliness tokens
//! `<ns>/@alive/<service>/<instance>`, and which expected ones are missing.

use std::collections::BTreeSet;
use std::time::Duration;

use crate::Keys;
use serde::{Deserialize, Serialize};

/// One live (or expected but missing) service instance.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub struct Entry {
    pub service: String,
    /// `None` for an expected service with no live instance.
    pub instance: Option<String>,
    pub alive: bool,
}

/// The rig's status: live instances, then expected services that are missing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Status {
    pub namespace: String,
    pub services: Vec<Entry>,
}

impl Status {
    /// Builds the status from live `(service, instance)` pairs and the
    /// services the rig is expected to run: `service` (any instance) or
    /// `service:instance` (that one, as the cameras' `camera:cam0`).
    pub fn new(namespace: &str, live: &BTreeSet<(String, String)>, expected: &[String]) -> Self {
        let mut services: Vec<Entry> = live
            .iter()
            .map(|(s, i)| Entry {
                service: s.clone(),
                instance: Some(i.clone()),
                alive: true,
            })
            .collect();
        for s in expected {
            let (service, instance) = match s.split_once(':') {
                Some((service, instance)) => (service, Some(instance)),
                None => (s.as_str(), None),
            };
            let alive = live
                .iter()
                .any(|(l, i)| l == service && instance.is_none_or(|want| want == i));
            if !alive {
                services.push(Entry {
                    service: service.to_string(),
                    instance: instance.map(str::to_string),
                    alive: false,
                });
            }
        }
        services.sort();
        Self {
            namespace: namespace.to_string(),
            services,
        }
    }

    /// Expected services without a live instance (`service` or
    /// `service:instance`).
    pub fn missing(&self) -> Vec<String> {
        self.services
            .iter()
            .filter(|e| !e.alive)
            .map(|e| match &e.instance {
                Some(i) => format!("{}:{i}", e.service),
                None => e.service.clone(),
            })
            .collect()
    }

    /// A table for a person.
    pub fn table(&self) -> String {
        let mut out = format!("{:<14} {:<24} {}\n", "SERVICE", "INSTANCE", "STATE");
        for e in &self.services {
            out.push_str(&format!(
                "{:<14} {:<24} {}\n",
                e.service,
                e.instance.as_deref().unwrap_or("-"),
                if e.alive { "alive" } else { "MISSING" }
            ));
        }
        let alive = self.services.iter().filter(|e| e.alive).count();
        out.push_str(&format!(
            "{alive} alive, {} missing (namespace {})\n",
            self.missing().len(),
            self.namespace
        ));
        out
    }
}

/// Reads the live `(service, instance)` pairs of the rig.
pub async fn live_services(
    session: &zenoh::Session,
    keys: &Keys,
    timeout: Duration,
) -> zenoh::Result<BTreeSet<(String, String)>> {
    let replies = session
        .liveliness()
        .get(keys.alive_all())
        .timeout(timeout)
        .await?;
    let mut live = BTreeSet::new();
    while let Ok(reply) = replies.recv_async().await {
        if let Ok(sample) = reply.result() {
            if let Some(pair) = keys.parse_alive(sample.key_expr().as_str()) {
                live.insert(pair);
            }
        }
    }
    Ok(live)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_services_are_listed_after_live_ones() {
        let live: BTreeSet<_> = [
            ("sim".to_string(), "a".to_string()),
            ("sim".into(), "b".into()),
        ]
        .into_iter()
        .collect();
        let s = Status::new("paul", &live, &["sim".into(), "valves".into()]);
        assert_eq!(s.missing(), vec!["valves"]);
        assert_eq!(s.services.len(), 3);
        let json = serde_json::to_value(&s).unwrap();
        assert_eq!(json["services"][0]["instance"], "a");
        assert_eq!(json["services"][2]["alive"], false);
        assert!(s.table().contains("MISSING"));
    }

    #[test]
    fn an_expected_instance_is_missing_until_that_one_is_alive() {
        let live: BTreeSet<_> = [("camera".to_string(), "cam1".to_string())]
            .into_iter()
            .collect();
        let s = Status::new("paul", &live, &["camera:cam0".into(), "camera:cam1".into()]);
        assert_eq!(s.missing(), vec!["camera:cam0"]);
        let s = Status::new("paul", &live, &["camera".into()]);
        assert!(s.missing().is_empty());
    }
}
