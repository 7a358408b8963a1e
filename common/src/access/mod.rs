//! Who may do what on a rig's zenoh network (DESIGN §12), as data: the users
//! of one rig namespace and, for each, the keys it may publish, subscribe to,
//! query and answer. [`acl`] turns this table into `zenohd`'s default-deny
//! access control, [`router`] into the router's whole config, so the router,
//! the tests and the documentation read one table.
//!
//! A user is named `<role>@<namespace>` (`operator@paul`, `valves@lab2`), so
//! the users of two rigs on one router never meet. Every service has its own
//! user and may publish and answer only what DESIGN §3 says it owns.

pub mod acl;
pub mod router;

use crate::Keys;

/// The roles of a rig that are people rather than services.
pub const OPERATOR: &str = "operator";
/// Reads poses, images, states and samples, and asks the solver; nothing else.
pub const VIEWER: &str = "viewer";

/// The services of a rig, each with its own user, by the name used in keys,
/// configs and binaries (`paul-<name>`), in the order `paulctl up` starts
/// them (and stops them in reverse): `motion` after the valves and the
/// solver it drives and asks.
pub const SERVICES: &[&str] = &[
    "sim",
    "valves",
    "camera",
    "triangulator",
    "recorder",
    "solver",
    "motion",
    "viz",
];

/// What one user may do. Key expressions are whole keys of one namespace.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Grants {
    /// `<role>@<namespace>`.
    pub user: String,
    /// What the user is, in a few words (the router config's comment).
    pub what: String,
    /// Keys it may put (publish).
    pub publish: Vec<String>,
    /// Keys it may subscribe to (and be sent puts on).
    pub subscribe: Vec<String>,
    /// Keys it may query (and be sent replies on).
    pub query: Vec<String>,
    /// Keys it may declare a queryable on (and be sent queries on).
    pub answer: Vec<String>,
    /// Its liveliness token, `<ns>/@alive/<service>/**`, for a service.
    pub alive_token: Option<String>,
    /// Whether it may follow who is alive (`paulctl status`, the viewer).
    pub watch_alive: bool,
}

/// The user name of `role` on the rig of `keys`.
pub fn user_name(role: &str, keys: &Keys) -> String {
    format!("{role}@{}", keys.namespace())
}

