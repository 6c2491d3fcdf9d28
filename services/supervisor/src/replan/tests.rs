use super::*;

/// Case T1 of docs/replanning.md, evaluated at 10 Hz.
#[test]
fn case_t1_trace() {
    let mut rules = ReplanRules::new(ReplanConfig::default());
    let mut log: Vec<(f64, Decision)> = Vec::new();
    assert_eq!(rules.new_goal(0.0), Decision::Plan);
    assert_eq!(rules.planned(0.0, Some(12.0)), Decision::Continue);
    assert!((rules.deadline_s() - 78.0).abs() < 1e-9);
    // Blockages begin at these times and last until the next replan or recovery.
    let blockage_starts = [8.0, 9.8, 12.5, 15.0];
    let mut blocked_from: Option<f64> = None;
    let mut remaining = 12.0;
    let mut recovering_until: Option<f64> = None;
    for k in 1..=800 {
        let t = f64::from(k) * 0.1;
        if blockage_starts.iter().any(|&s| (t - s).abs() < 1e-6) {
            blocked_from = Some(t);
        }
        if let Some(end) = recovering_until {
            if t >= end - 1e-9 {
                recovering_until = None;
                assert_eq!(rules.recovered(t), Decision::Plan);
                // The plan after recovery: 10 m left. From here the robot barely moves.
                rules.planned(t, Some(10.0));
                remaining = 10.0;
                log.push((t, Decision::Plan));
            }
        }
        if t > 28.0 {
            remaining = 10.0 - 0.1 * ((t - 28.0) / 10.0).min(1.0) * 1.0;
        } else if t < 8.0 {
            remaining = 12.0 - 0.5 * t;
        }
        let obs = Observation {
            blocked: blocked_from.is_some(),
            remaining_m: remaining,
            cross_track_m: 0.0,
            goal_reached: false,
        };
        let d = rules.evaluate(t, obs);
        match d {
            Decision::Continue => {}
            Decision::Replan { .. } => {
                blocked_from = None;
                log.push((t, d));
                // The new plan arrives at once (14 m for the first).
                rules.planned(t, Some(14.0));
                if t > 28.0 {
                    remaining = 10.0;
                }
            }
            Decision::Recover => {
                blocked_from = None;
                log.push((t, d));
                recovering_until = Some(28.0);
            }
            Decision::Fail(_) | Decision::Succeeded => {
                log.push((t, d));
                break;
            }
            Decision::Plan => log.push((t, d)),
        }
    }
    let at = |t: f64| {
        log.iter()
            .find(|(tt, _)| (tt - t).abs() < 1e-6)
            .map(|(_, d)| *d)
    };
    assert_eq!(
        at(9.0),
        Some(Decision::Replan {
            trigger: Trigger::Blocked,
            n: 1
        }),
        "{log:?}"
    );
    assert_eq!(at(10.8), None, "too soon after the last replan");
    assert_eq!(
        at(11.0),
        Some(Decision::Replan {
            trigger: Trigger::Blocked,
            n: 2
        }),
        "{log:?}"
    );
    assert_eq!(
        at(13.5),
        Some(Decision::Replan {
            trigger: Trigger::Blocked,
            n: 3
        }),
        "{log:?}"
    );
    assert_eq!(at(16.0), Some(Decision::Recover), "{log:?}");
    assert_eq!(at(28.0), Some(Decision::Plan), "{log:?}");
    assert_eq!(
        at(38.0),
        Some(Decision::Replan {
            trigger: Trigger::NoProgress,
            n: 1
        }),
        "{log:?}"
    );
    assert_eq!(at(78.0), Some(Decision::Fail(Failure::Timeout)), "{log:?}");
    assert_eq!(
        log.last().map(|l| l.1),
        Some(Decision::Fail(Failure::Timeout))
    );
}

#[test]
fn no_path_fails_and_reaching_the_goal_succeeds() {
    let mut rules = ReplanRules::new(ReplanConfig::default());
    rules.new_goal(0.0);
    assert_eq!(rules.planned(0.0, None), Decision::Fail(Failure::NoPath));
    rules.new_goal(1.0);
    rules.planned(1.0, Some(3.0));
    let obs = Observation {
        goal_reached: true,
        ..Default::default()
    };
    assert_eq!(rules.evaluate(2.0, obs), Decision::Succeeded);
    assert_eq!(
        rules.evaluate(3.0, obs),
        Decision::Continue,
        "done stays done"
    );
}

#[test]
fn a_second_spent_budget_fails_as_stuck() {
    let config = ReplanConfig {
        budget: 1,
        min_interval_s: 0.0,
        debounce_s: 0.0,
        ..Default::default()
    };
    let mut rules = ReplanRules::new(config);
    rules.new_goal(0.0);
    rules.planned(0.0, Some(5.0));
    let blocked = Observation {
        blocked: true,
        remaining_m: 5.0,
        ..Default::default()
    };
    assert!(matches!(
        rules.evaluate(1.0, blocked),
        Decision::Replan { .. }
    ));
    rules.planned(1.0, Some(5.0));
    assert_eq!(rules.evaluate(2.0, blocked), Decision::Recover);
    rules.recovered(3.0);
    rules.planned(3.0, Some(5.0));
    assert!(matches!(
        rules.evaluate(4.0, blocked),
        Decision::Replan { .. }
    ));
    rules.planned(4.0, Some(5.0));
    assert_eq!(rules.evaluate(5.0, blocked), Decision::Fail(Failure::Stuck));
}

#[test]
fn a_lost_pose_pauses_the_rules_and_fails_the_goal_after_its_budget() {
    let mut rules = ReplanRules::new(ReplanConfig::default());
    rules.new_goal(0.0);
    // A 10 m path: timeout 2 · 10 / 0.5 + 30 = 70 s after the plan.
    rules.planned(0.0, Some(10.0));
    assert_eq!(rules.deadline_s(), 70.0);
    // Lost from 5 s, evaluated every 0.5 s: the robot holds, and no rule fires on it.
    let mut t = 5.0;
    while t < 34.9 {
        assert_eq!(rules.pose_untrusted(t, 5.0), Decision::Continue, "{t}");
        t += 0.5;
    }
    // The timeout moved on by the 29.5 s held.
    assert!(
        (rules.deadline_s() - 99.5).abs() < 1e-9,
        "{}",
        rules.deadline_s()
    );
    // 30 s lost: the goal fails as localization_lost.
    assert_eq!(
        rules.pose_untrusted(35.0, 5.0),
        Decision::Fail(Failure::LocalizationLost)
    );
}

#[test]
fn a_pose_trusted_again_restarts_the_no_progress_window() {
    let mut rules = ReplanRules::new(ReplanConfig::default());
    rules.new_goal(0.0);
    rules.planned(0.0, Some(10.0));
    for k in 0..20 {
        rules.pose_untrusted(1.0 + 0.5 * k as f64, 1.0);
    }
    // Trusted again at 11 s with no progress made: the 10 s window starts at the last
    // untrusted evaluation (10.5 s), so nothing fires before 20.5 s.
    let still = Observation {
        blocked: false,
        remaining_m: 10.0,
        cross_track_m: 0.0,
        goal_reached: false,
    };
    assert_eq!(rules.evaluate(11.0, still), Decision::Continue);
    assert_eq!(rules.evaluate(20.0, still), Decision::Continue);
    assert!(matches!(
        rules.evaluate(20.6, still),
        Decision::Replan { .. }
    ));
}
