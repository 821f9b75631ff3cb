//! Initial-condition ensembles (`[initial]`): which settled points of one parameter set share
//! an attractor (`attractor_id`), how many attractors coexist there (`coexisting`), and the
//! rows of `basins.csv`.
//!
//! **The rule.** The points of one parameter set (law, speed, clearance, eccentricity, mass)
//! are its ensemble, consecutive in the plan. A point takes part when it did not fail and its
//! steady state was detected (`settled`, or any point under `settle = "fixed"`, which is
//! assumed steady); unsettled and failed points get no id and are not counted. Two such points
//! are on the same attractor when their motion class is the same and each of x and y half
//! peak-to-peak and mean position differ by at most `attractor_tol` (default 1e-2, ten times
//! the default `settle_tol`) times the larger half peak-to-peak of the two points (floor 1 nm).
//! Points are taken in ensemble order, each joining the first attractor whose first member it
//! matches, else founding one; the attractors are then numbered from 0 by increasing amplitude
//! (the larger of x and y half peak-to-peak of the first member; ties by ensemble order), so
//! `attractor_id = 0` is the smallest orbit. Periodic attractors are told apart to the settle
//! precision; a quasi-periodic or chaotic one is sampled over a finite record and may split
//! where its record is short.

use crate::engine::PointResult;
use crate::observe::Motion;
use crate::spec::{SettleMode, Spec};

/// Smallest amplitude scale of the comparison, m (as the settle rule's floor).
const FLOOR_M: f64 = 1e-9;

/// Points per ensemble: the initial states of the spec (1 without `[initial]`).
pub fn ensemble_size(spec: &Spec) -> usize {
    spec.starts().len().max(1)
}

/// What is compared of a settled point: motion, x and y half peak-to-peak and mean (m).
#[derive(Debug, Clone, Copy)]
struct Signature {
    motion: Motion,
    values: [f64; 4],
    amplitude: f64,
}

fn signature(r: &PointResult, fixed: bool) -> Option<Signature> {
    if r.failure.is_some() || !(r.settled() || fixed) {
        return None;
    }
    let s = r.steady.as_ref()?;
    if s.motion == Motion::Unsettled {
        return None;
    }
    let values = [s.x.half_peak_to_peak?, s.y.half_peak_to_peak?, s.x.mean?, s.y.mean?];
    Some(Signature { motion: s.motion, values, amplitude: values[0].max(values[1]) })
}

fn same(a: &Signature, b: &Signature, tol: f64) -> bool {
    let scale = a.amplitude.max(b.amplitude).max(FLOOR_M);
    a.motion == b.motion && a.values.iter().zip(&b.values).all(|(x, y)| (x - y).abs() <= tol * scale)
}

/// The attractor of each point of one ensemble (`None`: unsettled or failed) and how many
/// distinct attractors it holds, by the rule of this module.
pub fn attractors(ensemble: &[PointResult], tol: f64, fixed: bool) -> (Vec<Option<u32>>, u32) {
    let sigs: Vec<Option<Signature>> = ensemble.iter().map(|r| signature(r, fixed)).collect();
    // (first member, its signature) per attractor, in order of discovery.
    let mut found: Vec<(usize, Signature)> = Vec::new();
    let mut member: Vec<Option<usize>> = vec![None; ensemble.len()];
    for (i, s) in sigs.iter().enumerate() {
        let Some(s) = s else { continue };
        member[i] = Some(match found.iter().position(|(_, f)| same(f, s, tol)) {
            Some(k) => k,
            None => {
                found.push((i, *s));
                found.len() - 1
            }
        });
    }
    let mut order: Vec<usize> = (0..found.len()).collect();
    order.sort_by(|&a, &b| found[a].1.amplitude.total_cmp(&found[b].1.amplitude).then(found[a].0.cmp(&found[b].0)));
    let mut id = vec![0u32; found.len()];
    for (rank, &k) in order.iter().enumerate() {
        id[k] = rank as u32;
    }
    (member.iter().map(|m| m.map(|k| id[k])).collect(), found.len() as u32)
}

/// Sets `attractor` and `coexisting` of every result of a spec with `[initial]` (nothing
/// otherwise). `results` holds whole ensembles in plan order (a chunk is cut at ensemble
/// boundaries).
pub fn assign(results: &mut [PointResult], spec: &Spec) {
    let Some(initial) = &spec.initial else { return };
    let fixed = spec.integration.settle == SettleMode::Fixed;
    for ensemble in results.chunks_mut(ensemble_size(spec)) {
        let (ids, n) = attractors(ensemble, initial.attractor_tol, fixed);
        for (r, id) in ensemble.iter_mut().zip(ids) {
            r.attractor = id;
            r.coexisting = Some(n);
        }
    }
}
