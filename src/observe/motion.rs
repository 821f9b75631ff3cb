//! The motion classes a point is labelled with (P1…P8, torus, torus/P2…P8, chaotic,
//! unsettled, undetermined): their names as the tables write them, parsing and display.

use serde::{Serialize, Serializer};
use std::{fmt, str::FromStr};

/// Kind of steady motion.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Motion {
    /// Period `k` shaft revolutions, `1 ≤ k ≤ 8` (`P1` is synchronous motion): a finite
    /// section (`P1`…`P8`).
    Period(u8),
    /// Regular non-periodic motion on a torus: the section is a closed curve (`torus`).
    Torus,
    /// A torus around a period-`k` orbit, `2 ≤ k ≤ 8`: orders `j/k` in the spectrum or a
    /// section split into `k` closed curves (`torus/P2`…`torus/P8`).
    TorusAround(u8),
    /// Largest Lyapunov exponent positive beyond 3 standard errors (`chaotic`).
    Chaotic,
    /// The steady state was not detected and the point is not chaotic (`unsettled`).
    Unsettled,
    /// Too few points, non-finite data, or evidence that fits no class (`undetermined`).
    Undetermined,
}

impl Motion {
    /// Every class, in the order the tables' categories list them.
    pub fn all() -> Vec<Motion> {
        let mut v: Vec<Motion> = (1..=8).map(Motion::Period).collect();
        v.push(Motion::Torus);
        v.extend((2..=8).map(Motion::TorusAround));
        v.extend([Motion::Chaotic, Motion::Unsettled, Motion::Undetermined]);
        v
    }

    /// The period, in shaft revolutions, of the orbit the motion is (`Pk`) or surrounds
    /// (`torus/Pk`; 1 for `torus`); `None` for chaotic, unsettled and undetermined motion.
    pub fn subharmonic_order(self) -> Option<u8> {
        match self {
            Self::Period(k) | Self::TorusAround(k) => Some(k),
            Self::Torus => Some(1),
            Self::Chaotic | Self::Unsettled | Self::Undetermined => None,
        }
    }
}

impl fmt::Display for Motion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Period(k) => write!(f, "P{k}"),
            Self::Torus => f.write_str("torus"),
            Self::TorusAround(k) => write!(f, "torus/P{k}"),
            Self::Chaotic => f.write_str("chaotic"),
            Self::Unsettled => f.write_str("unsettled"),
            Self::Undetermined => f.write_str("undetermined"),
        }
    }
}

/// The string is not one of `P1`…`P8`, `torus`, `torus/P2`…`torus/P8`, `chaotic`,
/// `unsettled`, `undetermined`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParseMotionError(pub String);

impl fmt::Display for ParseMotionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown motion label {:?} (expected P1..P8, torus, torus/P2..torus/P8, chaotic, unsettled, undetermined)",
            self.0
        )
    }
}

impl std::error::Error for ParseMotionError {}

/// `"P<k>"` with one digit `k` in `lo..=8`.
fn parse_period(s: &str, lo: u8) -> Option<u8> {
    let d = s.strip_prefix('P').filter(|d| d.len() == 1)?;
    d.parse::<u8>().ok().filter(|k| (lo..=8).contains(k))
}

impl FromStr for Motion {
    type Err = ParseMotionError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let m = match s {
            "torus" => Some(Self::Torus),
            "chaotic" => Some(Self::Chaotic),
            "unsettled" => Some(Self::Unsettled),
            "undetermined" => Some(Self::Undetermined),
            _ => match s.strip_prefix("torus/") {
                Some(p) => parse_period(p, 2).map(Self::TorusAround),
                None => parse_period(s, 1).map(Self::Period),
            },
        };
        m.ok_or_else(|| ParseMotionError(s.to_owned()))
    }
}

impl Serialize for Motion {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}
