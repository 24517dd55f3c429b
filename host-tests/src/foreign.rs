//! Independent on purpose: this plant keeps its own integrator and curve, not
//! dttm-tables' `ode` and `curve` (a check must not share the code it checks).
//!
//! Plants the controller was not built for: a shuttle whose force curve comes from another
//! model or another design than the firmware's tables, or is the table's own curve warped
//! so that its stable points and points of no return lie elsewhere.
//!
//! Written apart from the simulator (dttm-firmware-sim) on purpose, as a new user would
//! write one: `m x'' + c x' + F(x) = f`, classical RK4 in fixed steps of 0.025 us, a
//! perfect sensor read once per control period, the force held over the period. The
//! curve is a cubic Hermite table of (F, dF/dx) on a 0.01 um grid, extended linearly
//! beyond its ends. Its equilibria (the truth a switch is judged by) are the curve's own
//! zeros, never the firmware table's. The switch itself is dttm-core's one drive loop
//! (`dttm_core::drive`) over this plant, judged and counted like the simulator's.

use dttm_core::controller::{Controller, Fault, Inputs, Outputs, Reading};
use dttm_core::drive;
use dttm_core::table::State;
use dttm_tables::design::{Design, ModelKind};
use dttm_tables::force_model::{CurvePoint, ForceModel, Model};
use std::convert::Infallible;

/// Force and stiffness on a uniform grid, interpolated by cubic Hermite polynomials.
#[derive(Debug, Clone)]
pub struct Curve {
    x0_um: f64,
    step_um: f64,
    force_un: Vec<f64>,
    stiffness_un_per_um: Vec<f64>,
}

impl Curve {
    /// The curve of `f(x) -> (F, dF/dx)` on `[lo, hi]` at spacing `step_um`.
    pub fn from_fn(lo: f64, hi: f64, step_um: f64, f: impl Fn(f64) -> (f64, f64)) -> Curve {
        let n = ((hi - lo) / step_um).round() as usize;
        let (mut fs, mut ks) = (Vec::with_capacity(n + 1), Vec::with_capacity(n + 1));
        for i in 0..=n {
            let (fi, ki) = f(lo + i as f64 * step_um);
            fs.push(fi);
            ks.push(ki);
        }
        Curve {
            x0_um: lo,
            step_um,
            force_un: fs,
            stiffness_un_per_um: ks,
        }
    }

    /// A design's whole-device curve in the given model, solved at every node of
    /// `[-range_um, range_um]` (0.01 um apart).
    pub fn from_model(design: &Design, kind: ModelKind, range_um: f64) -> Curve {
        let model = Model::of_kind(design, kind);
        let step = 0.01;
        let n = (2.0 * range_um / step).round() as usize;
        let xs: Vec<f64> = (0..=n).map(|i| -range_um + i as f64 * step).collect();
        let pts = model.solve(&xs).expect("the device's curve solves");
        Curve {
            x0_um: -range_um,
            step_um: step,
            force_un: pts.iter().map(|p| p.force_un()).collect(),
            stiffness_un_per_um: pts.iter().map(|p| p.stiffness_un_per_um()).collect(),
        }
    }

    /// This curve warped in x: the plant's equilibria `to` (D, u-, C, u+, U) take the
    /// places of this curve's `from`, linearly in between and beyond (the force at a
    /// mapped point is this curve's force there).
    pub fn warped(&self, from: [f64; 5], to: [f64; 5]) -> Curve {
        let map = |x: f64| -> (f64, f64) {
            // Segment i joins knot i and i + 1; outside, the outer segments continue.
            let i = (0..4).find(|&i| x <= to[i + 1]).unwrap_or(3);
            let slope = (from[i + 1] - from[i]) / (to[i + 1] - to[i]);
            (from[i] + (x - to[i]) * slope, slope)
        };
        let (lo, hi) = self.range_um();
        Curve::from_fn(lo * 0.9, hi * 0.9, self.step_um, |x| {
            let (u, du) = map(x);
            let (f, k) = self.eval(u);
            (f, k * du)
        })
    }

    /// The curve's range, um.
    pub fn range_um(&self) -> (f64, f64) {
        let n = self.force_un.len() - 1;
        (self.x0_um, self.x0_um + n as f64 * self.step_um)
    }

