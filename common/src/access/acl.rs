//! `zenohd`'s `access_control` section (zenoh 1.10's field names), built
//! from the rig's [`Grants`]: default deny, one subject per user, and for
//! each thing a user may do, the router's ingress and egress rules that let
//! it through (a put is checked coming in from the publisher and going out
//! to each subscriber, a query going in and out, and its reply back).

use serde::{Deserialize, Serialize};

use super::Grants;
use crate::Keys;

/// The `access_control` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccessControl {
    pub enabled: bool,
    pub default_permission: Permission,
    pub rules: Vec<Rule>,
    pub subjects: Vec<Subject>,
    pub policies: Vec<Policy>,
}

/// Allow or deny.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Permission {
    Allow,
    Deny,
}

/// A message kind an ACL rule names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Message {
    Put,
    Delete,
    DeclareSubscriber,
    Query,
    DeclareQueryable,
    Reply,
    LivelinessToken,
    DeclareLivelinessSubscriber,
    LivelinessQuery,
}

/// Into the router (from the subject) or out of it (to the subject).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Flow {
    Ingress,
    Egress,
}

/// One rule: these messages, this way, on these keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rule {
    pub id: String,
    pub messages: Vec<Message>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flows: Option<Vec<Flow>>,
    pub permission: Permission,
    pub key_exprs: Vec<String>,
}

/// Who a policy is for; a subject with no field at all is everyone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Subject {
    pub id: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub usernames: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cert_common_names: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interfaces: Option<Vec<String>>,
}

/// Rules given to subjects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Policy {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    pub rules: Vec<String>,
    pub subjects: Vec<String>,
}

/// The subject id of every connected session, for the e-stop.
pub const ANYONE: &str = "anyone";
/// The rule that lets anyone put `<ns>/valves/estop` and `<ns>/motion/stop`.
const ANYONE_PUTS_STOPS: &str = "anyone puts the e-stop or the motion stop";
/// The rule that lets anyone hear of the stops' subscribers.
const ANYONE_HEARS_OF_STOPPERS: &str = "anyone hears of the stops' subscribers";

/// One user's rules, from what it may do.
pub fn user_rules(g: &Grants) -> Vec<Rule> {
    use Flow::{Egress, Ingress};
    use Message::*;
    let mut rules = Vec::new();
    let mut rule = |what: &str, messages: &[Message], flow: Flow, keys: &[String]| {
        if !keys.is_empty() {
            rules.push(Rule {
                id: format!("{} {what}", g.user),
                messages: messages.to_vec(),
                flows: Some(vec![flow]),
                permission: Permission::Allow,
                key_exprs: keys.to_vec(),
            });
        }
    };
    rule("publishes", &[Put, Delete], Ingress, &g.publish);
    // Its publications go out only when it hears of their subscribers.
    rule(
        "hears of subscribers",
        &[DeclareSubscriber],
        Egress,
        &g.publish,
    );
    rule("subscribes", &[DeclareSubscriber], Ingress, &g.subscribe);
    rule("receives", &[Put, Delete], Egress, &g.subscribe);
    rule("queries", &[Query], Ingress, &g.query);
    rule("hears of answerers", &[DeclareQueryable], Egress, &g.query);
    rule("receives replies", &[Reply], Egress, &g.query);
    rule("answers", &[DeclareQueryable, Reply], Ingress, &g.answer);
    rule("is asked", &[Query], Egress, &g.answer);
    let token: Vec<String> = g.alive_token.iter().cloned().collect();
    rule("is alive", &[LivelinessToken], Ingress, &token);
    if g.watch_alive {
        let all = vec![alive_of(&g.user)];
        rule(
            "watches who is alive",
            &[DeclareLivelinessSubscriber, LivelinessQuery],
            Ingress,
            &all,
        );
        rule("sees who is alive", &[LivelinessToken, Reply], Egress, &all);
    }
    rules
}

/// `<ns>/@alive/**` of a user `<role>@<ns>`.
fn alive_of(user: &str) -> String {
    let ns = user.rsplit_once('@').map_or(user, |(_, ns)| ns);
    Keys::new(ns).alive_all()
}

