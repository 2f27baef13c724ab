//! The per-sample controller: model selection wired to the online models,
//! the fallback chain on bad measurements, and commands always in limits.

use infeat::controller::{CandidateModel, Controller, StepMode};
use infeat::path::Path;
use infeat::{Pose, State, Twist};
use infeat_tests::fixtures::{candidate, config, plant, TRUE_V, TRUE_W};
use infeat_tests::Rng;
use proptest::prelude::*;

/// A straight line of 100 m along x (half the fixture's).
fn line() -> Path<f64, 256> {
    Path::new(&[[0.0, 0.0], [100.0, 0.0]]).expect("path")
}

/// Candidate 0 with the wrong dynamics (half the gain), candidate 1 with
/// the true ones: the same inputs with other gains, so that the two
/// candidates' features for one motion differ by a factor.
fn wrong_then_true() -> [CandidateModel<f64>; 2] {
    [
        candidate([1.0, -1.0], [1.5, -1.5], false),
        candidate(TRUE_V, TRUE_W, false),
    ]
}

/// At rest, 0.2 m to the side of the line.
fn offset_start() -> State<f64> {
    State {
        pose: Pose {
            x: 0.0,
            y: 0.2,
            theta: 0.0,
        },
        twist: Twist::default(),
    }
}

/// The selector, fed by the controller, must switch from the wrong
/// candidate to the true one at its first evaluations and stay there.
#[test]
fn selects_the_candidate_that_explains_the_measurements() {
    let mut ctrl =
        Controller::<f64, 2, 20, 30, 60, 90, 256>::new(config(), wrong_then_true(), line())
            .expect("controller");
    let m = plant();
    let mut rng = Rng::new(5);
    let mut s = offset_start();
    let mut switches = 0;
    let mut first_switch = None;
    for k in 0..120 {
        let r = ctrl.step(&s);
        if let Some(sw) = r.switched {
            switches += 1;
            assert_eq!((sw.from, sw.to), (0, 1));
            first_switch.get_or_insert(k);
        }
        s = m.step(&s, [r.command.v, r.command.omega]);
        s.twist.v += 0.003 * rng.normal();
        s.twist.omega += 0.003 * rng.normal();
    }
    assert_eq!(ctrl.active(), 1);
    assert_eq!(switches, 1, "chattered");
    assert!(
        first_switch.is_some_and(|k| k <= 41),
        "switched late: {first_switch:?}"
    );
}

/// A non-finite measurement makes the controller follow the shifted
/// previous plan; a long run of them ends in a controlled stop that ramps
/// the commands to zero.
#[test]
fn falls_back_to_the_plan_then_stops() {
    let mut ctrl = Controller::<f64, 1, 20, 30, 60, 90, 256>::new(
        config(),
        [candidate(TRUE_V, TRUE_W, true)],
        line(),
    )
    .expect("controller");
    let m = plant();
    let mut s = State {
        pose: Pose::default(),
        twist: Twist::default(),
    };
    for _ in 0..40 {
        let r = ctrl.step(&s);
        assert_eq!(r.mode, StepMode::Optimal);
        s = m.step(&s, [r.command.v, r.command.omega]);
    }
    let cruising = ctrl.step(&s).command;
    assert!(cruising.v > 0.5, "not under way: {cruising:?}");
    let bad = State {
        pose: Pose {
            x: f64::NAN,
            ..s.pose
        },
        twist: s.twist,
    };
    let r = ctrl.step(&bad);
    assert_eq!(r.mode, StepMode::Fallback(1));
    assert!(
        (r.command.v - cruising.v).abs() < 0.3,
        "fallback command jumped: {:?}",
        r.command
    );
    let mut last = r.command;
    let mut stopped_at = None;
    for k in 0..80 {
        let r = ctrl.step(&bad);
        match r.mode {
            StepMode::Fallback(n) => assert!(stopped_at.is_none() && usize::from(n) < 30),
            StepMode::Stopping => {
                stopped_at.get_or_insert(k);
                assert!(
                    r.command.v.abs() <= last.v.abs() + 1e-12,
                    "stop does not ramp down"
                );
            }
            other => panic!("unexpected mode {other:?}"),
        }
        last = r.command;
    }
    assert!(stopped_at.is_some(), "never stopped");
    assert_eq!((last.v, last.omega), (0.0, 0.0));
    // A good measurement brings the optimiser back.
    let r = ctrl.step(&s);
    assert_eq!(r.mode, StepMode::Optimal);
}

proptest! {
    #![proptest_config(infeat_tests::proptest_config(48))]

    /// Whatever is measured — far off the path, backwards, spinning, huge or
    /// non-finite — the command is inside the limits.
    #[test]
    fn commands_are_always_within_limits(
        states in prop::collection::vec((
            prop_oneof![Just(f64::NAN), Just(f64::INFINITY), -1e6f64..1e6, -5.0f64..5.0],
            -5.0f64..5.0, -10.0f64..10.0,
            prop_oneof![Just(f64::NAN), -3.0f64..3.0],
            -3.0f64..3.0,
        ), 1..6),
    ) {
        let cfg = config::<1>();
        let mut ctrl = Controller::<f64, 1, 20, 30, 60, 90, 256>::new(cfg, [candidate(TRUE_V, TRUE_W, true)], line()).expect("controller");
        for (x, y, theta, v, omega) in states {
            let r = ctrl.step(&State { pose: Pose { x, y, theta }, twist: Twist { v, omega } });
            prop_assert!(cfg.command_limits[0].contains(r.command.v), "v_cmd {}", r.command.v);
            prop_assert!(cfg.command_limits[1].contains(r.command.omega), "ω_cmd {}", r.command.omega);
        }
    }
}