    /// Force and stiffness at `x`, linear beyond the ends.
    pub fn eval(&self, x: f64) -> (f64, f64) {
        let n = self.force_un.len() - 1;
        let u = (x - self.x0_um) / self.step_um;
        if u <= 0.0 || u >= n as f64 {
            let i = if u <= 0.0 { 0 } else { n };
            let xe = self.x0_um + i as f64 * self.step_um;
            let k = self.stiffness_un_per_um[i];
            return (self.force_un[i] + k * (x - xe), k);
        }
        let i = (u as usize).min(n - 1);
        let t = u - i as f64;
        let h = self.step_um;
        let (f0, f1) = (self.force_un[i], self.force_un[i + 1]);
        let (k0, k1) = (
            self.stiffness_un_per_um[i] * h,
            self.stiffness_un_per_um[i + 1] * h,
        );
        let c2 = 3.0 * (f1 - f0) - 2.0 * k0 - k1;
        let c3 = 2.0 * (f0 - f1) + k0 + k1;
        let f = f0 + t * (k0 + t * (c2 + t * c3));
        let k = (k0 + t * (2.0 * c2 + t * 3.0 * c3)) / h;
        (f, k)
    }

    /// Force at `x`, uN.
    pub fn force_un(&self, x: f64) -> f64 {
        self.eval(x).0
    }

    /// Every zero of the force on the grid, refined by bisection, with its stability.
    pub fn zeros(&self) -> Vec<(f64, bool)> {
        let mut out = Vec::new();
        for i in 0..self.force_un.len() - 1 {
            let (a, b) = (self.force_un[i], self.force_un[i + 1]);
            if a == 0.0 {
                let x = self.x0_um + i as f64 * self.step_um;
                out.push((x, self.eval(x).1 > 0.0));
            } else if b != 0.0 && a.signum() != b.signum() {
                let (mut lo, mut hi) = (
                    self.x0_um + i as f64 * self.step_um,
                    self.x0_um + (i + 1) as f64 * self.step_um,
                );
                for _ in 0..60 {
                    let m = 0.5 * (lo + hi);
                    if self.force_un(m).signum() == self.force_un(lo).signum() {
                        lo = m;
                    } else {
                        hi = m;
                    }
                }
                let x = 0.5 * (lo + hi);
                out.push((x, self.eval(x).1 > 0.0));
            }
        }
        out
    }

    /// The five equilibria D, u-, C, u+, U (panics if the curve is not tristable).
    pub fn equilibria(&self) -> [f64; 5] {
        let z = self.zeros();
        let c = z
            .iter()
            .position(|&(x, s)| s && x.abs() < 3.0)
            .expect("a stable center");
        assert!(c >= 2 && c + 2 < z.len(), "not tristable: {z:?}");
        [z[c - 2].0, z[c - 1].0, z[c].0, z[c + 1].0, z[c + 2].0]
    }
}

/// `m x'' + c x' + F(x) = f` on a [`Curve`].
#[derive(Debug, Clone)]
pub struct Plant {
    /// The device's force curve.
    pub curve: Curve,
    /// Moving mass, ng.
    pub mass_ng: f64,
    /// Damping, uN us/um.
    pub damping: f64,
    /// Position, um.
    pub x_um: f64,
    /// Velocity, um/us.
    pub v_um_per_us: f64,
    /// The device's own equilibria D, u-, C, u+, U.
    pub equilibria: [f64; 5],
}

impl Plant {
    /// A plant on `curve`, at rest at its center, with `mass_ng` and a quality factor
    /// `q` about the center.
    pub fn new(curve: Curve, mass_ng: f64, q: f64) -> Plant {
        let equilibria = curve.equilibria();
        let k = curve.eval(equilibria[2]).1;
        Plant {
            damping: (k * mass_ng).sqrt() / q,
            mass_ng,
            x_um: equilibria[2],
            v_um_per_us: 0.0,
            equilibria,
            curve,
        }
    }

    /// Integrates `dt_us` under the constant force `f_un` (RK4, 0.025 us steps).
    pub fn advance(&mut self, f_un: f64, dt_us: f64) {
        let n = (dt_us / 0.025).round().max(1.0) as usize;
        let h = dt_us / n as f64;
        let acc =
            |x: f64, v: f64| (f_un - self.curve.force_un(x) - self.damping * v) / self.mass_ng;
        let (mut x, mut v) = (self.x_um, self.v_um_per_us);
        for _ in 0..n {
            let (k1x, k1v) = (v, acc(x, v));
            let (k2x, k2v) = (v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v));
            let (k3x, k3v) = (v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v));
            let (k4x, k4v) = (v + h * k3v, acc(x + h * k3x, v + h * k3v));
            x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
            v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
        }
        self.x_um = x;
        self.v_um_per_us = v;
    }

    /// The basin the shuttle is in, by the plant's own unstable points.
    pub fn state(&self) -> State {
        let e = &self.equilibria;
        if self.x_um < e[1] {
            State::Down
        } else if self.x_um > e[3] {
            State::Up
        } else {
            State::Center
        }
    }

    /// The plant's stable position of `s`, um.
    pub fn stable_um(&self, s: State) -> f64 {
        match s {
            State::Down => self.equilibria[0],
            State::Center => self.equilibria[2],
            State::Up => self.equilibria[4],
        }
    }
}

