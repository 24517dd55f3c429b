//! `CombDrivePair` over mocked embedded-hal PWM channels: F = k V^2, V = Vmax * duty;
//! the duty written is sqrt(|F|/k)/Vmax rounded to the channel's steps, on the up channel
//! for a positive force and the down channel for a negative one, the other at 0 first.
use dttm_core::hardware::{CombDriveError, CombDrivePair, ForceActuator};
use embedded_hal_mock::eh1::pwm::{Mock, Transaction as T};

const K: f32 = 45.0 / (100.0 * 100.0); // 45 uN at 100 V
const VMAX: f32 = 100.0;

fn start(up: &[T], down: &[T]) -> (Mock, Mock) {
    let mut u = vec![T::max_duty_cycle(1000), T::set_duty_cycle(0)];
    u.extend_from_slice(up);
    let mut d = vec![T::max_duty_cycle(1000), T::set_duty_cycle(0)];
    d.extend_from_slice(down);
    (Mock::new(&u), Mock::new(&d))
}

#[test]
fn forces_become_duties_on_the_right_channel() {
    let (up, down) = start(
        &[
            T::set_duty_cycle(1000), // +45 uN: full
            T::set_duty_cycle(0),    // -11.25 uN: up off first
            T::set_duty_cycle(333),  // +5 uN: sqrt(5/k) = 33.3 V
            T::set_duty_cycle(0),    // 0: both off
        ],
        &[
            T::set_duty_cycle(0),   // +45: down off first
            T::set_duty_cycle(500), // -11.25 uN: half voltage
            T::set_duty_cycle(0),   // +5
            T::set_duty_cycle(0),   // 0
        ],
    );
    let mut pair = CombDrivePair::new(up, down, K, VMAX).unwrap();
    assert!((pair.max_force_un() - 45.0).abs() < 1e-4);
    let l = pair.limits();
    assert!((l.max_up_un - 45.0).abs() < 1e-4 && (l.max_down_un - 45.0).abs() < 1e-4);
    assert!((l.resolution_un - 45.0 * 1999.0 / 1.0e6).abs() < 1e-5);
    for f in [45.0, -11.25, 5.0, 0.0] {
        pair.set_force_un(f).unwrap();
    }
    let (mut up, mut down) = pair.release();
    up.done();
    down.done();
}

#[test]
fn beyond_reach_and_nan_are_refused_without_writing() {
    let (up, down) = start(&[], &[]);
    let mut pair = CombDrivePair::new(up, down, K, VMAX).unwrap();
    assert_eq!(pair.duties_for(46.0), Err(CombDriveError::BeyondReach));
    assert_eq!(pair.set_force_un(-46.0), Err(CombDriveError::BeyondReach));
    assert_eq!(pair.set_force_un(f32::NAN), Err(CombDriveError::NotFinite));
    assert_eq!(
        pair.set_force_un(f32::INFINITY),
        Err(CombDriveError::BeyondReach)
    );
    let (mut up, mut down) = pair.release();
    up.done();
    down.done();
}

#[test]
fn rounding_follows_the_square_root() {
    let (up, down) = start(&[], &[]);
    let pair = CombDrivePair::new(up, down, K, VMAX).unwrap();
    for i in 0..=1000u16 {
        let f = 45.0 * (f32::from(i) / 1000.0).powi(2);
        let (u, d) = pair.duties_for(f).unwrap();
        assert_eq!((u, d), (if i == 0 { 0 } else { i }, 0), "force {f}");
        let (u, d) = pair.duties_for(-f).unwrap();
        assert_eq!((u, d), (0, if i == 0 { 0 } else { i }));
    }
    let (mut up, mut down) = pair.release();
    up.done();
    down.done();
}

#[test]
fn bad_constructor_numbers_are_refused() {
    for (k, v) in [(0.0, 100.0), (K, f32::NAN), (-K, 100.0), (K, f32::INFINITY)] {
        let up = Mock::new(&[]);
        let down = Mock::new(&[]);
        assert!(matches!(
            CombDrivePair::new(up.clone(), down.clone(), k, v),
            Err(CombDriveError::BadConfig)
        ));
        let (mut up, mut down) = (up, down);
        up.done();
        down.done();
    }
    let mut up = Mock::new(&[T::max_duty_cycle(0)]);
    let mut down = Mock::new(&[T::max_duty_cycle(100)]);
    assert!(matches!(
        CombDrivePair::new(up.clone(), down.clone(), K, VMAX),
        Err(CombDriveError::BadConfig)
    ));
    up.done();
    down.done();
}
