//! Unit tests of the rig policy: no zenoh, no serial.

use super::*;

fn policy() -> Policy {
    Policy::paper()
}

fn empty() -> Vec<ChannelView> {
    vec![ChannelView::default(); 9]
}

/// Views as they are after `plan` ran exactly.
fn after(plan: &Plan) -> Vec<ChannelView> {
    plan.nominal_after
        .iter()
        .zip(&plan.fill_after)
        .map(|(&n, &f)| ChannelView {
            fill_ms: f,
            nominal_ms: n,
        })
        .collect()
}

fn step(channel: u8, action: ChannelMode, ms: u16) -> Step {
    Step {
        channel,
        action,
        ms,
    }
}

fn field_of(e: &PolicyError) -> &str {
    match e {
        PolicyError::BadField { field, .. } | PolicyError::Refused { field, .. } => field,
    }
}

#[test]
fn inflate_from_empty_is_one_step_of_the_asked_time() {
    let plan = policy().inflate(&empty(), 4, 250.0).unwrap();
    assert_eq!(plan.inflations, vec![step(4, ChannelMode::Inflate, 250)]);
    assert!(plan.exhausts.is_empty());
    assert_eq!(plan.nominal_after[4], 250.0);
    assert_eq!(plan.fill_after[4], 250.0);
}

#[test]
fn exhaust_time_is_multiplied_by_the_deflation_factor() {
    let mut v = empty();
    v[2] = ChannelView {
        fill_ms: 200.0,
        nominal_ms: 200.0,
    };
    let plan = policy().exhaust(&v, 2, 100.0).unwrap();
    assert_eq!(plan.exhausts, vec![step(2, ChannelMode::Exhaust, 145)]);
    assert!((plan.fill_after[2] - 100.0).abs() < 1e-9);
    assert_eq!(plan.nominal_after[2], 100.0);
}

#[test]
fn a_third_bladder_in_one_segment_is_refused() {
    let p = policy();
    let v = after(&p.inflate(&empty(), 0, 100.0).unwrap());
    let v = after(&p.inflate(&v, 1, 100.0).unwrap());
    let err = p.inflate(&v, 2, 100.0).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::Refused);
    assert_eq!(field_of(&err), "channel");
    let text = err.to_string();
    assert!(
        text.contains("segment 0") && text.contains("0, 1"),
        "{text}"
    );
    // Another segment is fine, and so is more air in an inflated one.
    p.inflate(&v, 3, 100.0).unwrap();
    p.inflate(&v, 1, 100.0).unwrap();
}

#[test]
fn past_the_budget_is_refused_and_names_ms() {
    let p = policy();
    let v = after(&p.inflate(&empty(), 5, 900.0).unwrap());
    let err = p.inflate(&v, 5, 150.0).unwrap_err();
    assert_eq!(err.kind(), ErrorKind::Refused);
    assert_eq!(field_of(&err), "ms");
    assert!(err.to_string().contains("100 ms"), "{err}");
    p.inflate(&v, 5, 100.0).unwrap();
    let err = p.inflate(&empty(), 5, 1001.0).unwrap_err();
    assert_eq!(field_of(&err), "ms");
}

#[test]
fn bad_values_name_their_field() {
    let p = policy();
    for ms in [-1.0, f64::NAN, f64::INFINITY, 0.0, 0.2] {
        let err = p.inflate(&empty(), 0, ms).unwrap_err();
        assert_eq!(err.kind(), ErrorKind::BadRequest, "{ms}");
        assert_eq!(field_of(&err), "ms", "{ms}");
        let err = p.exhaust(&empty(), 0, ms).unwrap_err();
        assert_eq!(field_of(&err), "ms", "{ms}");
    }
    let err = p.inflate(&empty(), 0, 1e300).unwrap_err();
    assert_eq!(field_of(&err), "ms");
    let err = p.exhaust(&empty(), 0, 1e300).unwrap_err();
    assert_eq!(field_of(&err), "ms");
    let err = p.inflate(&empty(), 9, 10.0).unwrap_err();
    assert_eq!(
        (err.kind(), field_of(&err)),
        (ErrorKind::BadRequest, "channel")
    );
    assert!(err.to_string().contains("0 to 8"), "{err}");
    let err = p.set(&empty(), &[0.0; 8]).unwrap_err();
    assert_eq!(field_of(&err), "times_ms");
    let mut t = [0.0; 9];
    t[7] = -3.0;
    assert_eq!(field_of(&p.set(&empty(), &t).unwrap_err()), "times_ms[7]");
    t[7] = f64::NAN;
    assert_eq!(field_of(&p.set(&empty(), &t).unwrap_err()), "times_ms[7]");
    t[7] = 1500.0;
    let err = p.set(&empty(), &t).unwrap_err();
    assert_eq!(
        (err.kind(), field_of(&err)),
        (ErrorKind::Refused, "times_ms[7]")
    );
}

#[test]
fn set_from_zero_inflates_one_after_another_without_factors() {
    let t = [100.0, 0.0, 300.0, 0.0, 0.0, 0.0, 50.0, 60.0, 0.0];
    let plan = policy().set(&empty(), &t).unwrap();
    assert!(plan.exhausts.is_empty());
    assert_eq!(
        plan.inflations,
        vec![
            step(0, ChannelMode::Inflate, 100),
            step(2, ChannelMode::Inflate, 300),
            step(6, ChannelMode::Inflate, 50),
            step(7, ChannelMode::Inflate, 60),
        ]
    );
    assert_eq!(plan.nominal_after, t.to_vec());
}

