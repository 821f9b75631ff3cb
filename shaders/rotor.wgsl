// rotor.wgsl — RK4 integration of a rigid rotor on ball bearings, one invocation per lane
// (instance). Owned by src/gpu/ (assembled by src/gpu/shader.rs). The host substitutes:
//   * the `alias real = ...;` line                  (precision: f32 or f64)
//   * the `const WG_SIZE` line                      (workgroup size)
//   * the STRUCTS marker with the structs generated from src/gpu/layout.rs
//   * the PHASE marker   with shaders/rotor_phase_f32.wgsl or shaders/rotor_phase_f64.wgsl
//   * the BALLS marker   with the ball loop, unrolled for the batch's largest ball count
// Units: lengths in the batch's length unit L, forces in N/L, times in s (see layout.rs).
// The ball loop is unrolled and the step loop is the only loop, so an invocation runs
// exactly n_revs * N loop iterations per dispatch (llvmpipe stops loops after 65535).

alias real = f32;

const WG_SIZE: u32 = 64u;

//@STRUCTS

struct Phase {
    cphi: real,   // cos of the shaft phase φ
    sphi: real,   // sin φ
    ccage: real,  // cos of the cage angle θc
    scage: real,  // sin θc
}

struct Acc {
    ax: real,
    ay: real,
    dmax: real,   // largest δ > 0 among the balls (0 when none is in contact)
}

@group(0) @binding(0) var<uniform> ctrl: Ctrl;
@group(0) @binding(1) var<storage, read> params: array<LaneParams>;
@group(0) @binding(2) var<storage, read_write> states: array<LaneState>;
@group(0) @binding(3) var<storage, read_write> accums: array<LaneAccum>;
// Two reals per revolution of the dispatch: f64 kernel (cos, sin) of 2π·frac(κ r);
// f32 kernel (frac(κ r), 0).
@group(0) @binding(4) var<storage, read> rev_phase: array<real>;
// Poincaré samples: 4 reals (x, y, vx, vy) per (lane, record slot).
@group(0) @binding(5) var<storage, read_write> poincare: array<real>;
// Decimated record: 2 reals (x, y) per (lane, record slot, sample).
@group(0) @binding(6) var<storage, read_write> decimated: array<real>;

//@PHASE

fn contact_force(law: u32, d: real, c0: real, c1: real, c2: real) -> real {
    if (law == 0u) {
        return c0 * d * sqrt(d);
    }
    if (law == 1u) {
        return ((c0 * d + c1) * d + c2) * d;
    }
    return power_law(d, c0, c1);
}

fn rhs(lp: LaneParams, x: real, y: real, vx: real, vy: real, ph: Phase) -> Acc {
    var c = ph.ccage;
    var s = ph.scage;
    let cr = lp.cos_ball;
    let sr = lp.sin_ball;
    let d0 = lp.half_clearance;
    let nb = lp.n_balls;
    let law = lp.law;
    var fx = real(0.0);
    var fy = real(0.0);
    var dmax = real(0.0);
//@BALLS
    let ew2 = lp.eccentricity * lp.speed_rad_s * lp.speed_rad_s;
    var a: Acc;
    a.ax = ew2 * ph.cphi - (lp.damping_n_s_per_m * vx + fx) / lp.mass_kg;
    a.ay = lp.gravity + ew2 * ph.sphi - (lp.damping_n_s_per_m * vy + fy) / lp.mass_kg;
    a.dmax = dmax;
    return a;
}

fn kahan(sum: ptr<function, real>, comp: ptr<function, real>, v: real) {
    let yk = v - *comp;
    let t = *sum + yk;
    *comp = (t - *sum) - yk;
    *sum = t;
}

