//! The totals of a simulated run: the one [`Tally`] of its outcomes, and what only the
//! simulator measures (the actuator's work and peak force).

use super::SwitchOutcome;
use crate::tally::Tally;

/// Totals over a run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Summary {
    /// The counts by outcome, the refused legs, the switches' durations.
    pub tally: Tally,
    /// Actuator work, pJ.
    pub work_pj: f64,
    /// Largest actuator force, uN.
    pub peak_force_un: f64,
}

impl Summary {
    /// The totals of `outcomes`.
    pub fn of(outcomes: &[SwitchOutcome]) -> Summary {
        let mut s = Summary::default();
        for o in outcomes {
            s.tally
                .add(o.index, Some(o.from), o.to, &o.verdict, o.duration_us);
            s.work_pj += o.actuator_work_pj;
            s.peak_force_un = s.peak_force_un.max(o.peak_force_un);
        }
        s
    }

    /// Successes / switches (1 for no switch).
    pub fn success_rate(&self) -> f64 {
        self.tally.success_rate()
    }
}