#[test]
fn set_inflates_together_when_the_rig_file_allows_it() {
    let t = [100.0, 0.0, 300.0, 0.0, 0.0, 0.0, 50.0, 60.0, 0.0];
    let alone = policy().set(&empty(), &t).unwrap();
    assert!(!alone.inflate_together);
    let mut p = policy();
    p.safety.fill_together = true;
    let plan = p.set(&empty(), &t).unwrap();
    assert!(plan.inflate_together);
    // The same steps and the same (full-flow) estimates as one at a time.
    assert_eq!(plan.inflations, alone.inflations);
    assert_eq!(plan.nominal_after, alone.nominal_after);
    assert_eq!(plan.fill_after, alone.fill_after);
    assert_eq!(plan.fill_after, t.to_vec());
    // Still at most two per segment.
    let three = [100.0, 200.0, 300.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    assert!(matches!(
        p.set(&empty(), &three),
        Err(PolicyError::Refused { .. })
    ));
}

#[test]
fn set_refuses_three_bladders_in_a_segment() {
    let t = [0.0, 0.0, 0.0, 10.0, 10.0, 10.0, 0.0, 0.0, 0.0];
    let err = policy().set(&empty(), &t).unwrap_err();
    assert_eq!(
        (err.kind(), field_of(&err)),
        (ErrorKind::Refused, "times_ms")
    );
    assert!(err.to_string().contains("segment 1"), "{err}");
}

#[test]
fn set_between_non_zero_states_uses_the_transition_factor() {
    let p = policy();
    let v = after(
        &p.set(&empty(), &[200.0, 400.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            .unwrap(),
    );
    // 200 -> 300: inflate 100 x 1.2; 400 -> 300: exhaust 100 x 1.2 x 1.45.
    let plan = p
        .set(&v, &[300.0, 300.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        .unwrap();
    assert_eq!(plan.inflations, vec![step(0, ChannelMode::Inflate, 120)]);
    assert_eq!(plan.exhausts, vec![step(1, ChannelMode::Exhaust, 174)]);
    assert_eq!(plan.nominal_after[0], 300.0);
    assert!((plan.fill_after[0] - 320.0).abs() < 1e-9);
}

#[test]
fn set_to_zero_exhausts_all_the_air_first_then_inflates() {
    let p = policy();
    let v = after(
        &p.set(&empty(), &[200.0, 400.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            .unwrap(),
    );
    // Swap: channel 1 out, channel 2 in; the segment never holds three.
    let plan = p
        .set(&v, &[200.0, 0.0, 100.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        .unwrap();
    assert_eq!(plan.exhausts, vec![step(1, ChannelMode::Exhaust, 580)]);
    assert_eq!(plan.inflations, vec![step(2, ChannelMode::Inflate, 100)]);
    assert_eq!(plan.fill_after[1], 0.0);
    // The same target again moves nothing.
    assert!(p
        .set(&after(&plan), &plan.nominal_after)
        .unwrap()
        .is_empty());
}

#[test]
fn set_past_the_budget_through_transitions_is_refused() {
    let p = policy();
    let v = after(
        &p.set(&empty(), &[900.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
            .unwrap(),
    );
    // 900 -> 1000 takes 120 ms of air: 1020 ms-eq, past the budget.
    let err = p
        .set(&v, &[1000.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        .unwrap_err();
    assert_eq!(
        (err.kind(), field_of(&err)),
        (ErrorKind::Refused, "times_ms[0]")
    );
}

/// Property over many random sequences of `set`: the plan never puts a
/// bladder past the budget nor three in a segment, at any point of it.
#[test]
fn random_sets_keep_the_invariants() {
    random_sets(policy());
}

#[test]
fn random_sets_keep_the_invariants_with_bladders_filling_together() {
    let mut p = policy();
    p.safety.fill_together = true;
    random_sets(p);
}

/// Random sets from random states: after the exhausts and after each
/// inflation (in whatever order the bench runs them), no segment holds more
/// than two inflated bladders and no estimate passes the budget.
fn random_sets(p: Policy) {
    let mut v = empty();
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut rnd = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    for _ in 0..2000 {
        let mut t = [0.0; 9];
        for seg in 0..3 {
            for _ in 0..(rnd() % 3) {
                let c = seg * 3 + (rnd() % 3) as usize;
                t[c] = (rnd() % 1000) as f64;
            }
        }
        let plan = match p.set(&v, &t) {
            Ok(plan) => plan,
            Err(PolicyError::Refused { .. }) => continue,
            Err(e) => panic!("{e}"),
        };
        // After the exhausts and after each inflation: invariants hold.
        let mut fill: Vec<f64> = v.iter().map(|c| c.fill_ms).collect();
        for s in &plan.exhausts {
            let c = s.channel as usize;
            fill[c] = (fill[c] - f64::from(s.ms) / 1.45).max(0.0);
        }
        for s in &plan.inflations {
            fill[s.channel as usize] += f64::from(s.ms);
            for seg in 0..3 {
                let n = (0..3).filter(|b| fill[seg * 3 + b] >= 0.5).count();
                assert!(n <= 2, "segment {seg}: {fill:?}");
            }
            assert!(fill.iter().all(|&f| f <= 1000.0 + 1e-9), "{fill:?}");
        }
        v = after(&plan);
    }
}