/// How one switch ended, judged by the plant's truth: the drive loop's one outcome.
pub use dttm_core::drive::Outcome;

/// Counts over a run of switches: the one tally of the simulator and the host tests.
pub use dttm_firmware_sim::tally::Tally;

/// The plant as the drive loop sees it: a perfect reading each period, the force held
/// over the period.
struct Perfect<'a> {
    plant: &'a mut Plant,
    now_us: &'a mut u64,
    period_us: u64,
    force_un: f32,
    trace: bool,
}

impl drive::Plant for Perfect<'_> {
    type Error = Infallible;

    fn now_us(&mut self) -> u64 {
        *self.now_us
    }

    fn inputs(&mut self, now_us: u64) -> Result<Inputs, Fault> {
        Ok(Inputs {
            position: Some(Reading {
                x_um: self.plant.x_um as f32,
                at_us: now_us,
            }),
        })
    }

    fn apply(&mut self, force_un: f32) -> Result<(), Fault> {
        assert!(force_un.is_finite());
        self.force_un = force_un;
        Ok(())
    }

    fn advance(&mut self, _next_step_at_us: u64) -> Result<(), Infallible> {
        self.plant
            .advance(f64::from(self.force_un), self.period_us as f64);
        *self.now_us += self.period_us;
        Ok(())
    }

    fn observe(&mut self, ctrl: &mut Controller, now_us: u64, out: Option<&Outputs>) {
        if self.trace {
            eprintln!(
                "{:7} x {:8.3} v {:7.3} f {:7.2} {:?}",
                now_us,
                self.plant.x_um,
                self.plant.v_um_per_us,
                out.map_or(f32::NAN, |o| o.force_un),
                ctrl.state()
            );
            for e in ctrl.events().iter() {
                eprintln!("        {e:?}");
            }
            ctrl.events().clear();
        }
    }
}

/// Steps the controller every `period_us` with a perfect reading until the switch to
/// `target` ends (or 20 ms pass); the plant advances by the period under the commanded
/// force. Returns the outcome and the time taken.
pub fn switch(
    ctrl: &mut Controller,
    plant: &mut Plant,
    now_us: &mut u64,
    target: State,
    period_us: u64,
) -> (Outcome, u64) {
    switch_traced(ctrl, plant, now_us, target, period_us, false)
}

/// [`switch`], printing every step and event to stderr when `trace`.
pub fn switch_traced(
    ctrl: &mut Controller,
    plant: &mut Plant,
    now_us: &mut u64,
    target: State,
    period_us: u64,
    trace: bool,
) -> (Outcome, u64) {
    let start = *now_us;
    let mut p = Perfect {
        plant,
        now_us,
        period_us,
        force_un: 0.0,
        trace,
    };
    let ended = drive::switch(ctrl, &mut p, target, 20_000);
    let o = Outcome::judge(ended, target, Some(p.plant.state()), ctrl.config().mode);
    (o, *p.now_us - start)
}

/// `n` switches to random targets (never the current true state), each followed by 20 us
/// of rest, from `now_us` on; `seed` picks the targets.
pub fn random_switches(
    ctrl: &mut Controller,
    plant: &mut Plant,
    now_us: &mut u64,
    n: usize,
    seed: u64,
    period_us: u64,
) -> Tally {
    random_switches_traced(ctrl, plant, now_us, n, seed, period_us, None)
}

/// [`random_switches`], printing switch number `watch` step by step to stderr.
pub fn random_switches_traced(
    ctrl: &mut Controller,
    plant: &mut Plant,
    now_us: &mut u64,
    n: usize,
    seed: u64,
    period_us: u64,
    watch: Option<usize>,
) -> Tally {
    let mut rng = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let now = now_us;
    let mut t = Tally::default();
    for i in 0..n {
        let from = plant.state();
        let others: Vec<State> = State::ALL.iter().copied().filter(|&s| s != from).collect();
        let target = others[(next() % 2) as usize];
        let (o, took) = switch_traced(ctrl, plant, now, target, period_us, watch == Some(i));
        t.add(i, Some(from), target, &o, took);
        plant.advance(0.0, 20.0);
        *now += 20;
    }
    t
}