// The MCU build's controller stays within its memory: 103 KiB today
// (104 736 B on a 64-bit host: one learned candidate's networks in its
// pool, the selection's reference models), a size budget in the spirit of `cargo size` checks, so growth is
// noticed (an STM32F4 build wants about 96 KiB, so that statics and stack
// fit its 128 KiB of main SRAM; docs/CAPACITIES.md says what stands in the
// way). Checked when this file compiles.
const _: () = assert!(infeat::controller::PAPER_CONTROLLER_F32_BYTES <= 103 * 1024);
const _: () = assert!(
    infeat::controller::PAPER_CONTROLLER_F64_BYTES
        <= 2 * infeat::controller::PAPER_CONTROLLER_F32_BYTES + 4096
);

type Mm2 = Controller<f64, 2, 20, 30, 60, 90, 256>;

/// Drives `ctrl` for `steps` samples from rest at `y = 0.3` on the true
/// plant, with adapting candidates, and returns every command.
fn commands_of(ctrl: &mut Mm2, steps: usize) -> Vec<[f64; 2]> {
    let m = plant();
    let mut s = State {
        pose: Pose {
            x: 0.0,
            y: 0.3,
            theta: 0.0,
        },
        twist: Twist::default(),
    };
    (0..steps)
        .map(|_| {
            let r = ctrl.step(&s);
            s = m.step(&s, [r.command.v, r.command.omega]);
            [r.command.v, r.command.omega]
        })
        .collect()
}

fn mm2_candidates() -> [CandidateModel<f64>; 2] {
    [
        candidate([1.0, -1.0], [1.5, -1.5], true),
        candidate(TRUE_V, TRUE_W, true),
    ]
}

/// The `static`-friendly construction: an unconfigured controller commands
/// zero and says why, refuses an invalid configuration without changing,
/// and once configured in place drives exactly as one built by `new` — also
/// when it is configured again after a run (nothing of the run survives:
/// plan, learning, selection, progress).
#[test]
fn a_controller_configured_in_place_drives_as_a_new_one() {
    let mut ctrl = Box::new(Mm2::unconfigured());
    assert!(!ctrl.is_configured());
    let r = ctrl.step(&State::default());
    assert_eq!([r.command.v, r.command.omega], [0.0, 0.0]);
    assert_eq!(
        r.smpc_error,
        Some(infeat::smpc::SmpcError::InvalidConfig("not configured"))
    );
    let r = ctrl.stop_step(None);
    assert_eq!([r.command.v, r.command.omega], [0.0, 0.0]);
    let mut bad = config::<2>();
    bad.stop_rate = [-1.0, 1.0];
    assert!(ctrl.configure(bad, mm2_candidates(), line()).is_err());
    assert!(!ctrl.is_configured());

    let mut fresh = Box::new(Mm2::new(config(), mm2_candidates(), line()).expect("controller"));
    let expected = commands_of(&mut fresh, 80);
    assert!(expected[79][0] > 0.5, "under way: {:?}", expected[79]);

    ctrl.configure(config(), mm2_candidates(), line())
        .expect("configures");
    assert!(ctrl.is_configured());
    assert_eq!(commands_of(&mut ctrl, 80), expected);
    // Again, after the run moved every piece of state.
    assert!(ctrl.active() == 1 && ctrl.progress() > 1.0);
    ctrl.configure(config(), mm2_candidates(), line())
        .expect("configures");
    assert_eq!(commands_of(&mut ctrl, 80), expected);
}

/// The true cost of the SMPC's first guess (`merit_initial`) at the step
/// where the controller of
/// `selects_the_candidate_that_explains_the_measurements` switches, with
/// `handover`.
fn merit_at_switch(handover: infeat::controller::SwitchHandover) -> f64 {
    let mut cfg = config::<2>();
    cfg.switch_handover = handover;
    let mut ctrl = Controller::<f64, 2, 20, 30, 60, 90, 256>::new(cfg, wrong_then_true(), line())
        .expect("controller");
    let m = plant();
    let mut s = offset_start();
    for _ in 0..120 {
        let r = ctrl.step(&s);
        if r.switched.is_some() {
            return r.smpc.expect("the switch step solves").merit_initial;
        }
        s = m.step(&s, [r.command.v, r.command.omega]);
    }
    panic!("no switch in 120 steps");
}

/// Carried across the switch, the old plan is a better first guess for the
/// new model than the paper's start from rest (holding the velocity with
/// zero acceleration and jerk): the robot is accelerating when it comes.
#[test]
fn a_carried_handover_starts_the_new_model_from_the_motion_under_way() {
    use infeat::controller::SwitchHandover;
    let carried = merit_at_switch(SwitchHandover::Carry);
    let at_rest = merit_at_switch(SwitchHandover::AssumeRest);
    assert!(
        carried < at_rest,
        "carried guess {carried} against the start from rest {at_rest}"
    );
}
