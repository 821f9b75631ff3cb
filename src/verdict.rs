//! One verdict per point, with the evidence it rests on (docs/model.md §8): `regular`,
//! `chaotic`, `uncertified` (with the reason) or `failed`, from how the settling ended, the
//! motion class and the largest Lyapunov exponent over the record and its extension.
//!
//! The rule, first match wins:
//! 1. the integration failed: **failed** (`nan`, `diverged`);
//! 2. `λ1 > 3σ`: **chaotic** (`lyapunov_positive`) where the settling stopped for chaos
//!    that survived time (or was fixed); **uncertified** where the section settled, which
//!    contradicts it (`settled_lyapunov_positive`), or where the settling never stayed
//!    chaotic (`chaos_not_sustained`: a long chaotic transient or intermittency);
//! 3. settled, with a motion class: **regular**, by the section residual (`section`) or by
//!    the drift bound from contraction at λ1 (`contraction`);
//! 4. `λ1 < −3σ` over the record (a contracting attractor): **regular**, either settled with
//!    no class the record's section names (`class_open`) or not settled (`contracting`: not
//!    yet within `settle_tol` at `max_transient_revs`, or fixed transients; the `settled`
//!    column stays false and the amplitudes may still change);
//! 5. otherwise **uncertified**: `lyapunov_unresolved` (`|λ1| ≤ 3σ`: marginal, intermittent
//!    or a third frequency), `fixed_transient` (fixed transients and no λ1: never judged) or
//!    `lyapunov_off` (no λ1, and the section did not settle or names no class).

use crate::engine::{PointResult, SettleEnd};
use crate::lyapunov::Estimate;
use crate::observe::Motion;
use std::fmt;

/// What the run concludes about a point's dynamics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Verdict {
    Regular,
    Chaotic,
    Uncertified,
    Failed,
}

impl Verdict {
    /// Every verdict, in the order summaries list them.
    pub const ALL: [Verdict; 4] = [Verdict::Regular, Verdict::Chaotic, Verdict::Uncertified, Verdict::Failed];

    /// The column spelling.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Regular => "regular",
            Verdict::Chaotic => "chaotic",
            Verdict::Uncertified => "uncertified",
            Verdict::Failed => "failed",
        }
    }
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Every reason code, with the verdict it goes with and what it says to a reader of the report.
pub const REASONS: &[(&str, Verdict, &str)] = &[
    ("section", Verdict::Regular, "settled: the section residual within settle_tol"),
    ("contraction", Verdict::Regular, "settled: the transient still to come, bounded from λ1 < 0, within settle_tol"),
    ("class_open", Verdict::Regular, "settled with λ1 < 0, but the record's section names no class"),
    (
        "contracting",
        Verdict::Regular,
        "λ1 < 0 resolved, the section not settled (at max_transient_revs, or fixed transients): amplitudes may still drift",
    ),
    ("lyapunov_positive", Verdict::Chaotic, "λ1 > 3σ, and with detected settling chaotic for 1024 revolutions"),
    (
        "chaos_not_sustained",
        Verdict::Uncertified,
        "λ1 > 3σ over the record, but the settling never stayed chaotic: a long transient or intermittency",
    ),
    ("settled_lyapunov_positive", Verdict::Uncertified, "the section settled but λ1 > 3σ: the evidence disagrees"),
    ("lyapunov_unresolved", Verdict::Uncertified, "|λ1| ≤ 3σ: marginal, intermittent or a third frequency"),
    ("lyapunov_off", Verdict::Uncertified, "no λ1 and no settled class (lyapunov = \"off\")"),
    ("fixed_transient", Verdict::Uncertified, "fixed transients and no λ1: the class is assumed, never certified"),
    ("nan", Verdict::Failed, "the integration produced a NaN"),
    ("diverged", Verdict::Failed, "the integration diverged"),
];

/// What reason `code` says, for the report (`None` for a code this version does not write).
pub fn describe(code: &str) -> Option<&'static str> {
    REASONS.iter().find(|(c, _, _)| *c == code).map(|(_, _, d)| *d)
}

/// Whether a point with this verdict and reason needs a second look: not certified, failed,
/// or regular with amplitudes that may still drift.
pub fn needs_attention(verdict: Verdict, reason: &str) -> bool {
    matches!(verdict, Verdict::Uncertified | Verdict::Failed) || reason == "contracting"
}

impl std::str::FromStr for Verdict {
    type Err = ();
    fn from_str(s: &str) -> Result<Self, ()> {
        Verdict::ALL.into_iter().find(|v| v.name() == s).ok_or(())
    }
}

/// The verdict of `r` and the reason code beside it (module docs).
pub fn of(r: &PointResult) -> (Verdict, &'static str) {
    let code = reason(r);
    let verdict = REASONS.iter().find(|(c, _, _)| *c == code).map(|(_, v, _)| *v);
    (verdict.expect("every reason code is in REASONS"), code)
}

/// The reason code of `r`: the first rule of the module docs that applies.
fn reason(r: &PointResult) -> &'static str {
    if let Some(f) = r.failure {
        return f.status();
    }
    let lyap = r.lyapunov.as_ref().filter(|l| l.largest().is_some_and(|(l, se)| l.is_finite() && se.is_finite()));
    let (positive, negative) = (lyap.is_some_and(Estimate::expanding), lyap.is_some_and(Estimate::contracting));
    // A class of regular motion (P-k, torus, torus/P-k) is one with an order.
    let classed = r.motion().and_then(Motion::subharmonic_order).is_some();
    match () {
        _ if positive && r.settled() => "settled_lyapunov_positive",
        // Chaos must have survived time: the settling stopped for it (or was fixed).
        _ if positive && matches!(r.settle_end, SettleEnd::Chaos | SettleEnd::Fixed) => "lyapunov_positive",
        _ if positive => "chaos_not_sustained",
        _ if r.settled() && classed && r.settle_end == SettleEnd::Contraction => "contraction",
        _ if r.settled() && classed => "section",
        _ if negative && r.settled() => "class_open",
        _ if negative => "contracting",
        _ if lyap.is_some() => "lyapunov_unresolved",
        _ if r.settle_end == SettleEnd::Fixed => "fixed_transient",
        _ => "lyapunov_off",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_verdict_has_reasons_and_every_code_is_unique() {
        for v in Verdict::ALL {
            assert!(REASONS.iter().any(|(_, w, _)| *w == v), "{v} has no reason");
            assert_eq!(v.name().parse::<Verdict>(), Ok(v));
        }
        for (i, (c, _, d)) in REASONS.iter().enumerate() {
            assert!(REASONS[i + 1..].iter().all(|(o, _, _)| o != c), "{c} twice");
            assert_eq!(describe(c), Some(*d));
        }
        assert_eq!(describe("unsettled"), None);
        assert!("Regular".parse::<Verdict>().is_err(), "column spelling only");
        // Failure codes are the status column's.
        for f in [crate::engine::FailureKind::NonFinite, crate::engine::FailureKind::Diverged] {
            assert!(REASONS.iter().any(|(c, v, _)| *c == f.status() && *v == Verdict::Failed));
        }
        assert!(needs_attention(Verdict::Regular, "contracting") && !needs_attention(Verdict::Regular, "section"));
        assert!(!needs_attention(Verdict::Chaotic, "lyapunov_positive"));
    }
}
