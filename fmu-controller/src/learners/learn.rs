//! The one shape of every learning law: what it does at the cycle boundaries. The controller
//! (through [`crate::learner::Learner`]) calls only these; the safeguard then decides what is
//! applied ([`crate::safeguard`]).

use std::ops::Range;

use crate::cost::CostError;
use crate::gains::Gains;

/// Whether gains may be proposed: the test a learner keeps its own proposals inside (the
/// safeguard's Theorem 1 and sampled-data checks, [`crate::safeguard::sampled::SampledLimit`]).
pub type Applicable<'a> = &'a dyn Fn(&Gains) -> bool;

/// A learning law: from each finished cycle's cost to the next cycle's candidate gains.
pub trait Learn {
    /// The gains of the first cycle if the law proposes its own (the paper's law: nominal +
    /// δ̂(t0)); None: the nominal gains run first.
    fn first(&self, t0: f64) -> Option<Gains> {
        let _ = t0;
        None
    }

    /// The cycle that ended at FMU time `t` cost `q`: the candidate gains of the next cycle.
    /// A cost that is not a finite non-negative number is refused and changes nothing.
    fn next(&mut self, t: f64, q: f64, applicable: Applicable) -> Result<Gains, CostError>;

    /// The dither-free centre of the law's search.
    fn centre(&self) -> Gains;

    /// Anti-windup: the safeguard moved the centre to `g` in the components `which`. A law whose
    /// box and backtracking keep its centre applicable leaves it as it is (the
    /// default); the paper's law, whose integrators wind up, takes it.
    fn pull_centre(&mut self, g: &Gains, which: Range<usize>) {
        let _ = (g, which);
    }

    /// The next cycle runs with `g`, what the safeguard made of the candidate (the candidate
    /// itself when it was admitted). A law that fits a model to the (gains, cost) pairs it has
    /// seen must record these, not its candidate: the cost that comes back is theirs. The
    /// default ignores them (the paper's law and per-cycle ES demodulate their own dither).
    fn runs_with(&mut self, g: &Gains) {
        let _ = g;
    }

    /// A restored state: what the law records as running agrees with the gains in force `g`
    /// ([`Learn::runs_with`]; the default records nothing).
    fn check_runs_with(&self, g: &Gains) -> Result<(), String> {
        let _ = g;
        Ok(())
    }

    /// The level of the law's amplitude schedule (0 for laws without one).
    fn amplitude_level(&self) -> u8 {
        0
    }

    /// A restored state (`self`) against the state the settings make (`fresh`): the same
    /// parameters and box, its running state within them after `iterations` finished cycles.
    fn check_restored(&self, fresh: &Self, iterations: u32) -> Result<(), String>
    where
        Self: Sized;
}
