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

// Phase at half step `half`. Computed directly; the previous half step's phase `p` is not
// used. (Rotating `p` by π/N for the mid-step phase halves the sin/cos calls, ~1.4x faster on
// llvmpipe, but measured 1.5-2.5x larger f32 errors against f64, so it is not done.)
fn phase_next(lp: LaneParams, p: Phase, half: u32, rev: u32) -> Phase {
    return phase_at(lp, half, rev);
}

fn power_law(d: real, k: real, n: real) -> real {
    return k * pow(d, n);
}
