//! A spec expanded into what is integrated: the physical system of a point, the ensemble's
//! starts, the lanes of points in sweep order and their count.

use super::types::{Mode, Point, Spec, Start};
use crate::model::{Rotor, System};

impl Spec {
    /// The physical system of `point`.
    pub fn system(&self, p: &Point) -> System {
        System {
            bearing: self.bearing,
            law: self.laws[p.law_index].law,
            rotor: Rotor {
                mass_kg: p.mass_kg,
                damping_n_s_per_m: self.damping_n_s_per_m,
                eccentricity_m: p.eccentricity_um * 1e-6,
                gravity_m_s2: self.gravity_m_s2,
            },
            radial_clearance_m: p.clearance_um * 1e-6,
        }
    }

    /// The starts of the ensemble: `[initial]`'s, or the static equilibrium alone.
    pub fn starts(&self) -> &[Start] {
        match &self.initial {
            Some(i) => &i.starts,
            None => &[Start::Equilibrium],
        }
    }

    /// Continuation lanes: every (law, clearance, eccentricity, mass), speeds in sweep order;
    /// in independent mode each point (and initial state) is its own lane of one speed. Order:
    /// law, mass, eccentricity, clearance, speed, initial state (the ensemble fastest).
    pub fn lanes(&self) -> Vec<Vec<Point>> {
        let mut lanes = Vec::new();
        for law_index in 0..self.laws.len() {
            for &mass_kg in &self.mass_kg {
                for &eccentricity_um in &self.eccentricity_um {
                    for &clearance_um in &self.clearance_um {
                        let lane = self.speed_rad_s.iter().map(|&speed_rad_s| Point {
                            law_index,
                            speed_rad_s,
                            clearance_um,
                            eccentricity_um,
                            mass_kg,
                            start: Start::Equilibrium,
                        });
                        match self.mode {
                            Mode::Continuation | Mode::HarmonicBalance => lanes.push(lane.collect()),
                            Mode::Independent => {
                                for p in lane {
                                    lanes.extend(self.starts().iter().map(|&start| vec![Point { start, ..p }]))
                                }
                            }
                        }
                    }
                }
            }
        }
        lanes
    }

    /// Number of points (all laws and initial states, one direction); saturates at
    /// `usize::MAX` (a parsed spec holds at most [`MAX_POINTS`]).
    pub fn n_points(&self) -> usize {
        [
            self.speed_rad_s.len(),
            self.clearance_um.len(),
            self.eccentricity_um.len(),
            self.mass_kg.len(),
            self.starts().len(),
        ]
        .iter()
        .fold(self.laws.len(), |n, &k| n.saturating_mul(k))
    }
}
