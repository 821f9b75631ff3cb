// rotor_phase_f64.wgsl — phase snippet of the f64 kernel (pasted at `//@PHASE` of rotor.wgsl).
// naga has no f64 sin/cos, so phases come from the host: at the start of every revolution
// (cos, sin) of 2π·frac(κ r) from `rev_phase` (computed in f64), and per half step the
// fixed rotations by π/N (shaft) and πκ/N (cage) from the lane parameters. At most 2N
// rotations accumulate before the next re-anchoring (error ~ 2N · 1e-16).

fn phase_first(lp: LaneParams, rev: u32) -> Phase {
    var p: Phase;
    p.cphi = real(1.0);
    p.sphi = real(0.0);
    p.ccage = rev_phase[2u * rev];
    p.scage = rev_phase[2u * rev + 1u];
    return p;
}

fn rotate_half(lp: LaneParams, p: Phase) -> Phase {
    var q: Phase;
    q.cphi = p.cphi * lp.shaft_half_cos - p.sphi * lp.shaft_half_sin;
    q.sphi = p.sphi * lp.shaft_half_cos + p.cphi * lp.shaft_half_sin;
    q.ccage = p.ccage * lp.cage_half_cos - p.scage * lp.cage_half_sin;
    q.scage = p.scage * lp.cage_half_cos + p.ccage * lp.cage_half_sin;
    return q;
}

// Phase at the end of a step: the start rotated by two half steps.
fn phase_end(lp: LaneParams, p: Phase, half: u32, rev: u32) -> Phase {
    return rotate_half(lp, rotate_half(lp, p));
}

// Phase at mid-step: the start rotated by one half step.
fn phase_mid(lp: LaneParams, p0: Phase, p2: Phase) -> Phase {
    return rotate_half(lp, p0);
}

// The power law needs pow, which f64 lacks; the host rejects law 2 for f64 batches.
fn power_law(d: real, k: real, n: real) -> real {
    return real(0.0);
}

fn power_stiffness(d: real, k: real, n: real) -> real {
    return real(0.0);
}

// What the tangent code writes per renormalised vector: r_jj itself (f64 has no log; the host
// takes ln in f64, so nothing is lost).
fn growth_value(norm: real) -> real {
    return norm;
}
