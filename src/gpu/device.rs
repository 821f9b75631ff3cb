//! The device side of a GPU batch in one precision: the sub-batches' buffers and bind groups,
//! the dispatch loop over revolutions, record flushing and read-back. [`super::batch`] holds
//! it behind its precision-free [`super::batch::GpuBatch`].

use std::ops::Range;
use std::sync::Arc;

use super::config::{BatchConfig, GpuInstance};
use super::context::{GpuContext, GpuError};
use super::lane::{CoordStats, Health, LaneResult};
use super::layout::{fresh_accum, lane_params, lane_state, Ctrl, LaneAccum, LaneParams, LaneState, Real};
use super::pipeline;
use super::shader::{unsupported_law, WORKGROUP_SIZE};
use super::sizing::{growth_buffer_bytes, plan_sizing, Sizing};
use crate::lyapunov::initial_tangents;
use crate::model::Precision;

/// A batch in one precision, behind [`super::batch::GpuBatch`].
pub(crate) trait Engine {
    fn instances(&self) -> &[GpuInstance];
    fn config(&self) -> &BatchConfig;
    fn sizing(&self) -> Sizing;
    fn set_instances(&mut self, instances: &[GpuInstance]) -> Result<(), GpuError>;
    fn set_states(&mut self, states: &[[f64; 4]]) -> Result<(), GpuError>;
    fn set_tangents(&mut self, tangents: &[Vec<[f64; 4]>]) -> Result<(), GpuError>;
    fn tangents(&self) -> Result<Vec<Vec<[f64; 4]>>, GpuError>;
    fn restart_lanes(&mut self, lanes: &[usize], states: &[[f64; 4]]) -> Result<(), GpuError>;
    fn retain(&mut self, keep: &[usize]) -> Result<(), GpuError>;
    fn run(&mut self, transient: u64, record: u64) -> Result<Vec<LaneResult>, GpuError>;
    fn revolutions_done(&self) -> u64;
}

struct SubBatch {
    lanes: Range<usize>,
    params: wgpu::Buffer,
    states: wgpu::Buffer,
    accums: wgpu::Buffer,
    /// K tangent vectors per lane (a 16-byte stub when K = 0).
    tangents: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
}

pub(crate) struct EngineT<R: Real> {
    ctx: Arc<GpuContext>,
    config: BatchConfig,
    instances: Vec<GpuInstance>,
    pipeline: wgpu::ComputePipeline,
    ctrl: wgpu::Buffer,
    phases: wgpu::Buffer,
    poincare: wgpu::Buffer,
    decimated: wgpu::Buffer,
    /// Per (lane, record slot, tangent vector): ln r_jj (f32) or r_jj (f64).
    growth: wgpu::Buffer,
    /// Tangent vectors per lane.
    k: usize,
    subs: Vec<SubBatch>,
    sizing: Sizing,
    rev_abs: u64,
    _r: std::marker::PhantomData<R>,
}

fn validate_instances(instances: &[GpuInstance], config: &BatchConfig) -> Result<(), GpuError> {
    let bad = |i: usize, what: String| GpuError::InvalidInput(format!("instance {i}: {what}"));
    for (i, p) in instances.iter().enumerate() {
        if p.n_balls < 3 {
            return Err(bad(i, format!("n_balls = {} (must be >= 3)", p.n_balls)));
        }
        if p.steps_per_rev == 0 {
            return Err(bad(i, "steps_per_rev = 0".into()));
        }
        let s = config.record_samples_per_rev;
        if s > 0 && p.steps_per_rev % s != 0 {
            return Err(bad(
                i,
                format!("steps_per_rev {} is not a multiple of record_samples_per_rev {s}", p.steps_per_rev),
            ));
        }
        if p.steps_per_rev > config.max_steps_per_dispatch {
            return Err(bad(
                i,
                format!(
                    "steps_per_rev {} exceeds the {} steps one dispatch may run",
                    p.steps_per_rev, config.max_steps_per_dispatch
                ),
            ));
        }
        if !(p.speed_rad_s > 0.0 && p.speed_rad_s.is_finite()) {
            return Err(bad(i, format!("speed {} rad/s (must be > 0)", p.speed_rad_s)));
        }
        if !(p.mass_kg > 0.0 && p.mass_kg.is_finite()) {
            return Err(bad(i, format!("mass {} kg (must be > 0)", p.mass_kg)));
        }
        let vals = [p.damping_n_s_per_m, p.eccentricity_m, p.gravity_m_s2, p.half_clearance_m];
        if vals.iter().any(|v| !v.is_finite()) {
            return Err(bad(i, "non-finite parameter".into()));
        }
        if let Some(why) = unsupported_law(config.precision, &p.law) {
            return Err(bad(i, why.into()));
        }
    }
    Ok(())
}