/// Every user of one rig, with what each may do. Anyone connected may also
/// put the e-stop and the motion stop ([`acl::access_control`] adds that for
/// every subject).
pub fn rig_users(keys: &Keys) -> Vec<Grants> {
    let all = format!("{}/**", keys.namespace());
    let service = |name: &str, what: &str| Grants {
        user: user_name(name, keys),
        what: what.to_string(),
        answer: vec![keys.service_info(name)],
        alive_token: Some(keys.alive(name, "**")),
        ..Grants::default()
    };
    let mut users = Vec::new();

    let mut sim = service(
        "sim",
        "the simulated rig: publishes its truth, answers its controls",
    );
    sim.publish = vec![keys.sim_truth()];
    sim.answer.push(keys.sim_control());
    users.push(sim);

    let mut camera = service(
        "camera",
        "a camera: publishes its blobs and images, answers its info; reads the truth it renders on a simulated rig",
    );
    camera.publish = vec![keys.camera_blobs("*"), keys.camera_image("*")];
    camera.subscribe = vec![keys.sim_truth()];
    camera.answer.push(keys.camera_info("*"));
    users.push(camera);

    let mut tri = service(
        "triangulator",
        "the triangulator: reads the cameras' blobs, publishes the beacon pose; reads their images to answer calibration estimates",
    );
    tri.subscribe = vec![keys.camera_blobs("*"), keys.camera_image("*")];
    tri.publish = vec![keys.beacon_pose()];
    tri.answer.extend([
        keys.triangulator_board(),
        keys.triangulator_intrinsics(),
        keys.triangulator_extrinsics(),
    ]);
    users.push(tri);

    let mut valves = service(
        "valves",
        "the valve gateway: answers valve commands, publishes the valve state, obeys the e-stop",
    );
    valves.answer.push(keys.valves_command());
    valves.publish = vec![keys.valves_state()];
    valves.subscribe = vec![keys.valves_estop()];
    users.push(valves);

    let mut recorder = service(
        "recorder",
        "the recorder: records any key of the rig; its campaigns drive the valves, set the simulated payload and ask the solver",
    );
    recorder.subscribe = vec![all.clone()];
    recorder.publish = vec![keys.dataset_sample(), keys.recorder_progress()];
    recorder
        .answer
        .extend([keys.recorder_control(), keys.recorder_campaign()]);
    recorder.query = vec![
        keys.valves_command(),
        keys.sim_control(),
        keys.solver_suggest(),
        keys.solver_info(),
    ];
    users.push(recorder);

    let mut solver = service(
        "solver",
        "the kinematics solver: reads dataset samples, answers kinematics queries",
    );
    solver.subscribe = vec![keys.dataset_sample()];
    solver
        .answer
        .extend([keys.solver_fk(), keys.solver_ik(), keys.solver_suggest()]);
    users.push(solver);

    let mut motion = service(
        "motion",
        "closed-loop moves: answers moves, paths and drives, publishes their progress, obeys the motion stop; reads poses, truth and valve states, drives the valves and asks the solver",
    );
    motion
        .answer
        .extend([keys.motion_move(), keys.motion_path(), keys.motion_drive()]);
    motion.publish = vec![keys.motion_progress()];
    motion.subscribe = vec![
        keys.motion_stop(),
        keys.beacon_pose(),
        keys.sim_truth(),
        keys.valves_state(),
    ];
    motion.query = vec![
        keys.valves_command(),
        keys.solver_fk(),
        keys.solver_ik(),
        keys.solver_info(),
    ];
    motion.watch_alive = true;
    users.push(motion);

    let mut viz = service(
        "viz",
        "the live view: reads truth, poses, blobs, images, states and progress, follows who is alive",
    );
    viz.subscribe = vec![
        keys.sim_truth(),
        keys.beacon_pose(),
        keys.camera_blobs("*"),
        keys.camera_image("*"),
        keys.valves_state(),
        keys.recorder_progress(),
    ];
    viz.watch_alive = true;
    users.push(viz);

    users.push(Grants {
        user: user_name(OPERATOR, keys),
        what: "a person at the rig (paulctl): actuates the valves, asks and reads everything, publishes nothing but the e-stop and the motion stop".into(),
        subscribe: vec![all.clone()],
        query: vec![all],
        watch_alive: true,
        ..Grants::default()
    });
    users.push(Grants {
        user: user_name(VIEWER, keys),
        what: "reads poses, images, states, samples and move progress, asks the solver and motion's info; actuates nothing".into(),
        subscribe: vec![
            keys.beacon_pose(),
            keys.camera_image("*"),
            keys.valves_state(),
            keys.dataset_sample(),
            keys.motion_progress(),
        ],
        query: vec![
            keys.solver_fk(),
            keys.solver_ik(),
            keys.solver_info(),
            keys.service_info("motion"),
        ],
        ..Grants::default()
    });
    users
}

/// Every key expression `grants` names, for checks that they stay inside
/// their namespace.
pub fn keys_named(grants: &Grants) -> impl Iterator<Item = &String> {
    grants
        .publish
        .iter()
        .chain(&grants.subscribe)
        .chain(&grants.query)
        .chain(&grants.answer)
        .chain(&grants.alive_token)
}

