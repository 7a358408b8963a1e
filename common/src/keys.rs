//! Key expressions of DESIGN §3, built under the rig's namespace (`paul` by
//! default) so two rigs can share one zenoh network.

/// Builds every key of one rig's namespace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    ns: String,
}

impl Keys {
    pub fn new(namespace: impl Into<String>) -> Self {
        Self {
            ns: namespace.into(),
        }
    }

    pub fn namespace(&self) -> &str {
        &self.ns
    }

    fn key(&self, rest: &str) -> String {
        format!("{}/{}", self.ns, rest)
    }

    /// `<ns>/camera/<cam>/blobs`
    pub fn camera_blobs(&self, cam: &str) -> String {
        self.key(&format!("camera/{cam}/blobs"))
    }
    /// `<ns>/camera/<cam>/image`
    pub fn camera_image(&self, cam: &str) -> String {
        self.key(&format!("camera/{cam}/image"))
    }
    /// `<ns>/camera/<cam>/info`: one camera process's state and figures.
    pub fn camera_info(&self, cam: &str) -> String {
        self.key(&format!("camera/{cam}/info"))
    }
    /// `<ns>/beacon/pose`
    pub fn beacon_pose(&self) -> String {
        self.key("beacon/pose")
    }
    /// `<ns>/triangulator/board`: the calibration board's corners in a
    /// camera's next image.
    pub fn triangulator_board(&self) -> String {
        self.key("triangulator/board")
    }
    /// `<ns>/triangulator/intrinsics`: a lens calibration from board views.
    pub fn triangulator_intrinsics(&self) -> String {
        self.key("triangulator/intrinsics")
    }
    /// `<ns>/triangulator/extrinsics`: a camera's pose in the rig frame from
    /// views of the board on the calibration mark.
    pub fn triangulator_extrinsics(&self) -> String {
        self.key("triangulator/extrinsics")
    }
    /// `<ns>/valves/command`
    pub fn valves_command(&self) -> String {
        self.key("valves/command")
    }
    /// `<ns>/valves/state`
    pub fn valves_state(&self) -> String {
        self.key("valves/state")
    }
    /// `<ns>/valves/estop`
    pub fn valves_estop(&self) -> String {
        self.key("valves/estop")
    }
    /// `<ns>/dataset/sample`
    pub fn dataset_sample(&self) -> String {
        self.key("dataset/sample")
    }
    /// `<ns>/solver/fk`
    pub fn solver_fk(&self) -> String {
        self.key("solver/fk")
    }
    /// `<ns>/solver/ik`
    pub fn solver_ik(&self) -> String {
        self.key("solver/ik")
    }
    /// `<ns>/solver/info`
    pub fn solver_info(&self) -> String {
        self.key("solver/info")
    }
    /// `<ns>/solver/suggest`: the next time vectors worth measuring.
    pub fn solver_suggest(&self) -> String {
        self.key("solver/suggest")
    }
    /// `<ns>/sim/truth`
    pub fn sim_truth(&self) -> String {
        self.key("sim/truth")
    }
    /// `<ns>/sim/control`: the simulator's run-time controls (fault injection, payload).
    pub fn sim_control(&self) -> String {
        self.key("sim/control")
    }
    /// `<ns>/recorder/control`: start/stop/status of recordings.
    pub fn recorder_control(&self) -> String {
        self.key("recorder/control")
    }
    /// `<ns>/recorder/campaign`: start/stop/status/resume of campaigns.
    pub fn recorder_campaign(&self) -> String {
        self.key("recorder/campaign")
    }
    /// `<ns>/recorder/progress`: a running campaign's progress.
    pub fn recorder_progress(&self) -> String {
        self.key("recorder/progress")
    }
    /// `<ns>/motion/move`: one move to a target pose, open or closed loop.
    pub fn motion_move(&self) -> String {
        self.key("motion/move")
    }
    /// `<ns>/motion/path`: a list of targets, checked whole before anything moves.
    pub fn motion_path(&self) -> String {
        self.key("motion/path")
    }
    /// `<ns>/motion/drive`: set given times (or raw valve commands) and
    /// measure the settled pose: the experiments' step.
    pub fn motion_drive(&self) -> String {
        self.key("motion/drive")
    }
    /// `<ns>/motion/progress`: every step of the running move as it is measured.
    pub fn motion_progress(&self) -> String {
        self.key("motion/progress")
    }
    /// `<ns>/motion/stop`: any put ends the running move or path.
    pub fn motion_stop(&self) -> String {
        self.key("motion/stop")
    }
    /// `<ns>/<service>/info`: every service answers what it is here.
    pub fn service_info(&self, service: &str) -> String {
        self.key(&format!("{service}/info"))
    }
    /// `<ns>/@alive/<service>/<instance>`: a service's liveliness token.
    pub fn alive(&self, service: &str, instance: &str) -> String {
        self.key(&format!("@alive/{service}/{instance}"))
    }
    /// `<ns>/@alive/**`: every liveliness token of the rig.
    pub fn alive_all(&self) -> String {
        self.key("@alive/**")
    }

    /// Splits a liveliness key back into `(service, instance)`.
    pub fn parse_alive(&self, key: &str) -> Option<(String, String)> {
        let rest = key.strip_prefix(&self.ns)?.strip_prefix("/@alive/")?;
        let (service, instance) = rest.split_once('/')?;
        Some((service.to_string(), instance.to_string()))
    }
}

impl Default for Keys {
    fn default() -> Self {
        Self::new("paul")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_namespace_keys() {
        let k = Keys::default();
        assert_eq!(k.camera_blobs("cam0"), "paul/camera/cam0/blobs");
        assert_eq!(k.camera_image("cam1"), "paul/camera/cam1/image");
        assert_eq!(k.camera_info("cam1"), "paul/camera/cam1/info");
        assert_eq!(k.beacon_pose(), "paul/beacon/pose");
        assert_eq!(k.valves_command(), "paul/valves/command");
        assert_eq!(k.valves_state(), "paul/valves/state");
        assert_eq!(k.valves_estop(), "paul/valves/estop");
        assert_eq!(k.dataset_sample(), "paul/dataset/sample");
        assert_eq!(k.solver_fk(), "paul/solver/fk");
        assert_eq!(k.solver_ik(), "paul/solver/ik");
        assert_eq!(k.solver_info(), "paul/solver/info");
        assert_eq!(k.sim_truth(), "paul/sim/truth");
        assert_eq!(k.sim_control(), "paul/sim/control");
        assert_eq!(k.motion_move(), "paul/motion/move");
        assert_eq!(k.motion_path(), "paul/motion/path");
        assert_eq!(k.motion_drive(), "paul/motion/drive");
        assert_eq!(k.motion_progress(), "paul/motion/progress");
        assert_eq!(k.motion_stop(), "paul/motion/stop");
        assert_eq!(k.service_info("motion"), "paul/motion/info");
        assert_eq!(k.alive("valves", "lab"), "paul/@alive/valves/lab");
    }

    #[test]
    fn other_namespace_and_parse() {
        let k = Keys::new("rig2");
        assert_eq!(k.beacon_pose(), "rig2/beacon/pose");
        assert_eq!(k.alive_all(), "rig2/@alive/**");
        assert_eq!(
            k.parse_alive("rig2/@alive/sim/host-1"),
            Some(("sim".into(), "host-1".into()))
        );
        assert_eq!(k.parse_alive("paul/@alive/sim/host-1"), None);
    }
}