/// Copies `size` bytes of `src` into the context's staging buffer (created, or grown, when
/// it is smaller) and reads them on the host.
pub(crate) fn read_back(ctx: &GpuContext, src: &wgpu::Buffer, size: u64) -> Result<Vec<u8>, GpuError> {
    if size == 0 {
        return Ok(Vec::new());
    }
    let mut kept = ctx.staging.lock().map_err(|_| GpuError::Readback("staging buffer lock poisoned".into()))?;
    if kept.as_ref().is_none_or(|b| b.size() < size) {
        *kept = None;
        *kept = Some(ctx.scoped(|| {
            ctx.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("sweep-gpu staging"),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            })
        })?);
    }
    let staging = kept.as_ref().expect("just made");
    let read = || -> Result<Vec<u8>, GpuError> {
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        enc.copy_buffer_to_buffer(src, 0, staging, 0, size);
        ctx.queue.submit([enc.finish()]);
        let (tx, rx) = std::sync::mpsc::channel();
        staging.slice(..size).map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        ctx.wait()?;
        rx.recv()
            .map_err(|_| GpuError::Readback("map callback never ran".into()))?
            .map_err(|e| GpuError::Readback(e.to_string()))?;
        let data = staging.slice(..size).get_mapped_range().map_err(|e| GpuError::Readback(e.to_string()))?.to_vec();
        staging.unmap();
        Ok(data)
    };
    let data = read();
    if data.is_err() {
        // A failed read may leave the buffer mapped or lost: the next read makes a new one.
        *kept = None;
    }
    data
}