@compute @workgroup_size(WG_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let lane = gid.x;
    if (lane >= ctrl.lane_count) {
        return;
    }
    let lp = params[lane];
    var st = states[lane];
    let a0 = accums[lane];
    var min_x = a0.min_x;
    var max_x = a0.max_x;
    var sum_x = a0.sum_x;
    var comp_x = a0.comp_x;
    var min_y = a0.min_y;
    var max_y = a0.max_y;
    var sum_y = a0.sum_y;
    var comp_y = a0.comp_y;
    var max_def = a0.max_deformation;
    var samples = a0.samples;

    let n = lp.steps_per_rev;
    let total = ctrl.n_revs * n;
    let h = lp.step_s;
    let hh = h * real(0.5);
    let h6 = h / real(6.0);
    let nsamp = ctrl.samples_per_rev;
    let stride = max(lp.record_stride, 1u);

    var k: u32 = 0u;
    var rev: u32 = 0u;
    var done: u32 = 0u;
    var ph0 = phase_first(lp, 0u);
    loop {
        if (done >= total) {
            break;
        }
        let recording = rev >= ctrl.record_from;
        if (recording) {
            let slot = lane * ctrl.rec_cap + ctrl.rec_slot0 + (rev - ctrl.record_from);
            if (k == 0u) {
                let pi = slot * 4u;
                poincare[pi] = st.x;
                poincare[pi + 1u] = st.y;
                poincare[pi + 2u] = st.vx;
                poincare[pi + 3u] = st.vy;
            }
            if (nsamp > 0u && (k % stride) == 0u) {
                let di = (slot * nsamp + k / stride) * 2u;
                decimated[di] = st.x;
                decimated[di + 1u] = st.y;
            }
            if (st.health == 0u) {
                min_x = min(min_x, st.x);
                max_x = max(max_x, st.x);
                kahan(&sum_x, &comp_x, st.x);
                min_y = min(min_y, st.y);
                max_y = max(max_y, st.y);
                kahan(&sum_y, &comp_y, st.y);
                samples += 1u;
            }
        }
        var ph_next = ph0;
        if (st.health == 0u) {
            let ph2 = phase_end(lp, ph0, 2u * k + 2u, rev);
            let ph1 = phase_mid(lp, ph0, ph2);
            let x = st.x;
            let y = st.y;
            let vx = st.vx;
            let vy = st.vy;
            let a1 = rhs(lp, x, y, vx, vy, ph0);
            if (recording) {
                max_def = max(max_def, a1.dmax);
            }
            let vx2 = vx + hh * a1.ax;
            let vy2 = vy + hh * a1.ay;
            let a2 = rhs(lp, x + hh * vx, y + hh * vy, vx2, vy2, ph1);
            let vx3 = vx + hh * a2.ax;
            let vy3 = vy + hh * a2.ay;
            let a3 = rhs(lp, x + hh * vx2, y + hh * vy2, vx3, vy3, ph1);
            let vx4 = vx + h * a3.ax;
            let vy4 = vy + h * a3.ay;
            let a4 = rhs(lp, x + h * vx3, y + h * vy3, vx4, vy4, ph2);
            let nx = x + h6 * (vx + real(2.0) * vx2 + real(2.0) * vx3 + vx4);
            let ny = y + h6 * (vy + real(2.0) * vy2 + real(2.0) * vy3 + vy4);
            let nvx = vx + h6 * (a1.ax + real(2.0) * a2.ax + real(2.0) * a3.ax + a4.ax);
            let nvy = vy + h6 * (a1.ay + real(2.0) * a2.ay + real(2.0) * a3.ay + a4.ay);
            let big = real(3.0e38);
            let finite = abs(nx) <= big && abs(ny) <= big && abs(nvx) <= big && abs(nvy) <= big;
            let inside = abs(nx) <= lp.bound && abs(ny) <= lp.bound;
            if (finite && inside) {
                st.x = nx;
                st.y = ny;
                st.vx = nvx;
                st.vy = nvy;
            } else {
                // Freeze: keep the last healthy state, record why and when.
                st.health = select(2u, 1u, !finite);
                st.fail_rev = ctrl.rev_base + rev;
                st.fail_step = k;
            }
            ph_next = ph2;
        }
        done += 1u;
        k += 1u;
        if (k == n) {
            k = 0u;
            rev += 1u;
            if (rev < ctrl.n_revs) {
                ph0 = phase_first(lp, rev);
            }
        } else {
            ph0 = ph_next;
        }
    }

    states[lane] = st;
    var acc: LaneAccum;
    acc.min_x = min_x;
    acc.max_x = max_x;
    acc.sum_x = sum_x;
    acc.comp_x = comp_x;
    acc.min_y = min_y;
    acc.max_y = max_y;
    acc.sum_y = sum_y;
    acc.comp_y = comp_y;
    acc.max_deformation = max_def;
    acc._pad_r = a0._pad_r;
    acc.samples = samples;
    let counted = done - min(done, ctrl.debug_drop_steps);
    let lo = a0.steps_lo + counted;
    acc.steps_lo = lo;
    acc.steps_hi = a0.steps_hi + select(0u, 1u, lo < a0.steps_lo);
    acc._pad = 0u;
    accums[lane] = acc;
}