/// The whole section for the rigs of `namespaces`: every user of each, and
/// the e-stop and the motion stop of each open to anyone connected.
pub fn access_control(namespaces: &[Keys]) -> AccessControl {
    let mut rules = Vec::new();
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    for keys in namespaces {
        for g in super::rig_users(keys) {
            let mine = user_rules(&g);
            subjects.push(Subject {
                id: g.user.clone(),
                usernames: Some(vec![g.user.clone()]),
                ..Subject::default()
            });
            policies.push(Policy {
                id: Some(g.user.clone()),
                rules: mine.iter().map(|r| r.id.clone()).collect(),
                subjects: vec![g.user.clone()],
            });
            rules.extend(mine);
        }
    }
    // The e-stop and the motion stop of every rig: anyone may put them, and
    // hears of their subscribers (the gateway, the motion service) so that
    // the put goes out.
    let stops: Vec<String> = namespaces
        .iter()
        .flat_map(|k| [k.valves_estop(), k.motion_stop()])
        .collect();
    rules.push(Rule {
        id: ANYONE_PUTS_STOPS.into(),
        messages: vec![Message::Put],
        flows: Some(vec![Flow::Ingress]),
        permission: Permission::Allow,
        key_exprs: stops.clone(),
    });
    rules.push(Rule {
        id: ANYONE_HEARS_OF_STOPPERS.into(),
        messages: vec![Message::DeclareSubscriber],
        flows: Some(vec![Flow::Egress]),
        permission: Permission::Allow,
        key_exprs: stops,
    });
    subjects.push(Subject {
        id: ANYONE.into(),
        ..Subject::default()
    });
    policies.push(Policy {
        id: Some("stops".into()),
        rules: vec![ANYONE_PUTS_STOPS.into(), ANYONE_HEARS_OF_STOPPERS.into()],
        subjects: vec![ANYONE.into()],
    });
    AccessControl {
        enabled: true,
        default_permission: Permission::Deny,
        rules,
        subjects,
        policies,
    }
}

