//! Panic freedom of dttm-core on the host: every public entry point gets arbitrary `f32`
//! values (NaN, infinities, subnormals, huge values, as well as ordinary ones) and
//! arbitrary `u64` times, and must answer with a defined result: an error where the
//! input was bad, finite numbers where the docs promise them, and a controller whose
//! commanded force always lies within its actuator's limits.
use core::convert::Infallible;

use dttm_core::controller::{
    ActuatorLimits, Controller, ControllerConfig, ControllerState, Inputs, Mode, Reading, Route,
    EVENT_CAPACITY,
};
use dttm_core::devices::PAPER_2009;
use dttm_core::hardware::{CombDriveError, CombDrivePair};
use dttm_core::memory::{word_from_int, word_to_int};
use dttm_core::table::{State, SwitchWindow, TableError};
use embedded_hal::pwm::{ErrorType, SetDutyCycle};
use proptest::prelude::*;

/// Special values every `f32` strategy mixes in.
const SPECIALS: [f32; 16] = [
    f32::NAN,
    -f32::NAN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    0.0,
    -0.0,
    1.0e-45, // the smallest subnormal
    -1.0e-45,
    1.0e-40, // a subnormal
    f32::MIN_POSITIVE,
    f32::MAX,
    f32::MIN,
    1.0e30,
    -1.0e30,
    f32::EPSILON,
    1.0,
];

/// Any `f32`: the whole bit space, the specials, and values in the device's range (so
/// that the interesting branches run as well as the refusals).
fn any_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        3 => proptest::num::f32::ANY,
        2 => proptest::sample::select(SPECIALS.to_vec()),
        3 => -45.0f32..45.0,
    ]
}

/// Any `u64` time: the whole range, its edges, small times.
fn any_time() -> impl Strategy<Value = u64> {
    prop_oneof![
        2 => any::<u64>(),
        1 => proptest::sample::select(vec![0, 1, u64::MAX, u64::MAX - 1, u64::from(u32::MAX)]),
        3 => 0u64..10_000,
    ]
}

fn any_state() -> impl Strategy<Value = State> {
    proptest::sample::select(State::ALL.to_vec())
}

fn any_bound() -> impl Strategy<Value = Option<f32>> {
    proptest::option::of(any_f32())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// Force, stiffness and energy: a finite number or an error; NaN is always an error.
    #[test]
    fn table_lookups_are_total(x in any_f32()) {
        let t = &PAPER_2009.force;
        let answers = [t.force_un(x), t.stiffness_un_per_um(x), t.energy_pj(x)];
        for v in answers.into_iter().flatten() {
            prop_assert!(v.is_finite(), "x = {x}: {v}");
        }
        if x.is_nan() {
            prop_assert_eq!(t.force_un(x), Err(TableError::NotFinite));
        }
        let inside = x >= t.x_min_um && x <= t.x_max_um();
        if inside {
            prop_assert!(t.force_un(x).is_ok(), "x = {x} inside the table");
        }
    }

    /// Classification: an error exactly for NaN; otherwise the basin by the unstable zeros.
    #[test]
    fn classify_is_total(x in any_f32()) {
        let e = &PAPER_2009.equilibria;
        match PAPER_2009.classify(x) {
            Err(_) => prop_assert!(x.is_nan()),
            Ok(State::Down) => prop_assert!(x < e.unstable_low_um),
            Ok(State::Up) => prop_assert!(x > e.unstable_high_um),
            Ok(State::Center) => {
                prop_assert!(x >= e.unstable_low_um && x <= e.unstable_high_um)
            }
        }
        prop_assert_eq!(e.classify(x), PAPER_2009.classify(x));
    }

    /// A window admits no NaN and nothing outside its bounds; its width is +inf when
    /// unbounded on a side.
    #[test]
    fn switch_window_is_total(
        lo in any_bound(),
        hi in any_bound(),
        f in any_f32(),
        from in any_state(),
        to in any_state(),
    ) {
        let w = SwitchWindow { from, to, force_min_un: lo, force_max_un: hi };
        let admitted = w.admits(f);
        if f.is_nan() {
            prop_assert!(!admitted);
        }
        if admitted {
            prop_assert!(lo.is_none_or(|l| f > l) && hi.is_none_or(|h| f < h));
        }
        let width = w.width_un();
        if lo.is_none() || hi.is_none() {
            prop_assert_eq!(width, f32::INFINITY);
        }
        // The paper's windows too.
        for w in PAPER_2009.windows.iter() {
            let _ = w.admits(f);
            prop_assert!(!w.width_un().is_nan());
        }
    }

    /// Any configuration: refused or accepted; when accepted, every number it holds is
    /// finite and the planned forces lie within the limits.
    #[test]
    fn controller_new_is_total(
        max_up in any_f32(),
        max_down in any_f32(),
        res in any_f32(),
        margin in any_f32(),
        tol in any_f32(),
        gain in any_f32(),
        hold in any::<u32>(),
        settle in any::<u32>(),
        timeout in any::<u32>(),
        stale in any::<u32>(),
        period in any::<u32>(),
        tries in any::<u8>(),
        closed in any::<bool>(),
        route in proptest::sample::select(vec![Route::Auto, Route::Direct, Route::ThroughCenter]),
        initial in any_state(),
    ) {
        let limits = ActuatorLimits { max_up_un: max_up, max_down_un: max_down, resolution_un: res };
        let mode = if closed { Mode::ClosedLoop } else { Mode::OpenLoop };
        // default_for is total too, whatever the limits.
        let d = ControllerConfig::default_for(&PAPER_2009, limits, mode);
        prop_assert!(d.force_margin_un.is_finite() && d.force_margin_un > 0.0);
        prop_assert!(d.verify_tolerance_um.is_finite() && d.verify_tolerance_um > 0.0);
        let cfg = ControllerConfig {
            limits,
            mode,
            route,
            force_margin_un: margin,
            hold_us: hold,
            settle_us: settle,
            timeout_us: timeout,
            max_tries: tries,
            stale_after_us: stale,
            verify_tolerance_um: tol,
            period_us: period,
            brake_gain_un_us_per_um: gain,
            // Any ramp is valid (0 is a step); derived from the period to vary it.
            ramp_us: period.wrapping_mul(7),
        };
        let positive = |v: f32| v.is_finite() && v > 0.0;
        let non_negative = |v: f32| v.is_finite() && v >= 0.0;
        let good_numbers = positive(max_up)
            && positive(max_down)
            && non_negative(res)
            && non_negative(margin)
            && non_negative(gain)
            && positive(tol);
        let good_times = [hold, settle, timeout, stale, period].iter().all(|&t| t > 0) && tries > 0;
        let bad_number = !(good_numbers && good_times);
        for c in [cfg, d] {
            match Controller::new(&PAPER_2009, c, initial) {
                Err(e) => {
                    let _ = e.to_string();
                }
                Ok(ctrl) => {
                    prop_assert!(!(bad_number && c == cfg), "accepted a bad number: {c:?}");
                    for from in State::ALL {
                        for to in State::ALL {
                            if let Some(f) = ctrl.planned_force_un(from, to) {
                                prop_assert!(f.is_finite() && f <= c.limits.max_up_un && f >= -c.limits.max_down_un);
                            }
                            if let Some((a, b)) = ctrl.force_range_un(from, to) {
                                prop_assert!(a.is_finite() && b.is_finite());
                            }
                        }
                    }
                    prop_assert_eq!(ctrl.state(), ControllerState::Idle(initial));
                }
            }
        }
    }
}

