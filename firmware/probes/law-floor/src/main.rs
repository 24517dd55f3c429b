//! The control law's floor: one closed-loop sample of dttm-core's controller written as
//! flat as it can be, to count the fewest instructions the law itself needs per sample on
//! a Cortex-M4F (run.sh counts them on QEMU; docs/firmware.md, "The control law's own
//! floor").
//!
//! `sample` does what `Controller::isr_step` does in a settle sample, in the same order:
//! the reading's checks (range, future, age), the velocity and its look-ahead, the
//! dwell's spreads (still or reset), the settle's time-out, the release's reach and the
//! first swing's brake state, and the brake of `brake_force` (its velocity test, the
//! force lookup with dttm-core's own `ForceTable::force_un`, the turn's foresight, the
//! barrier's energy test in the center well, the gain, the pull cap while falling in,
//! the basin's cap) and the actuator's clamp. It leaves out what the controller adds
//! around the law: the phase enum and its dispatch, the notes, the outputs struct and the
//! next-step time, the return path's curve and the time-out's extension test. So its
//! counts are a floor for any implementation of the law, not a rival one.
//!
//! A frozen copy, as of 2026-12-17 (dttm-core da7cd52): nothing uses it, and it is not
//! kept in step with the controller.
#![no_std]
#![no_main]

use core::hint::black_box;
use cortex_m_rt::entry;
use dttm_core::devices::PAPER_2009;
use dttm_core::table::ForceTable;

/// Everything one sample reads and writes, as plain fields.
#[repr(C)]
struct Flat {
    lo_um: f32,
    hi_um: f32,
    stale_us: u32,
    period_us: u32,
    last_x_um: f32,
    last_at_us: u64,
    v_last: f32,
    has_velocity: bool,
    settle_since_us: u64,
    settle_us: u32,
    extended: bool,
    dwell_since_us: u64,
    all_min_um: f32,
    all_max_um: f32,
    late_min_um: f32,
    late_max_um: f32,
    has_late: bool,
    tol_um: f32,
    dwell_us: u32,
    half_dwell_us: u32,
    upwards: bool,
    reach_um: f32,
    braking: bool,
    aim_um: f32,
    unstable_low_um: f32,
    unstable_high_um: f32,
    v_min: f32,
    per_mass: f32,
    mass_ng: f32,
    gain: f32,
    down_cap_un: [f32; 3],
    up_cap_un: [f32; 3],
    min_un: f32,
    max_un: f32,
    fault: bool,
    judge: bool,
}

#[inline(always)]
fn min_num(a: f32, b: f32) -> f32 {
    if b < a {
        b
    } else {
        a
    }
}

#[inline(always)]
fn max_num(a: f32, b: f32) -> f32 {
    if b > a {
        b
    } else {
        a
    }
}

#[inline(always)]
fn abs(a: f32) -> f32 {
    f32::from_bits(a.to_bits() & 0x7fff_ffff)
}

/// One settle sample with the reading `x_um` taken at `at_us`, at `now_us`: the force.
#[inline(never)]
#[no_mangle]
fn sample(s: &mut Flat, table: &ForceTable, x_um: f32, at_us: u64, now_us: u64) -> f32 {
    let x = x_um;
    // The reading's checks.
    if !(x >= s.lo_um && x <= s.hi_um) || at_us > now_us || now_us - at_us > u64::from(s.stale_us) {
        s.fault = true;
        return 0.0;
    }
    // The velocity and its look-ahead.
    if at_us <= s.last_at_us {
        return 0.0;
    }
    let dt = at_us - s.last_at_us;
    let (dt_us, one_period) = match u32::try_from(dt) {
        Ok(d) => (d as f32, d == s.period_us),
        Err(_) => (1e9, false),
    };
    let last = (x - s.last_x_um) / dt_us;
    let ahead = if s.has_velocity && one_period {
        last + (last - s.v_last)
    } else {
        last
    };
    s.v_last = last;
    s.has_velocity = true;
    s.last_x_um = x;
    s.last_at_us = at_us;
    // The dwell.
    let all_min = min_num(s.all_min_um, x);
    let all_max = max_num(s.all_max_um, x);
    if all_max - all_min > s.tol_um {
        s.dwell_since_us = at_us;
        s.all_min_um = x;
        s.all_max_um = x;
        s.has_late = false;
    } else {
        s.all_min_um = all_min;
        s.all_max_um = all_max;
        let elapsed = at_us.saturating_sub(s.dwell_since_us);
        if elapsed >= u64::from(s.half_dwell_us) {
            if s.has_late {
                s.late_min_um = min_num(s.late_min_um, x);
                s.late_max_um = max_num(s.late_max_um, x);
            } else {
                s.late_min_um = x;
                s.late_max_um = x;
                s.has_late = true;
            }
        }
        if elapsed >= u64::from(s.dwell_us) {
            s.judge = true;
            return 0.0;
        }
    }
    if now_us.saturating_sub(s.settle_since_us) >= u64::from(s.settle_us) && !s.extended {
        s.extended = true;
        s.settle_since_us = now_us;
    }
    // The release's reach and the first swing's brake.
    let along = if s.upwards { 1.0 } else { -1.0 };
    if (x - s.reach_um) * along > 0.0 {
        s.reach_um = x;
    }
    if !s.braking {
        return 0.0;
    }
    if ahead * along < 0.0 {
        s.braking = false;
        return 0.0;
    }
    // The brake (falling in towards the aim).
    if !(last * ahead > 0.0 && abs(last) > s.v_min) {
        return 0.0;
    }
    let d = x - s.aim_um;
    let f = table.force_un(x).unwrap_or(0.0);
    let mut no_turn = f32::INFINITY;
    let v_now = last - 0.5 * f * s.per_mass;
    let v_end = v_now - f * s.per_mass;
    let inside = x > s.unstable_low_um && x < s.unstable_high_um;
    let may_cross = inside && {
        let barrier = if last < 0.0 {
            s.unstable_low_um
        } else {
            s.unstable_high_um
        };
        0.5 * s.mass_ng * v_now * v_now >= 0.5 * abs(f * (barrier - x))
    };
    if v_end * last <= 0.0 {
        if !may_cross {
            return 0.0;
        }
    } else if !may_cross {
        no_turn = abs(v_end) / s.per_mass;
    }
    let mut want = min_num(s.gain * abs(ahead), no_turn);
    if d * ahead < 0.0 {
        want = min_num(want, 0.5 * abs(f));
    }
    let here = if x < s.unstable_low_um {
        0
    } else if x > s.unstable_high_um {
        2
    } else {
        1
    };
    let brake = if ahead > 0.0 {
        -min_num(want, s.down_cap_un[here])
    } else {
        min_num(want, s.up_cap_un[here])
    };
    // The actuator's clamp.
    if brake > s.max_un {
        s.max_un
    } else if brake >= s.min_un {
        brake
    } else {
        s.min_un
    }
}