/// A rule key outside every rig namespace given, as `(rule id, key)`.
pub fn keys_outside<'a>(acl: &'a AccessControl, namespaces: &[&str]) -> Vec<(&'a str, &'a str)> {
    acl.rules
        .iter()
        .flat_map(|r| r.key_exprs.iter().map(move |k| (r.id.as_str(), k.as_str())))
        .filter(|(_, k)| {
            !namespaces
                .iter()
                .any(|ns| k.strip_prefix(ns).is_some_and(|rest| rest.starts_with('/')))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::access::covers;

    /// Whether the router lets `user` (or anyone, for [`ANYONE`]) send or
    /// be sent `message` on `key` that way, by the policies of `acl`.
    fn allowed(acl: &AccessControl, user: &str, message: Message, flow: Flow, key: &str) -> bool {
        acl.policies
            .iter()
            .filter(|p| p.subjects.iter().any(|s| s == user || s == ANYONE))
            .flat_map(|p| &p.rules)
            .filter_map(|id| acl.rules.iter().find(|r| &r.id == id))
            .any(|r| {
                r.permission == Permission::Allow
                    && r.messages.contains(&message)
                    && r.flows.as_ref().is_none_or(|f| f.contains(&flow))
                    && r.key_exprs.iter().any(|k| covers(k, key))
            })
    }

    /// A query from `user` on `key` gets in, and its replies get back.
    fn may_query(acl: &AccessControl, user: &str, key: &str) -> bool {
        allowed(acl, user, Message::Query, Flow::Ingress, key)
            && allowed(acl, user, Message::Reply, Flow::Egress, key)
    }

    #[test]
    fn the_viewer_cannot_move_the_arm_the_operator_can() {
        let keys = Keys::default();
        let acl = access_control(std::slice::from_ref(&keys));
        for k in [keys.motion_move(), keys.motion_path(), keys.motion_drive()] {
            assert!(!may_query(&acl, "viewer@paul", &k), "viewer queries {k}");
            assert!(may_query(&acl, "operator@paul", &k), "operator queries {k}");
            assert!(
                allowed(&acl, "motion@paul", Message::Query, Flow::Egress, &k),
                "motion is asked {k}"
            );
            assert!(allowed(
                &acl,
                "motion@paul",
                Message::Reply,
                Flow::Ingress,
                &k
            ));
        }
        let info = keys.service_info("motion");
        assert!(may_query(&acl, "viewer@paul", &info));
        assert!(may_query(&acl, "operator@paul", &info));
        let progress = keys.motion_progress();
        assert!(allowed(
            &acl,
            "motion@paul",
            Message::Put,
            Flow::Ingress,
            &progress
        ));
        for u in ["viewer@paul", "operator@paul"] {
            assert!(allowed(
                &acl,
                u,
                Message::DeclareSubscriber,
                Flow::Ingress,
                &progress
            ));
            assert!(
                allowed(&acl, u, Message::Put, Flow::Egress, &progress),
                "{u}"
            );
            assert!(
                !allowed(&acl, u, Message::Put, Flow::Ingress, &progress),
                "{u}"
            );
        }
    }

    #[test]
    fn motion_may_drive_the_valves_and_ask_the_solver_and_nothing_else() {
        let keys = Keys::default();
        let acl = access_control(std::slice::from_ref(&keys));
        for k in [
            keys.valves_command(),
            keys.solver_fk(),
            keys.solver_ik(),
            keys.solver_info(),
        ] {
            assert!(may_query(&acl, "motion@paul", &k), "motion queries {k}");
        }
        for k in [
            keys.sim_control(),
            keys.recorder_campaign(),
            keys.solver_suggest(),
        ] {
            assert!(!may_query(&acl, "motion@paul", &k), "motion queries {k}");
        }
        for k in [keys.beacon_pose(), keys.sim_truth(), keys.valves_state()] {
            assert!(
                allowed(&acl, "motion@paul", Message::Put, Flow::Egress, &k),
                "{k}"
            );
            assert!(
                !allowed(&acl, "motion@paul", Message::Put, Flow::Ingress, &k),
                "{k}"
            );
        }
        let alive = keys.alive("motion", "lab-1");
        assert!(allowed(
            &acl,
            "motion@paul",
            Message::LivelinessToken,
            Flow::Ingress,
            &alive
        ));
        assert!(!allowed(
            &acl,
            "motion@paul",
            Message::LivelinessToken,
            Flow::Ingress,
            &keys.alive("valves", "lab-1")
        ));
    }

    #[test]
    fn anyone_may_put_the_motion_stop_and_the_e_stop_and_motion_hears_it() {
        let rigs = [Keys::new("a"), Keys::new("b")];
        let acl = access_control(&rigs);
        for keys in &rigs {
            for k in [keys.motion_stop(), keys.valves_estop()] {
                for s in &acl.subjects {
                    assert!(
                        allowed(&acl, &s.id, Message::Put, Flow::Ingress, &k),
                        "{} puts {k}",
                        s.id
                    );
                    assert!(
                        allowed(&acl, &s.id, Message::DeclareSubscriber, Flow::Egress, &k),
                        "{} hears of {k}'s subscriber",
                        s.id
                    );
                }
            }
            let motion = format!("motion@{}", keys.namespace());
            let stop = keys.motion_stop();
            assert!(allowed(
                &acl,
                &motion,
                Message::DeclareSubscriber,
                Flow::Ingress,
                &stop
            ));
            assert!(allowed(&acl, &motion, Message::Put, Flow::Egress, &stop));
        }
        // The stop is a put: nobody else may be sent it or query it.
        let stop = Keys::new("a").motion_stop();
        assert!(!allowed(
            &acl,
            "viewer@a",
            Message::Put,
            Flow::Egress,
            &stop
        ));
        assert!(!allowed(&acl, ANYONE, Message::Query, Flow::Ingress, &stop));
    }

    #[test]
    fn a_service_gets_ingress_and_egress_rules_for_what_it_answers() {
        let keys = Keys::default();
        let valves = super::super::rig_users(&keys)
            .into_iter()
            .find(|g| g.user == "valves@paul")
            .unwrap();
        let rules = user_rules(&valves);
        let asked = rules
            .iter()
            .find(|r| r.id == "valves@paul is asked")
            .unwrap();
        assert_eq!(asked.flows, Some(vec![Flow::Egress]));
        assert!(asked.key_exprs.contains(&"paul/valves/command".to_string()));
        let publishes = rules
            .iter()
            .find(|r| r.id == "valves@paul publishes")
            .unwrap();
        assert_eq!(publishes.key_exprs, ["paul/valves/state"]);
    }

    #[test]
    fn default_deny_and_every_policy_names_known_rules_and_subjects() {
        let acl = access_control(&[Keys::new("a"), Keys::new("b")]);
        assert_eq!(acl.default_permission, Permission::Deny);
        for p in &acl.policies {
            for r in &p.rules {
                assert!(acl.rules.iter().any(|x| &x.id == r), "rule {r}");
            }
            for s in &p.subjects {
                assert!(acl.subjects.iter().any(|x| &x.id == s), "subject {s}");
            }
        }
        let mut ids: Vec<_> = acl.rules.iter().map(|r| &r.id).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), acl.rules.len(), "rule ids are unique");
        assert!(keys_outside(&acl, &["a", "b"]).is_empty());
    }

    #[test]
    fn a_rule_outside_the_namespace_is_caught() {
        let mut acl = access_control(&[Keys::default()]);
        acl.rules[0].key_exprs.push("other/valves/command".into());
        acl.rules[1].key_exprs.push("paulx/beacon/pose".into());
        let outside = keys_outside(&acl, &["paul"]);
        assert_eq!(outside.len(), 2, "{outside:?}");
        assert_eq!(outside[0].1, "other/valves/command");
    }
}