impl<R: Real> EngineT<R>
where
    LaneParams<R>: bytemuck::Pod,
    LaneState<R>: bytemuck::Pod,
    LaneAccum<R>: bytemuck::Pod,
{
    pub(crate) fn new(
        ctx: Arc<GpuContext>,
        instances: &[GpuInstance],
        initial_states: &[[f64; 4]],
        config: BatchConfig,
    ) -> Result<Self, GpuError> {
        if instances.is_empty() {
            return Err(GpuError::InvalidInput("no instances".into()));
        }
        if initial_states.len() != instances.len() {
            return Err(GpuError::InvalidInput(format!(
                "{} initial states for {} instances",
                initial_states.len(),
                instances.len()
            )));
        }
        if !(config.length_unit_m > 0.0 && config.length_unit_m.is_finite()) {
            return Err(GpuError::InvalidInput("length unit must be > 0".into()));
        }
        validate_instances(instances, &config)?;
        let precision = config.precision;
        let rb = precision.bytes() as u64;
        let limits = ctx.device.limits();
        let max_balls = instances.iter().map(|p| p.n_balls).max().unwrap_or(3);
        let max_n = instances.iter().map(|p| p.steps_per_rev).max().unwrap_or(1);

        let sizing = plan_sizing(
            &limits,
            instances.len(),
            &config,
            max_n,
            [
                std::mem::size_of::<LaneParams<R>>(),
                std::mem::size_of::<LaneState<R>>(),
                std::mem::size_of::<LaneAccum<R>>(),
            ],
        )?;
        let (lanes, n_subs, revs_per_dispatch, record_bytes) =
            (sizing.lanes_per_sub_batch, sizing.sub_batches, sizing.revs_per_dispatch, sizing.record_buffer_bytes);
        let s = config.record_samples_per_rev as u64;

        let k = config.lyapunov.vectors();
        let (pipeline, bgl) = pipeline::build(&ctx, precision, max_balls, k)?;
        let dev = &ctx.device;

        // ---- buffers ----
        let mk = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: size.max(16).next_multiple_of(16),
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        let st = U::STORAGE | U::COPY_DST | U::COPY_SRC;
        let (ctrl, phases, poincare, decimated, growth) = ctx.scoped(|| {
            (
                mk("ctrl", std::mem::size_of::<Ctrl>() as u64, U::UNIFORM | U::COPY_DST),
                mk("rev phases", 2 * rb * revs_per_dispatch as u64, U::STORAGE | U::COPY_DST),
                mk("poincare", record_bytes, st),
                mk("decimated", if s > 0 { record_bytes } else { 16 }, st),
                mk("log growth", growth_buffer_bytes(record_bytes, k as u64), st),
            )
        })?;
        let mut subs = Vec::with_capacity(n_subs);
        for b in 0..n_subs {
            let range = b * lanes..((b + 1) * lanes).min(instances.len());
            let m = range.len() as u64;
            let sub = ctx.scoped(|| {
                let params = mk("params", m * std::mem::size_of::<LaneParams<R>>() as u64, st);
                let states = mk("states", m * std::mem::size_of::<LaneState<R>>() as u64, st);
                let accums = mk("accums", m * std::mem::size_of::<LaneAccum<R>>() as u64, st);
                let tangents = mk("tangents", m * 4 * k as u64 * rb, st);
                let buffers = [&ctrl, &params, &states, &accums, &phases, &poincare, &decimated, &tangents, &growth];
                let bind_group = pipeline::bind_group(dev, &bgl, buffers, k);
                SubBatch { lanes: range.clone(), params, states, accums, tangents, bind_group }
            })?;
            subs.push(sub);
        }
        let mut e = EngineT {
            ctx,
            config,
            instances: instances.to_vec(),
            pipeline,
            ctrl,
            phases,
            poincare,
            decimated,
            growth,
            k,
            subs,
            sizing,
            rev_abs: 0,
            _r: std::marker::PhantomData,
        };
        e.upload_params()?;
        e.set_states(initial_states)?;
        let fresh: Vec<Vec<[f64; 4]>> = instances.iter().map(|p| initial_tangents(k, p.speed_rad_s)).collect();
        e.set_tangents(&fresh)?;
        Ok(e)
    }

    /// The sub-batch of lane `lane` and the lane's index within it.
    fn locate(&self, lane: usize) -> (usize, usize) {
        let per = self.sizing.lanes_per_sub_batch;
        (lane / per, lane % per)
    }

    /// `tangents` (K vectors per lane) as the reals the device holds, checking the count.
    fn tangent_reals(&self, tangents: &[Vec<[f64; 4]>]) -> Result<Vec<R>, GpuError> {
        let mut out = Vec::with_capacity(tangents.len() * 4 * self.k);
        for (i, t) in tangents.iter().enumerate() {
            if t.len() != self.k {
                return Err(GpuError::InvalidInput(format!(
                    "lane {i}: {} tangent vectors for a batch carrying {}",
                    t.len(),
                    self.k
                )));
            }
            out.extend(t.iter().flatten().map(|v| R::from_f64(*v)));
        }
        Ok(out)
    }

    /// Every lane's raw state and tangent reals, read back from the device (lane order).
    fn read_lanes(&self) -> Result<(Vec<LaneState<R>>, Vec<R>), GpuError> {
        let (mut states, mut tangents) = (Vec::new(), Vec::new());
        let tb = 4 * self.k * std::mem::size_of::<R>();
        for sub in &self.subs {
            let m = sub.lanes.len();
            let sb = read_back(&self.ctx, &sub.states, (m * std::mem::size_of::<LaneState<R>>()) as u64)?;
            states.extend_from_slice(bytemuck::cast_slice::<u8, LaneState<R>>(&sb));
            if self.k > 0 {
                let t = read_back(&self.ctx, &sub.tangents, (m * tb) as u64)?;
                tangents.extend_from_slice(bytemuck::cast_slice::<u8, R>(&t));
            }
        }
        Ok((states, tangents))
    }

    fn upload_params(&mut self) -> Result<(), GpuError> {
        for sub in &self.subs {
            let p: Vec<LaneParams<R>> =
                self.instances[sub.lanes.clone()].iter().map(|i| lane_params::<R>(i, &self.config)).collect();
            self.ctx.queue.write_buffer(&sub.params, 0, bytemuck::cast_slice(&p));
        }
        self.ctx.take_error()
    }

    fn run_sub(&self, sub: &SubBatch, transient: u64, record: u64, out: &mut [LaneResult]) -> Result<(), GpuError> {
        let ctx = &*self.ctx;
        let m = sub.lanes.len();
        let rb = self.config.precision.bytes() as u64;
        let s = self.config.record_samples_per_rev as u64;
        let accs = vec![fresh_accum::<R>(); m];
        ctx.queue.write_buffer(&sub.accums, 0, bytemuck::cast_slice(&accs));
        // Record slots per lane that fit the record buffers.
        let per_slot = (4 * rb).max(2 * s * rb) * m as u64;
        let rec_cap = (self.sizing.record_buffer_bytes / per_slot).clamp(1, record.max(1)) as u32;
        let total = transient + record;
        let rpd = self.sizing.revs_per_dispatch as u64;
        let workgroups = (m as u32).div_ceil(WORKGROUP_SIZE);
        let kappa = self.config.cage_ratio;
        let mut rev = 0u64;
        let mut slots_used = 0u32;
        let mut phase_buf: Vec<R> = Vec::with_capacity(2 * rpd as usize);
        while rev < total {
            let mut n = rpd.min(total - rev);
            let mut record_from = n as u32;
            let rec_slot0 = slots_used;
            if rev + n > transient {
                let first_local = transient.saturating_sub(rev);
                n = n.min(first_local + (rec_cap - slots_used) as u64);
                record_from = first_local as u32;
                slots_used += (n - first_local) as u32;
            }
            phase_buf.clear();
            for j in 0..n {
                let r_abs = self.rev_abs + rev + j;
                let f = (kappa * r_abs as f64).fract();
                match self.config.precision {
                    Precision::F64 => {
                        let a = std::f64::consts::TAU * f;
                        phase_buf.push(R::from_f64(a.cos()));
                        phase_buf.push(R::from_f64(a.sin()));
                    }
                    Precision::F32 => {
                        phase_buf.push(R::from_f64(f));
                        phase_buf.push(R::from_f64(0.0));
                    }
                }
            }
            let c = Ctrl {
                lane_count: m as u32,
                n_revs: n as u32,
                record_from,
                rec_slot0,
                rec_cap,
                samples_per_rev: s as u32,
                debug_drop_steps: self.config.debug_drop_steps,
                rev_base: rev as u32,
            };
            ctx.queue.write_buffer(&self.ctrl, 0, bytemuck::bytes_of(&c));
            ctx.queue.write_buffer(&self.phases, 0, bytemuck::cast_slice(&phase_buf));
            let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("rotor rk4"),
                    timestamp_writes: None,
                });
                pass.set_pipeline(&self.pipeline);
                pass.set_bind_group(0, &sub.bind_group, &[]);
                pass.dispatch_workgroups(workgroups, 1, 1);
            }
            ctx.queue.submit([enc.finish()]);
            ctx.take_error()?;
            rev += n;
            if slots_used > 0 && (slots_used == rec_cap || rev == total) {
                self.flush_records(m, rec_cap, slots_used, out)?;
                slots_used = 0;
            }
        }
        // Final state and observables.
        let st_bytes = read_back(ctx, &sub.states, (m * std::mem::size_of::<LaneState<R>>()) as u64)?;
        let ac_bytes = read_back(ctx, &sub.accums, (m * std::mem::size_of::<LaneAccum<R>>()) as u64)?;
        let states: &[LaneState<R>] = bytemuck::cast_slice(&st_bytes);
        let accs: &[LaneAccum<R>] = bytemuck::cast_slice(&ac_bytes);
        let l = self.config.length_unit_m;
        for (i, o) in out.iter_mut().enumerate() {
            let st = &states[i];
            let ac = &accs[i];
            let n_steps = self.instances[sub.lanes.start + i].steps_per_rev as u64;
            let expected = total * n_steps;
            let got = ac.steps_lo as u64 | (ac.steps_hi as u64) << 32;
            if got != expected {
                return Err(GpuError::StepCountMismatch { lane: sub.lanes.start + i, expected, got });
            }
            o.device_steps = got;
            o.final_state = [st.x, st.y, st.vx, st.vy].map(|v| v.to_f64() * l);
            let count = ac.samples as u64;
            o.x = CoordStats {
                min_m: ac.min_x.to_f64() * l,
                max_m: ac.max_x.to_f64() * l,
                sum_m: (ac.sum_x.to_f64() - ac.comp_x.to_f64()) * l,
                count,
            };
            o.y = CoordStats {
                min_m: ac.min_y.to_f64() * l,
                max_m: ac.max_y.to_f64() * l,
                sum_m: (ac.sum_y.to_f64() - ac.comp_y.to_f64()) * l,
                count,
            };
            o.max_deformation_m = ac.max_deformation.to_f64() * l;
            o.health = Health {
                diverged: st.health != 0,
                non_finite: st.health & 1 != 0,
                frozen_at: (st.health != 0).then_some((st.fail_rev as u64, st.fail_step)),
            };
            if !o.health.diverged && count != record * n_steps {
                return Err(GpuError::StepCountMismatch {
                    lane: sub.lanes.start + i,
                    expected: record * n_steps,
                    got: count,
                });
            }
        }
        Ok(())
    }

    fn flush_records(&self, m: usize, rec_cap: u32, used: u32, out: &mut [LaneResult]) -> Result<(), GpuError> {
        let l = self.config.length_unit_m;
        let rb = self.config.precision.bytes() as u64;
        let cap = rec_cap as usize;
        let used = used as usize;
        let pb = read_back(&self.ctx, &self.poincare, m as u64 * cap as u64 * 4 * rb)?;
        let p: &[R] = bytemuck::cast_slice(&pb);
        for (i, o) in out.iter_mut().enumerate() {
            for slot in 0..used {
                let b = (i * cap + slot) * 4;
                o.poincare.push([0, 1, 2, 3].map(|q| p[b + q].to_f64() * l));
            }
        }
        let s = self.config.record_samples_per_rev as usize;
        if s > 0 {
            let db = read_back(&self.ctx, &self.decimated, (m * cap * s * 2) as u64 * rb)?;
            let d: &[R] = bytemuck::cast_slice(&db);
            for (i, o) in out.iter_mut().enumerate() {
                for slot in 0..used {
                    for j in 0..s {
                        let b = ((i * cap + slot) * s + j) * 2;
                        o.record.push([d[b].to_f64() * l, d[b + 1].to_f64() * l]);
                    }
                }
            }
        }
        let k = self.k;
        if k > 0 {
            let gb = read_back(&self.ctx, &self.growth, (m * cap * k) as u64 * rb)?;
            let g: &[R] = bytemuck::cast_slice(&gb);
            // The f64 kernel writes r_jj (it has no log), the f32 kernel ln r_jj.
            let ln: fn(f64) -> f64 = match self.config.precision {
                Precision::F64 => f64::ln,
                Precision::F32 => std::convert::identity,
            };
            for (i, o) in out.iter_mut().enumerate() {
                let b = i * cap * k;
                o.log_growth.extend(g[b..b + used * k].iter().map(|v| ln(v.to_f64())));
            }
        }
        Ok(())
    }
}