/// A settle sample's state on the paper's device (the controller's default
/// configuration at its 2 us period, the table's 20 ng), braking towards up.
fn paper() -> Flat {
    let e = &PAPER_2009.equilibria;
    Flat {
        lo_um: -40.0,
        hi_um: 40.0,
        stale_us: 20,
        period_us: 2,
        last_x_um: 0.0,
        last_at_us: 0,
        v_last: 0.0,
        has_velocity: true,
        settle_since_us: 0,
        settle_us: 400,
        extended: false,
        dwell_since_us: 0,
        all_min_um: 0.0,
        all_max_um: 0.0,
        late_min_um: 0.0,
        late_max_um: 0.0,
        has_late: false,
        tol_um: 0.5,
        dwell_us: 80,
        half_dwell_us: 40,
        upwards: true,
        reach_um: 0.0,
        braking: true,
        aim_um: e.up_um,
        unstable_low_um: e.unstable_low_um,
        unstable_high_um: e.unstable_high_um,
        v_min: 0.05,
        per_mass: 0.1,
        mass_ng: 20.0,
        gain: 2.0,
        down_cap_un: [28.0; 3],
        up_cap_un: [28.0; 3],
        min_un: -45.0,
        max_un: 45.0,
        fault: false,
        judge: false,
    }
}

/// Ends the emulation (semihosting SYS_EXIT): QEMU exits 0 when `ok`, else 1.
fn exit(ok: bool) -> ! {
    // ADP_Stopped_ApplicationExit, ADP_Stopped_RunTimeError.
    let reason: u32 = if ok { 0x20026 } else { 0x20023 };
    loop {
        // SAFETY: the semihosting call, as firmware/src/report.rs makes it.
        unsafe {
            core::arch::asm!("bkpt 0xab", in("r0") 0x18u32, in("r1") reason);
        }
    }
}

/// Three kinds of sample, eight times each (run.sh counts each call's instructions):
/// braking while falling in towards up (outer well), braking towards center inside the
/// center well (with the barrier's energy test), and a still settle sample that does not
/// brake (the dwell's whole path). Each sample must take the path it is counted for (the
/// first two brake, the third does not): the emulation fails otherwise.
#[entry]
fn main() -> ! {
    let table = &PAPER_2009.force;
    let mut ok = true;
    for k in 0..8u8 {
        let mut s = paper();
        s.last_x_um = 13.0 + f32::from(k) * 0.1;
        s.last_at_us = 100;
        s.v_last = 1.5;
        s.reach_um = s.last_x_um;
        s.all_min_um = s.last_x_um;
        s.all_max_um = s.last_x_um;
        let x = s.last_x_um + 3.0;
        let f = black_box(sample(black_box(&mut s), table, black_box(x), 102, 102));
        ok &= f < 0.0 && !s.fault && !s.judge;
    }
    for k in 0..8u8 {
        let mut s = paper();
        s.aim_um = PAPER_2009.equilibria.center_um;
        s.upwards = false;
        s.last_x_um = 6.0 - f32::from(k) * 0.1;
        s.last_at_us = 100;
        s.v_last = -1.5;
        s.reach_um = s.last_x_um;
        s.all_min_um = s.last_x_um;
        s.all_max_um = s.last_x_um;
        let x = s.last_x_um - 3.0;
        let f = black_box(sample(black_box(&mut s), table, black_box(x), 102, 102));
        ok &= f > 0.0 && !s.fault && !s.judge;
    }
    for k in 0..8u8 {
        let mut s = paper();
        s.braking = false;
        s.last_x_um = 20.9;
        s.last_at_us = 100;
        s.v_last = 0.0;
        s.all_min_um = 20.8;
        s.all_max_um = 21.0;
        s.dwell_since_us = 50;
        s.has_late = true;
        s.late_min_um = 20.85;
        s.late_max_um = 20.95;
        let x = 20.9 + f32::from(k) * 0.01;
        let f = black_box(sample(black_box(&mut s), table, black_box(x), 102, 102));
        ok &= f == 0.0 && !s.fault && !s.judge && s.has_late;
    }
    exit(ok)
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    exit(false)
}