/// Whether the key expression `granted` (chunks, `*` one chunk, `**` any
/// number of them) covers the whole key `key`: what a grant lets through.
pub fn covers(granted: &str, key: &str) -> bool {
    fn m(g: &[&str], k: &[&str]) -> bool {
        match (g.split_first(), k.split_first()) {
            (None, None) => true,
            (Some((&"**", rest)), _) => m(rest, k) || (!k.is_empty() && m(g, &k[1..])),
            (Some((&"*", rest)), Some((_, krest))) => m(rest, krest),
            (Some((gc, rest)), Some((kc, krest))) => gc == kc && m(rest, krest),
            _ => false,
        }
    }
    let g: Vec<&str> = granted.split('/').collect();
    let k: Vec<&str> = key.split('/').collect();
    m(&g, &k)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn user(keys: &Keys, role: &str) -> Grants {
        let name = user_name(role, keys);
        rig_users(keys)
            .into_iter()
            .find(|g| g.user == name)
            .unwrap_or_else(|| panic!("no user {name}"))
    }

    fn may(list: &[String], key: &str) -> bool {
        list.iter().any(|g| covers(g, key))
    }

    #[test]
    fn key_expressions_cover_what_they_should() {
        assert!(covers("paul/**", "paul/motion/move"));
        assert!(covers("paul/**", "paul"));
        assert!(covers("paul/camera/*/blobs", "paul/camera/cam0/blobs"));
        assert!(covers("paul/@alive/motion/**", "paul/@alive/motion/lab-1"));
        assert!(!covers("paul/camera/*/blobs", "paul/camera/blobs"));
        assert!(!covers("paul/motion/move", "paul/motion/path"));
        assert!(!covers("paul/**", "lab2/motion/move"));
    }

    #[test]
    fn motion_answers_its_moves_and_drives_the_valves_through_the_solver() {
        let keys = Keys::default();
        let motion = user(&keys, "motion");
        for k in [
            keys.motion_move(),
            keys.motion_path(),
            keys.motion_drive(),
            keys.service_info("motion"),
        ] {
            assert!(may(&motion.answer, &k), "motion answers {k}");
        }
        assert_eq!(motion.answer.len(), 4, "{:?}", motion.answer);
        assert_eq!(motion.publish, [keys.motion_progress()]);
        for k in [
            keys.motion_stop(),
            keys.beacon_pose(),
            keys.sim_truth(),
            keys.valves_state(),
        ] {
            assert!(may(&motion.subscribe, &k), "motion subscribes to {k}");
        }
        assert_eq!(motion.subscribe.len(), 4, "{:?}", motion.subscribe);
        for k in [
            keys.valves_command(),
            keys.solver_fk(),
            keys.solver_ik(),
            keys.solver_info(),
        ] {
            assert!(may(&motion.query, &k), "motion queries {k}");
        }
        assert_eq!(motion.query.len(), 4, "{:?}", motion.query);
        assert!(!may(&motion.query, &keys.sim_control()));
        assert!(!may(&motion.query, &keys.recorder_campaign()));
        assert_eq!(motion.alive_token, Some(keys.alive("motion", "**")));
        assert!(motion.watch_alive);
    }

    #[test]
    fn the_operator_may_move_the_arm_and_the_viewer_may_only_watch_it() {
        let keys = Keys::default();
        let operator = user(&keys, OPERATOR);
        let viewer = user(&keys, VIEWER);
        for k in [
            keys.motion_move(),
            keys.motion_path(),
            keys.motion_drive(),
            keys.service_info("motion"),
        ] {
            assert!(may(&operator.query, &k), "the operator queries {k}");
        }
        assert!(may(&operator.subscribe, &keys.motion_progress()));
        for k in [keys.motion_move(), keys.motion_path(), keys.motion_drive()] {
            assert!(!may(&viewer.query, &k), "the viewer may not query {k}");
        }
        assert!(may(&viewer.query, &keys.service_info("motion")));
        assert!(may(&viewer.subscribe, &keys.motion_progress()));
        // Neither publishes the stops themselves: anyone may (acl).
        assert!(!may(&operator.publish, &keys.motion_stop()));
        assert!(!may(&viewer.publish, &keys.motion_stop()));
    }

    #[test]
    fn every_rig_user_is_named_for_its_namespace_and_stays_inside_it() {
        let keys = Keys::new("lab2");
        let users = rig_users(&keys);
        assert_eq!(users.len(), SERVICES.len() + 2);
        for g in &users {
            assert!(g.user.ends_with("@lab2"), "{}", g.user);
            for k in keys_named(g) {
                assert!(k.starts_with("lab2/"), "{} names {k}", g.user);
            }
        }
        let names: Vec<_> = users.iter().map(|g| g.user.as_str()).collect();
        for s in SERVICES {
            assert!(names.contains(&format!("{s}@lab2").as_str()), "{s}");
        }
    }

    #[test]
    fn only_the_operator_the_recorder_and_motion_may_ask_the_valves_to_move() {
        let keys = Keys::default();
        let command = keys.valves_command();
        let actuators: Vec<_> = rig_users(&keys)
            .into_iter()
            .filter(|g| g.query.iter().any(|q| q == &command || q == "paul/**"))
            .map(|g| g.user)
            .collect();
        assert_eq!(actuators, ["recorder@paul", "motion@paul", "operator@paul"]);
    }

    #[test]
    fn the_viewer_publishes_and_answers_nothing() {
        let keys = Keys::default();
        let viewer = rig_users(&keys)
            .into_iter()
            .find(|g| g.user == "viewer@paul")
            .unwrap();
        assert!(viewer.publish.is_empty() && viewer.answer.is_empty());
        assert!(!viewer.query.contains(&keys.valves_command()));
    }
}
