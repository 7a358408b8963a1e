//! Whether the bench held the times a pose was measured at: a fault it
//! latched (and vented the arm for), or the gateway at other times than were
//! set, makes the measured pose the pose of something else.

use paul_common::msg::ValveState;

/// Why a pose measured under valve state `v` is not the pose of the times
/// `expect` (any times, with `None`), if it is not.
pub fn state_trouble(v: &ValveState, expect: Option<&[f64]>) -> Option<String> {
    if let Some(f) = &v.latched_fault {
        return Some(format!(
            "the bench latched a fault ({f}) and vented the arm"
        ));
    }
    let expect = expect?;
    let off = v.times_ms.len() == expect.len()
        && v.times_ms
            .iter()
            .zip(expect)
            .any(|(a, b)| (a - b).abs() > 1.0);
    off.then(|| {
        format!(
            "the gateway says the arm is at {:?} ms, not the times set (the bench vented?)",
            v.times_ms
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(latched: Option<&str>, times: Vec<f64>) -> ValveState {
        ValveState {
            stamp_ns: 0,
            connected: true,
            latched_fault: latched.map(String::from),
            channels: Vec::new(),
            times_ms: times,
            port: String::new(),
            problem: None,
            faults: Vec::new(),
            bench: None,
            link: Default::default(),
            hold: None,
        }
    }

    #[test]
    fn a_latched_or_vented_bench_spoils_the_point() {
        let set = [100.0, 0.0, 250.0];
        assert_eq!(state_trouble(&state(None, set.to_vec()), Some(&set)), None);
        assert_eq!(
            state_trouble(&state(None, vec![100.4, 0.0, 250.0]), Some(&set)),
            None
        );
        assert!(state_trouble(&state(None, vec![0.0; 3]), Some(&set)).is_some());
        let latched = state_trouble(&state(Some("heartbeat lost"), set.to_vec()), None);
        assert!(latched.is_some_and(|w| w.contains("heartbeat lost")));
        assert_eq!(state_trouble(&state(None, vec![0.0; 3]), None), None);
    }
}