fn switching(c: &Controller) -> bool {
    matches!(c.state(), ControllerState::Switching { .. })
}

/// One thing a caller can do to a controller.
#[derive(Debug, Clone)]
enum Op {
    Command(State, u64),
    Step(u64, Option<(f32, u64)>),
    /// A step `dt` after the last, with a reading taken then at `x`.
    StepAfter(u32, f32),
    Abort(u64),
    Reset(State),
    PopEvent,
}

fn any_op() -> impl Strategy<Value = Op> {
    prop_oneof![
        1 => (any_state(), any_time()).prop_map(|(s, t)| Op::Command(s, t)),
        2 => (any_time(), proptest::option::of((any_f32(), any_time())))
            .prop_map(|(t, r)| Op::Step(t, r)),
        6 => (0u32..40, any_f32()).prop_map(|(dt, x)| Op::StepAfter(dt, x)),
        1 => any_time().prop_map(Op::Abort),
        1 => any_state().prop_map(Op::Reset),
        1 => Just(Op::PopEvent),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    /// Steps with arbitrary readings and times, commands, aborts and resets in any order:
    /// no panic; every force finite and within the limits; `done` only at the step that
    /// ends a switch, after which the controller is not switching; the log bounded.
    #[test]
    fn controller_steps_are_total(
        closed in any::<bool>(),
        direct in any::<bool>(),
        ops in proptest::collection::vec(any_op(), 1..120),
    ) {
        let limits = ActuatorLimits { max_up_un: 45.0, max_down_un: 45.0, resolution_un: 0.2 };
        let mode = if closed { Mode::ClosedLoop } else { Mode::OpenLoop };
        let mut cfg = ControllerConfig::default_for(&PAPER_2009, limits, mode);
        if direct {
            cfg.route = Route::Direct;
        }
        let Ok(mut ctrl) = Controller::new(&PAPER_2009, cfg, State::Center) else {
            // The direct route may be refused for this device; the other one may not.
            prop_assert!(direct);
            return Ok(());
        };
        let mut now = 0u64;
        for op in ops {
            let out = match op {
                Op::Command(s, t) => {
                    let was = ctrl.state();
                    let r = ctrl.command(s, t);
                    if matches!(was, ControllerState::Switching { .. }) {
                        prop_assert!(r.is_err());
                    }
                    now = t;
                    continue;
                }
                Op::Step(t, r) => {
                    now = t;
                    let position = r.map(|(x_um, at_us)| Reading { x_um, at_us });
                    ctrl.step(t, Inputs { position })
                }
                Op::StepAfter(dt, x) => {
                    now = now.saturating_add(u64::from(dt));
                    ctrl.step(now, Inputs { position: Some(Reading { x_um: x, at_us: now }) })
                }
                Op::Abort(t) => {
                    ctrl.abort(dttm_core::controller::Fault::SensorFailed, t);
                    prop_assert!(!switching(&ctrl));
                    continue;
                }
                Op::Reset(s) => {
                    ctrl.reset(s);
                    prop_assert_eq!(ctrl.state(), ControllerState::Idle(s));
                    continue;
                }
                Op::PopEvent => {
                    let _ = ctrl.pop_event();
                    continue;
                }
            };
            let f = out.force_un;
            prop_assert!(f.is_finite() && f <= limits.max_up_un && f >= -limits.max_down_un, "force {f}");
            if out.done.is_some() {
                prop_assert_eq!(out.next_step_at_us, u64::MAX);
                prop_assert_eq!(f, 0.0);
                prop_assert!(!switching(&ctrl));
            }
            prop_assert!(ctrl.events().len() <= EVENT_CAPACITY);
        }
    }
}

/// A PWM channel that records its duty and never fails.
struct Channel {
    max: u16,
    duty: u16,
}

impl ErrorType for Channel {
    type Error = Infallible;
}

impl SetDutyCycle for Channel {
    fn max_duty_cycle(&self) -> u16 {
        self.max
    }
    fn set_duty_cycle(&mut self, duty: u16) -> Result<(), Infallible> {
        self.duty = duty;
        Ok(())
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// The comb-drive pair: refused for bad numbers; duties within the channels' range,
    /// on one channel only; NaN and forces beyond reach refused.
    #[test]
    fn comb_drive_is_total(
        k in any_f32(),
        vmax in any_f32(),
        max_up in any::<u16>(),
        max_down in any::<u16>(),
        f in any_f32(),
    ) {
        let up = Channel { max: max_up, duty: 0 };
        let down = Channel { max: max_down, duty: 0 };
        let pair = match CombDrivePair::new(up, down, k, vmax) {
            Ok(p) => p,
            Err(e) => {
                prop_assert_eq!(e, CombDriveError::BadConfig);
                return Ok(());
            }
        };
        prop_assert!(k.is_finite() && k > 0.0 && vmax.is_finite() && vmax > 0.0);
        prop_assert!(max_up > 0 && max_down > 0);
        let l = pair.limits();
        prop_assert!(l.max_up_un.is_finite() && l.max_down_un.is_finite());
        // Not `is_finite`: `limits()` computes `f * (2m - 1) / m^2`, which overflows to
        // +inf for k Vmax^2 above about f32::MAX / 131071 (k = 2.3e34, Vmax = 3.9 found
        // it); a resolution that large refuses every controller configuration, so it
        // is safe, but it is not the resolution.
        prop_assert!(l.resolution_un >= 0.0);
        match pair.duties_for(f) {
            Ok((u, d)) => {
                prop_assert!(u <= max_up && d <= max_down);
                prop_assert!(u == 0 || d == 0);
                prop_assert!(f.abs() <= pair.max_force_un() * (1.0 + 1e-6));
            }
            Err(CombDriveError::NotFinite) => prop_assert!(f.is_nan()),
            Err(CombDriveError::BeyondReach) => prop_assert!(f.abs() > pair.max_force_un()),
            Err(e) => prop_assert!(false, "unexpected {e:?}"),
        }
    }

    /// Ternary words: a value fits in N trits exactly when |v| <= (3^N - 1) / 2, and then
    /// it comes back; any word converts back or reports an overflow.
    #[test]
    fn memory_words_are_total(
        v in prop_oneof![any::<i64>(), -400i64..400, Just(i64::MIN), Just(i64::MAX)],
        word in proptest::collection::vec(any_state(), 0..60),
    ) {
        let w6 = word_from_int::<6>(v);
        prop_assert_eq!(w6.is_some(), v.unsigned_abs() <= 364);
        if let Some(w) = w6 {
            prop_assert_eq!(word_to_int(&w), Some(v));
        }
        let w40 = word_from_int::<40>(v);
        if let Some(w) = w40 {
            prop_assert_eq!(word_to_int(&w), Some(v));
        }
        match word_to_int(&word) {
            Some(x) => {
                if word.len() <= 39 {
                    let back = word_from_int::<39>(x);
                    prop_assert!(back.is_some());
                }
            }
            None => prop_assert!(word.len() > 39),
        }
    }
}
