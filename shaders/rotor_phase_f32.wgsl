// rotor_phase_f32.wgsl — phase snippet of the f32 kernel (pasted at `//@PHASE` of rotor.wgsl).
// Phases are computed directly from reduced arguments (never absolute time):
//   φ  = 2π · half / (2N)                       (shaft, half = 2k + 2s)
//   θc = 2π · frac(frac(κ r) + half · κ/(2N))    (cage; frac(κ r) from the host, in f64)
// both reduced to [-π, π] before sin/cos.

const TAU: f32 = 6.283185307179586;

fn phase_at(lp: LaneParams, half: u32, rev: u32) -> Phase {
    var ts = f32(half) / f32(2u * lp.steps_per_rev);
    if (ts > 0.5) {
        ts = ts - 1.0;
    }
    var tc = fract(rev_phase[2u * rev] + f32(half) * lp.cage_half_rev);
    if (tc > 0.5) {
        tc = tc - 1.0;
    }
    var p: Phase;
    p.cphi = cos(TAU * ts);
    p.sphi = sin(TAU * ts);
    p.ccage = cos(TAU * tc);
    p.scage = sin(TAU * tc);
    return p;
}

// Phase at step 0, stage 1 of local revolution `rev`.
fn phase_first(lp: LaneParams, rev: u32) -> Phase {
    return phase_at(lp, 0u, rev);
}

// Steps between direct evaluations of the end-of-step phase; in between, the previous phase
// is rotated by one step (error ≤ ANCHOR_STEPS ulps before the next re-anchoring).
const ANCHOR_STEPS: u32 = 8u;

// Phase at the end of a step (half step `half` = 2k + 2): computed directly from the reduced
// arguments every ANCHOR_STEPS steps and at the end of a revolution, else the start phase `p`
// rotated by one step (2π/N shaft, 2πκ/N cage; double-angle of the half-step rotations).
fn phase_end(lp: LaneParams, p: Phase, half: u32, rev: u32) -> Phase {
    if ((half / 2u) % ANCHOR_STEPS == 0u || half == 2u * lp.steps_per_rev) {
        return phase_at(lp, half, rev);
    }
    let cs = lp.shaft_half_cos * lp.shaft_half_cos - lp.shaft_half_sin * lp.shaft_half_sin;
    let ss = real(2.0) * lp.shaft_half_sin * lp.shaft_half_cos;
    let cc = lp.cage_half_cos * lp.cage_half_cos - lp.cage_half_sin * lp.cage_half_sin;
    let sc = real(2.0) * lp.cage_half_sin * lp.cage_half_cos;
    var q: Phase;
    q.cphi = p.cphi * cs - p.sphi * ss;
    q.sphi = p.sphi * cs + p.cphi * ss;
    q.ccage = p.ccage * cc - p.scage * sc;
    q.scage = p.scage * cc + p.ccage * sc;
    return q;
}

// Phase at mid-step: the bisector of the start and end phases, (p0 + p2) / (2 cos(Δ/2)) with
// Δ/2 = π/N (shaft) and πκ/N (cage). Exact up to rounding, no accumulation, and half the
// sin/cos of computing it directly (measured in BENCHMARKS.md).
fn phase_mid(lp: LaneParams, p0: Phase, p2: Phase) -> Phase {
    let fs = real(0.5) / lp.shaft_half_cos;
    let fc = real(0.5) / lp.cage_half_cos;
    var q: Phase;
    q.cphi = (p0.cphi + p2.cphi) * fs;
    q.sphi = (p0.sphi + p2.sphi) * fs;
    q.ccage = (p0.ccage + p2.ccage) * fc;
    q.scage = (p0.scage + p2.scage) * fc;
    return q;
}

fn power_law(d: real, k: real, n: real) -> real {
    return k * pow(d, n);
}

fn power_stiffness(d: real, k: real, n: real) -> real {
    return k * n * pow(d, n - real(1.0));
}

// What the tangent code writes per renormalised vector: ln r_jj, on the device.
fn growth_value(norm: real) -> real {
    return log(norm);
}