impl<R: Real> Engine for EngineT<R>
where
    LaneParams<R>: bytemuck::Pod,
    LaneState<R>: bytemuck::Pod,
    LaneAccum<R>: bytemuck::Pod,
{
    fn instances(&self) -> &[GpuInstance] {
        &self.instances
    }

    fn config(&self) -> &BatchConfig {
        &self.config
    }

    fn sizing(&self) -> Sizing {
        self.sizing
    }

    fn set_instances(&mut self, instances: &[GpuInstance]) -> Result<(), GpuError> {
        if instances.len() != self.instances.len() {
            return Err(GpuError::InvalidInput(format!(
                "{} instances for a batch of {}",
                instances.len(),
                self.instances.len()
            )));
        }
        let old_max_balls = self.instances.iter().map(|p| p.n_balls).max();
        let old_max_n = self.instances.iter().map(|p| p.steps_per_rev).max();
        validate_instances(instances, &self.config)?;
        if instances.iter().map(|p| p.n_balls).max() > old_max_balls
            || instances.iter().map(|p| p.steps_per_rev).max() > old_max_n
        {
            return Err(GpuError::InvalidInput(
                "new instances exceed the batch's ball count or steps per revolution; create a new batch".into(),
            ));
        }
        self.instances = instances.to_vec();
        self.upload_params()
    }

    fn set_states(&mut self, states: &[[f64; 4]]) -> Result<(), GpuError> {
        if states.len() != self.instances.len() {
            return Err(GpuError::InvalidInput(format!("{} states for {} lanes", states.len(), self.instances.len())));
        }
        let l = self.config.length_unit_m;
        for sub in &self.subs {
            let s: Vec<LaneState<R>> = states[sub.lanes.clone()].iter().map(|s| lane_state::<R>(s, l)).collect();
            self.ctx.queue.write_buffer(&sub.states, 0, bytemuck::cast_slice(&s));
        }
        self.ctx.take_error()
    }

    fn set_tangents(&mut self, tangents: &[Vec<[f64; 4]>]) -> Result<(), GpuError> {
        if tangents.len() != self.instances.len() {
            return Err(GpuError::InvalidInput(format!(
                "{} tangent sets for {} lanes",
                tangents.len(),
                self.instances.len()
            )));
        }
        let reals = self.tangent_reals(tangents)?;
        if self.k > 0 {
            for sub in &self.subs {
                let r = 4 * self.k;
                let part = &reals[sub.lanes.start * r..sub.lanes.end * r];
                self.ctx.queue.write_buffer(&sub.tangents, 0, bytemuck::cast_slice(part));
            }
        }
        self.ctx.take_error()
    }

    fn tangents(&self) -> Result<Vec<Vec<[f64; 4]>>, GpuError> {
        let (_, reals) = self.read_lanes()?;
        let k = self.k;
        Ok((0..self.instances.len())
            .map(|i| (0..k).map(|j| std::array::from_fn(|c| reals[(i * k + j) * 4 + c].to_f64())).collect())
            .collect())
    }

    fn restart_lanes(&mut self, lanes: &[usize], states: &[[f64; 4]]) -> Result<(), GpuError> {
        if lanes.len() != states.len() {
            return Err(GpuError::InvalidInput(format!("{} states for {} lanes", states.len(), lanes.len())));
        }
        let l = self.config.length_unit_m;
        let sb = std::mem::size_of::<LaneState<R>>() as u64;
        let tb = (4 * self.k * std::mem::size_of::<R>()) as u64;
        for (&lane, st) in lanes.iter().zip(states) {
            let Some(p) = self.instances.get(lane) else {
                return Err(GpuError::InvalidInput(format!("lane {lane} of {}", self.instances.len())));
            };
            let (b, i) = self.locate(lane);
            let sub = &self.subs[b];
            let fresh = self.tangent_reals(&[initial_tangents(self.k, p.speed_rad_s)])?;
            self.ctx.queue.write_buffer(&sub.states, i as u64 * sb, bytemuck::bytes_of(&lane_state::<R>(st, l)));
            if self.k > 0 {
                self.ctx.queue.write_buffer(&sub.tangents, i as u64 * tb, bytemuck::cast_slice(&fresh));
            }
        }
        self.ctx.take_error()
    }

    fn retain(&mut self, keep: &[usize]) -> Result<(), GpuError> {
        let n = self.instances.len();
        if keep.windows(2).any(|w| w[0] >= w[1]) || keep.last().is_some_and(|&l| l >= n) {
            return Err(GpuError::InvalidInput(format!(
                "retain needs strictly increasing lane indices below {n}, got {keep:?}"
            )));
        }
        if keep.len() == n {
            return Ok(());
        }
        let (states, tangents) = self.read_lanes()?;
        let r = 4 * self.k;
        let states: Vec<LaneState<R>> = keep.iter().map(|&i| states[i]).collect();
        let tangents: Vec<R> = keep.iter().flat_map(|&i| tangents[i * r..(i + 1) * r].iter().copied()).collect();
        self.instances = keep.iter().map(|&i| self.instances[i]).collect();
        // Sub-batch b keeps its buffers and takes lanes b·per.. of the kept ones: never more than
        // it held before, so the buffers fit; sub-batches left without lanes are released.
        let per = self.sizing.lanes_per_sub_batch;
        let count = self.instances.len().div_ceil(per);
        self.subs.truncate(count);
        for (b, sub) in self.subs.iter_mut().enumerate() {
            sub.lanes = b * per..((b + 1) * per).min(self.instances.len());
            let lanes = sub.lanes.clone();
            self.ctx.queue.write_buffer(&sub.states, 0, bytemuck::cast_slice(&states[lanes.clone()]));
            if r > 0 {
                let part = &tangents[lanes.start * r..lanes.end * r];
                self.ctx.queue.write_buffer(&sub.tangents, 0, bytemuck::cast_slice(part));
            }
        }
        self.sizing.sub_batches = count;
        self.upload_params()
    }

    fn run(&mut self, transient: u64, record: u64) -> Result<Vec<LaneResult>, GpuError> {
        let mut results = vec![LaneResult::default(); self.instances.len()];
        for sub in &self.subs {
            self.run_sub(sub, transient, record, &mut results[sub.lanes.clone()])?;
        }
        self.rev_abs += transient + record;
        Ok(results)
    }

    fn revolutions_done(&self) -> u64 {
        self.rev_abs
    }
}
