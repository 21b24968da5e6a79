//! The time-domain simulation of the 6-DOF table and its `Rig` interface.
//!
//! Speed comes from the plant's structure, not from approximation: the linear part is
//! discretised exactly (zero-order hold) at the controller rate; the valves, which do
//! not depend on the mechanics, are six independent 3 x 3 updates; only the
//! mechanical and hydraulic rows (18, or 26 with the quarter car) are a dense update,
//! done column by column over fixed-size, padded arrays that the compiler turns into
//! 4-wide fused multiply-adds (AVX + FMA where the CPU has them; the portable path
//! uses the same correctly rounded `mul_add`, so both give bit-identical results).
//! The anti-alias filter runs on the 40 quantities the response is made of, the
//! table accelerometers are mapped from the filtered `q''` at the response's time
//! stamps only. The quarter car's asymmetric damper and bump stop enter as a
//! correction force computed from the state at the start of each controller sample
//! and held over it.

use super::model::{self, Dims, Discrete, IF, IQ, NA};
use super::params::{Cube6Error, Cube6Params};
use nalgebra::Matrix6;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::PI;
use twr_core::filter::{butter_highpass, butter_lowpass, sosfilt, Sos};
use twr_core::kinematics::{point_jacobian, CUBE6_ACTUATORS};
use twr_core::rig::check_drive_channels;
use twr_core::{Rig, RigError, Signals};

/// Random streams per play: play k draws ChaCha8 streams `STREAMS_PER_PLAY k + j` of
/// the rig's seed: j = 0 the LVDT noise, 1 the flow noise (the six valves' white
/// inputs, interleaved), 2 the accelerometer noise.
pub const STREAMS_PER_PLAY: u64 = 3;

/// Quantities simulated per controller sample and anti-alias filtered: sensed LVDTs
/// (6), true positions (6), spools (6), load pressures (6), valve commands (6), `q''`
/// (6) and the quarter car's accelerations (4).
pub const NF: usize = 40;
const F_Y: usize = 0;
const F_A: usize = 6;
const F_XS: usize = 12;
const F_DP: usize = 18;
const F_U: usize = 24;
const F_QDD: usize = 30;
const F_QC: usize = 36;

/// The table accelerometers' channel stems: the centre O and two corners.
pub const ACCELEROMETERS: [&str; 3] = ["table", "corner1", "corner2"];

/// Observed channel names and units of a rig with these parameters, in the order of a
/// response: `x1 .. z2` (sensed LVDTs, m), `x1_true .. z2_true` (m), `spool_x1 ..`
/// (m), `dp_x1 ..` (Pa), `u_x1 ..` (valve commands without dither, V),
/// `table_ax table_ay table_az corner1_ax .. corner2_az` (m/s^2) and, with the quarter
/// car, `spindle_ax spindle_ay spindle_az body_az` (m/s^2).
pub fn observed_channels(p: &Cube6Params) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut group = |fmt: &dyn Fn(&str) -> String, unit: &str| {
        for a in CUBE6_ACTUATORS {
            out.push((fmt(a), unit.to_string()));
        }
    };
    group(&|a| a.to_string(), "m");
    group(&|a| format!("{a}_true"), "m");
    group(&|a| format!("spool_{a}"), "m");
    group(&|a| format!("dp_{a}"), "Pa");
    group(&|a| format!("u_{a}"), "V");
    for s in ACCELEROMETERS {
        for ax in ["ax", "ay", "az"] {
            out.push((format!("{s}_{ax}"), "m/s^2".into()));
        }
    }
    if p.quarter_car().is_some() {
        for s in QC_CHANNELS {
            out.push((s.to_string(), "m/s^2".into()));
        }
    }
    out
}

/// The quarter car's accelerometer channels: spindle x, y, z and body z.
pub const QC_CHANNELS: [&str; 4] = ["spindle_ax", "spindle_ay", "spindle_az", "body_az"];

/// The dense update of the mechanical rows, padded to `P` rows.
#[derive(Debug, Clone)]
struct Kernel<const P: usize> {
    /// Columns of the mechanical rows of `[Phi | Gamma | dither]` at the controller
    /// rate, in the order of the coefficient vector (see `coefficients`), without
    /// the unit columns.
    cols: Vec<[f64; P]>,
    /// Which coefficient each column multiplies.
    col_coef: Vec<usize>,
    /// The columns before the flow-noise columns (the last six): all a quiet play needs.
    quiet_cols: usize,
    /// Mechanical states whose column is exactly a unit vector (carried over as is).
    unit: Vec<usize>,
    /// `q''` (rows 0..6) and the quarter car's accelerations (rows 6..10) per
    /// mechanical state.
    acc_cols: Vec<[f64; 16]>,
    /// `0..nm`: the coefficients of `acc_cols`.
    acc_idx: Vec<usize>,
}

/// Everything the simulation precomputes.
#[derive(Debug, Clone)]
struct Plant {
    dims: Dims,
    k24: Option<Kernel<24>>,
    k32: Option<Kernel<32>>,
    /// Valve blocks, laid out across the six valves (lanes 0..6 of 8) so that one
    /// vector operation updates one state of every valve: transition `vphi[r][c]`,
    /// command column `vgam[r]`, dither per plant step `vdith[j][r]`.
    vphi: [[Lanes; 3]; 3],
    vgam: [Lanes; 3],
    vdith: Vec<[Lanes; 3]>,
    /// Quarter-car accelerations' column on the correction force.
    acc_f: [f64; 4],
    jac: Mat6,
    t: Mat6,
    dmap: Mat6,
}

/// Six values (valves, actuators or DOFs) padded to eight lanes.
type Lanes = [f64; 8];
/// A 6 x 6 matrix by padded columns.
type Mat6 = [Lanes; 6];

fn mat6(m: &Matrix6<f64>) -> Mat6 {
    std::array::from_fn(|c| std::array::from_fn(|r| if r < 6 { m[(r, c)] } else { 0.0 }))
}

impl Plant {
    #[allow(clippy::needless_range_loop)] // (valve, row, column) index three layouts at once
    fn new(p: &Cube6Params) -> Plant {
        let d = model::discretise(p);
        let dims = d.dims;
        let (k24, k32) = if dims.nm <= 24 {
            (Some(kernel::<24>(&d, p)), None)
        } else {
            (None, Some(kernel::<32>(&d, p)))
        };
        let mut vphi = [[[0.0; 8]; 3]; 3];
        let mut vgam = [[0.0; 8]; 3];
        let mut vdith = vec![[[0.0; 8]; 3]; d.dither.len()];
        for i in 0..6 {
            for r in 0..3 {
                for c in 0..3 {
                    vphi[r][c][i] = d.phi[(dims.valve(i, r), dims.valve(i, c))];
                }
                vgam[r][i] = d.gamma[(dims.valve(i, r), i)];
                for (jj, col) in d.dither.iter().enumerate() {
                    vdith[jj][r][i] = col[dims.valve(i, r)];
                }
            }
        }
        let (_, _, acc_f) = model::acceleration_rows(p);
        let (t, dmap) = model::transforms(p);
        Plant {
            dims,
            k24,
            k32,
            vphi,
            vgam,
            vdith,
            acc_f,
            jac: mat6(&model::jacobian6(&p.geometry())),
            t: mat6(&t),
            dmap: mat6(&dmap),
        }
    }
}

/// Coefficient vector order: mechanical states (nm), valve states (18), commands (6),
/// flows (6), the correction force (quarter car only), the dither per plant step.
fn kernel<const P: usize>(d: &Discrete, p: &Cube6Params) -> Kernel<P> {
    let dims = d.dims;
    let nm = dims.nm;
    let mut cols = Vec::new();
    let mut col_coef = Vec::new();
    let mut unit = Vec::new();
    let column = |f: &dyn Fn(usize) -> f64| -> [f64; P] {
        std::array::from_fn(|r| if r < nm { f(r) } else { 0.0 })
    };
    for c in 0..dims.n {
        let is_unit =
            c < nm && (0..dims.n).all(|r| d.phi[(r, c)] == if r == c { 1.0 } else { 0.0 });
        if is_unit {
            unit.push(c);
        } else {
            cols.push(column(&|r| d.phi[(r, c)]));
            col_coef.push(c);
        }
    }
    // commands and the correction force, the dither, then the flows (skipped when quiet)
    let flows = NA..2 * NA;
    for c in (0..dims.ni).filter(|c| !flows.contains(c)) {
        cols.push(column(&|r| d.gamma[(r, c)]));
        col_coef.push(dims.n + c);
    }
    for (jj, dc) in d.dither.iter().enumerate() {
        cols.push(column(&|r| dc[r]));
        col_coef.push(dims.n + dims.ni + jj);
    }
    let quiet_cols = cols.len();
    for c in flows {
        cols.push(column(&|r| d.gamma[(r, c)]));
        col_coef.push(dims.n + c);
    }
    let (qdd, qc, _) = model::acceleration_rows(p);
    let acc_cols = (0..nm)
        .map(|c| {
            std::array::from_fn(|r| match r {
                0..6 => qdd[(r, c)],
                6..10 => qc[(r - 6, c)],
                _ => 0.0,
            })
        })
        .collect();
    Kernel {
        cols,
        col_coef,
        quiet_cols,
        unit,
        acc_cols,
        acc_idx: (0..nm).collect(),
    }
}

/// The virtual 6-DOF CUBE of MODEL.md, playable as a [`Rig`]: drives `x1 x2 y1 y2 z1
/// z2` (actuator position references, m), observed channels [`observed_channels`].
///
/// As the 2-DOF table: every play starts from rest; the drive is interpolated linearly
/// to the controller rate; the response passes an anti-alias Butterworth low-pass at
/// the controller rate and is resampled at the drive's time stamps (the drive's rate
/// and length). Noise is seeded per (seed, play number).
#[derive(Debug, Clone)]
pub struct Cube6Rig {
    params: Cube6Params,
    seed: u64,
    plays: u64,
    plant: Plant,
    /// The flow-noise band-pass (Butterworth HP 2 + LP 4 at the controller rate).
    hyd_sos: Vec<Sos>,
    /// rms of the band-pass's output for unit white input.
    hyd_gain: f64,
    observed: Vec<(String, String)>,
}

/// A true position left the stroke.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StrokeTrip {
    actuator: usize,
    tick: usize,
    value: f64,
}

/// Per-tick quantities handed to the sink: the anti-alias inputs.
pub(crate) type Obs = [f64; NF];

impl Cube6Rig {
    /// Builds the rig (validating and discretising); `seed` seeds every noise source.
    pub fn new(params: Cube6Params, seed: u64) -> Result<Cube6Rig, Cube6Error> {
        params.validate()?;
        let fc = params.controller_rate_hz;
        let [lo, hi] = params.hydraulic_noise_band_hz;
        let bad = |e: twr_core::filter::FilterError| Cube6Error::Invalid {
            source_name: "cube6 parameters".into(),
            key: "hydraulic_noise_band_hz".into(),
            value: format!("[{lo}, {hi}]"),
            reason: e.to_string(),
        };
        // the flow noise has the power spectrum of a Butterworth band-pass (HP 2 + LP 4),
        // as on the 2-DOF table
        let mut sos = butter_highpass(2, lo, fc).map_err(bad)?;
        sos.extend(butter_lowpass(4, hi, fc).map_err(bad)?);
        // its noise gain: the energy of its impulse response (100 time constants of the
        // high-pass edge are enough)
        let len = ((100.0 * fc / (2.0 * PI * lo)) as usize).clamp(1024, 4_000_000);
        let mut imp = vec![0.0; len];
        imp[0] = 1.0;
        let hyd_gain = sosfilt(&sos, &imp)
            .iter()
            .map(|h| h * h)
            .sum::<f64>()
            .sqrt();
        Ok(Cube6Rig {
            plant: Plant::new(&params),
            observed: observed_channels(&params),
            params,
            seed,
            plays: 0,
            hyd_sos: sos,
            hyd_gain,
        })
    }

    /// A rig from a preset name ([`super::PRESETS`]).
    pub fn preset(name: &str, seed: u64) -> Result<Cube6Rig, Cube6Error> {
        Cube6Rig::new(Cube6Params::preset(name)?, seed)
    }

    /// The parameters.
    pub fn params(&self) -> &Cube6Params {
        &self.params
    }

    /// Number of plays so far (the noise stream the next play draws from).
    pub fn plays(&self) -> u64 {
        self.plays
    }

    /// Sets the number of the next play.
    pub fn set_plays(&mut self, plays: u64) {
        self.plays = plays;
    }

    /// Runs the controller on references given at every controller sample (`refs[k]`,
    /// actuator references in m, order `x1 .. z2`) and returns the unfiltered
    /// quantities at the controller rate (layout: sensed 0..6, true 6..12, spools
    /// 12..18, pressures 18..24, commands 24..30, `q''` 30..36, quarter car 36..40).
    /// Uses (and advances) the noise stream like a play.
    pub fn run_at_controller_rate(&mut self, refs: &[[f64; 6]]) -> Result<Vec<Obs>, RigError> {
        if refs.is_empty() {
            return Ok(Vec::new());
        }
        let stream = self.plays;
        self.plays += 1;
        let mut out = Vec::with_capacity(refs.len());
        self.simulate(
            refs.len() - 1,
            stream,
            None,
            |k| refs[k],
            |_, _, o| out.push(*o),
        )
        .map_err(|t| self.trip_error(t, 1.0))?;
        Ok(out)
    }

    fn trip_error(&self, t: StrokeTrip, ratio: f64) -> RigError {
        RigError::Limit {
            channel: format!("{}_true", CUBE6_ACTUATORS[t.actuator]),
            index: (t.tick as f64 / ratio).floor() as usize,
            value: t.value.abs(),
            limit: self.params.stroke_m,
        }
    }

    /// Simulates `ticks + 1` controller samples from rest; `reference(k)` gives the
    /// actuator references at sample `k`, `sink(k, prev, obs)` receives the quantities
    /// of samples `k - 1` (zeros at `k = 0`) and `k`, through the anti-alias filter
    /// `aa` when one is given.
    fn simulate<R, S>(
        &self,
        ticks: usize,
        stream: u64,
        aa: Option<&[Sos]>,
        reference: R,
        sink: S,
    ) -> Result<(), StrokeTrip>
    where
        R: FnMut(usize) -> [f64; 6],
        S: FnMut(usize, &Obs, &Obs),
    {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx") && std::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU supports AVX and FMA, checked just above.
                return unsafe { self.simulate_fma(ticks, stream, aa, reference, sink) };
            }
        }
        self.dispatch(ticks, stream, aa, reference, sink)
    }

    /// # Safety
    /// The CPU must support AVX and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,fma")]
    unsafe fn simulate_fma<R, S>(
        &self,
        ticks: usize,
        stream: u64,
        aa: Option<&[Sos]>,
        reference: R,
        sink: S,
    ) -> Result<(), StrokeTrip>
    where
        R: FnMut(usize) -> [f64; 6],
        S: FnMut(usize, &Obs, &Obs),
    {
        self.dispatch(ticks, stream, aa, reference, sink)
    }

    #[inline(always)]
    fn dispatch<R, S>(
        &self,
        ticks: usize,
        stream: u64,
        aa: Option<&[Sos]>,
        reference: R,
        sink: S,
    ) -> Result<(), StrokeTrip>
    where
        R: FnMut(usize) -> [f64; 6],
        S: FnMut(usize, &Obs, &Obs),
    {
        match (&self.plant.k24, &self.plant.k32) {
            (Some(k), _) => self.simulate_impl(k, ticks, stream, aa, reference, sink),
            (_, Some(k)) => self.simulate_impl(k, ticks, stream, aa, reference, sink),
            _ => unreachable!("a plant always has one kernel"),
        }
    }

    #[inline(always)]
    fn simulate_impl<const P: usize, R, S>(
        &self,
        kern: &Kernel<P>,
        ticks: usize,
        stream: u64,
        aa: Option<&[Sos]>,
        mut reference: R,
        mut sink: S,
    ) -> Result<(), StrokeTrip>
    where
        R: FnMut(usize) -> [f64; 6],
        S: FnMut(usize, &Obs, &Obs),
    {
        let p = &self.params;
        let pl = &self.plant;
        let dims = pl.dims;
        let nm = dims.nm;
        let n = dims.n;
        let tc = 1.0 / p.controller_rate_hz;
        let g: [f64; 6] = std::array::from_fn(|i| p.lvdt_gain[i] * (1.0 + p.lvdt_eps[i]));
        let y0: [f64; 6] =
            std::array::from_fn(|i| p.lvdt_gain[i] * p.lvdt_zero_m[i] + p.lvdt_offset_m[i]);
        let inv_area = 1.0 / p.piston_area_m2;
        let kdp = p.delta_p_feedback_v_per_pa;
        let kff = p.velocity_ff_v_per_m_s / tc;
        let pids = p.pids();
        let dd = pids.map(|g| g.kd / (g.derivative_filter_s + tc));
        let dk = pids.map(|g| g.derivative_filter_s / (g.derivative_filter_s + tc));
        let kit = pids.map(|g| g.ki * tc);
        let kp = pids.map(|g| g.kp);
        let stroke = if p.stroke_limit {
            p.stroke_m
        } else {
            f64::INFINITY
        };
        let qc = p.quarter_car().copied();

        // noise: LVDT white at the controller rate, flow noise drawn over the record
        let noise_on = p.noise;
        let s0 = STREAMS_PER_PLAY * stream;
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(s0);
        let lvdt_rms = p.lvdt_noise_rms_m;
        // flow noise: white through the band-pass, the six valves as lanes
        let mut flow_rng = ChaCha8Rng::seed_from_u64(self.seed);
        flow_rng.set_stream(s0 + 1);
        let factor = p
            .pair_view(0)
            .hydraulic_noise_factor(p.oil_temperature_c)
            .unwrap_or(1.0);
        let flow_sigma = p.hydraulic_noise_flow_rms_m3_per_s * factor / self.hyd_gain;
        let mut flow = LaneFilter::new(&self.hyd_sos);

        // dither phasor, advanced once per plant step
        let nsub = p.plant_steps_per_sample;
        let hstep = tc / nsub as f64;
        let damp = p.dither_fraction * p.rated_command_v;
        let (sd, cd) = (2.0 * PI * p.dither_freq_hz * hstep).sin_cos();
        let (mut ds, mut dc) = (0.0f64, 1.0f64);

        let mut m = [0.0f64; P];
        let mut v: [Lanes; 3] = [[0.0; 8]; 3];
        let mut u_del: Lanes = [0.0; 8];
        let mut integ = [0.0f64; 6];
        let mut dstate = [0.0f64; 6];
        let mut e_prev = [0.0f64; 6];
        let mut ref_prev: Option<Lanes> = None;
        let mut coef = vec![0.0f64; n + dims.ni + nsub];
        let mut dith = vec![0.0f64; nsub];
        // two buffers, alternating: the sink sees the previous sample without a copy
        let mut bufs: [Obs; 2] = [[0.0; NF]; 2];
        let mut bank = aa.map(AaBank::new);

        for k in 0..=ticks {
            let rf = reference(k);
            let mref = mat6_vec(&pl.t, &rf);
            let rp = ref_prev.unwrap_or(mref);
            ref_prev = Some(mref);
            // true actuator positions and the stroke
            let a = mat6_vec(&pl.jac, &m[..6]);
            if let Some(i) = a.iter().position(|x| x.abs() > stroke) {
                return Err(StrokeTrip {
                    actuator: i,
                    tick: k,
                    value: a[i],
                });
            }
            // sensed positions
            let mut y = [0.0; 6];
            for i in 0..6 {
                let nz: f64 = if noise_on {
                    {
                        let w: f64 = StandardNormal.sample(&mut rng);
                        lvdt_rms * w
                    }
                } else {
                    0.0
                };
                y[i] = g[i] * a[i] + y0[i] + p.lvdt_gain[i] * nz;
            }
            // the quarter car's correction force from the state at the start of the sample
            let fnl = match &qc {
                Some(q) => q.nonlinear_force(m[IQ + 2] - m[IQ + 3], m[IQ + 6] - m[IQ + 7]),
                None => 0.0,
            };
            // accelerations
            let mut acc = [0.0f64; 16];
            gemv_cols(&kern.acc_cols, &kern.acc_idx, &m, &mut acc);
            for r in 0..4 {
                acc[6 + r] = pl.acc_f[r].mul_add(fnl, acc[6 + r]);
            }
            let (cur, old) = if k % 2 == 0 {
                let (a, b) = bufs.split_at_mut(1);
                (&mut a[0], &b[0])
            } else {
                let (a, b) = bufs.split_at_mut(1);
                (&mut b[0], &a[0])
            };
            let obs = cur;
            for i in 0..6 {
                obs[F_Y + i] = y[i];
                obs[F_A + i] = a[i];
                obs[F_XS + i] = v[2][i];
                obs[F_DP + i] = m[IF + i] * inv_area;
                obs[F_U + i] = u_del[i];
                obs[F_QDD + i] = acc[i];
            }
            obs[F_QC..F_QC + 4].copy_from_slice(&acc[6..10]);
            if let Some(b) = bank.as_mut() {
                b.process(obs);
            }
            sink(k, old, obs);

            // controller: modal PID in pair coordinates, output from the next sample on
            let ms = mat6_vec(&pl.t, &y);
            let mut um = [0.0; 6];
            for d in 0..6 {
                let e = mref[d] - ms[d];
                integ[d] += kit[d] * e;
                dstate[d] = dk[d] * dstate[d] + dd[d] * (e - e_prev[d]);
                e_prev[d] = e;
                um[d] = kp[d] * e + integ[d] + dstate[d] + kff * (mref[d] - rp[d]);
            }
            let mut u_new = mat6_vec(&pl.dmap, &um);
            for i in 0..6 {
                u_new[i] -= kdp * m[IF + i] * inv_area;
            }

            // plant over one controller sample with u_del held
            coef[..nm].copy_from_slice(&m[..nm]);
            for i in 0..6 {
                for (st, vs) in v.iter().enumerate() {
                    coef[nm + 3 * i + st] = vs[i];
                }
                coef[n + i] = u_del[i];
            }
            if noise_on {
                let mut w = [0.0; 8];
                for wi in w.iter_mut().take(6) {
                    let z: f64 = StandardNormal.sample(&mut flow_rng);
                    *wi = flow_sigma * z;
                }
                flow.process(&mut w);
                coef[n + NA..n + 2 * NA].copy_from_slice(&w[..6]);
            }
            if dims.qc {
                coef[n + 2 * NA] = fnl;
            }
            for dj in dith.iter_mut() {
                *dj = damp * ds;
                let s2 = ds * cd + dc * sd;
                dc = dc * cd - ds * sd;
                ds = s2;
            }
            coef[n + dims.ni..].copy_from_slice(&dith);
            let mut mn = [0.0f64; P];
            for &c in &kern.unit {
                mn[c] = m[c];
            }
            let ncols = if noise_on {
                kern.cols.len()
            } else {
                kern.quiet_cols
            };
            gemv_cols(&kern.cols[..ncols], &kern.col_coef[..ncols], &coef, &mut mn);
            let mut nv: [Lanes; 3] = [[0.0; 8]; 3];
            for r in 0..3 {
                let mut acc = [0.0; 8];
                for l in 0..8 {
                    acc[l] = pl.vgam[r][l] * u_del[l];
                }
                for (phi, vc) in pl.vphi[r].iter().zip(v.iter()) {
                    for l in 0..8 {
                        acc[l] = phi[l].mul_add(vc[l], acc[l]);
                    }
                }
                for (vd, &dj) in pl.vdith.iter().zip(dith.iter()) {
                    for l in 0..8 {
                        acc[l] = vd[r][l].mul_add(dj, acc[l]);
                    }
                }
                nv[r] = acc;
            }
            v = nv;
            m = mn;
            u_del = u_new;
        }
        Ok(())
    }
}

/// `out += sum_j cols[j] coef[idx[j]]`, by blocks of 8 rows with four independent
/// accumulators per block (columns j mod 4), so the FMA chains overlap and stay in
/// registers. `P` must be a multiple of 8. The summation order is fixed: the result is
/// the same on every run and on both code paths.
#[inline(always)]
fn gemv_cols<const P: usize>(cols: &[[f64; P]], idx: &[usize], coef: &[f64], out: &mut [f64; P]) {
    let whole = cols.len() / 4 * 4;
    for b in (0..P).step_by(8) {
        let mut acc = [[0.0f64; 8]; 4];
        for (cc, ii) in cols[..whole]
            .chunks_exact(4)
            .zip(idx[..whole].chunks_exact(4))
        {
            for q in 0..4 {
                let c = coef[ii[q]];
                for l in 0..8 {
                    acc[q][l] = cc[q][b + l].mul_add(c, acc[q][l]);
                }
            }
        }
        for (q, (col, &i)) in cols[whole..].iter().zip(idx[whole..].iter()).enumerate() {
            let c = coef[i];
            for l in 0..8 {
                acc[q][l] = col[b + l].mul_add(c, acc[q][l]);
            }
        }
        for l in 0..8 {
            out[b + l] += (acc[0][l] + acc[1][l]) + (acc[2][l] + acc[3][l]);
        }
    }
}

#[inline(always)]
fn mat6_vec(m: &Mat6, x: &[f64]) -> Lanes {
    let mut y = [0.0; 8];
    for (col, &xc) in m.iter().zip(x.iter()) {
        for r in 0..8 {
            y[r] = col[r].mul_add(xc, y[r]);
        }
    }
    y
}

/// A cascade of second-order sections run on eight lanes at once (transposed direct
/// form II, as `twr_core::filter`).
struct LaneFilter {
    b: Vec<[f64; 3]>,
    a: Vec<[f64; 2]>,
    s0: Vec<Lanes>,
    s1: Vec<Lanes>,
}

impl LaneFilter {
    fn new(sos: &[Sos]) -> Self {
        Self {
            b: sos.iter().map(|s| s.b).collect(),
            a: sos.iter().map(|s| s.a).collect(),
            s0: vec![[0.0; 8]; sos.len()],
            s1: vec![[0.0; 8]; sos.len()],
        }
    }

    #[inline(always)]
    fn process(&mut self, x: &mut Lanes) {
        for sec in 0..self.b.len() {
            let [b0, b1, b2] = self.b[sec];
            let [a1, a2] = self.a[sec];
            let s0 = &mut self.s0[sec];
            let s1 = &mut self.s1[sec];
            for c in 0..8 {
                let v = x[c];
                let y = b0.mul_add(v, s0[c]);
                s0[c] = b1.mul_add(v, (-a1).mul_add(y, s1[c]));
                s1[c] = b2.mul_add(v, -a2 * y);
                x[c] = y;
            }
        }
    }
}

/// The anti-alias cascade on every filtered quantity.
struct AaBank {
    b: Vec<[f64; 3]>,
    a: Vec<[f64; 2]>,
    s0: Vec<[f64; NF]>,
    s1: Vec<[f64; NF]>,
}

impl AaBank {
    fn new(sos: &[Sos]) -> Self {
        Self {
            b: sos.iter().map(|s| s.b).collect(),
            a: sos.iter().map(|s| s.a).collect(),
            s0: vec![[0.0; NF]; sos.len()],
            s1: vec![[0.0; NF]; sos.len()],
        }
    }

    #[inline(always)]
    fn process(&mut self, x: &mut [f64; NF]) {
        for sec in 0..self.b.len() {
            let [b0, b1, b2] = self.b[sec];
            let [a1, a2] = self.a[sec];
            let s0 = &mut self.s0[sec];
            let s1 = &mut self.s1[sec];
            for c in 0..NF {
                let v = x[c];
                let y = b0.mul_add(v, s0[c]);
                s0[c] = b1.mul_add(v, (-a1).mul_add(y, s1[c]));
                s1[c] = b2.mul_add(v, -a2 * y);
                x[c] = y;
            }
        }
    }
}

impl Rig for Cube6Rig {
    fn drive_channels(&self) -> Vec<String> {
        CUBE6_ACTUATORS.iter().map(|s| s.to_string()).collect()
    }

    fn observed_channels(&self) -> Vec<String> {
        self.observed.iter().map(|(n, _)| n.clone()).collect()
    }

    fn play(&mut self, drive: &Signals) -> Result<Signals, RigError> {
        check_drive_channels(&self.drive_channels(), drive)?;
        let fs = drive.fs();
        let fc = self.params.controller_rate_hz;
        if !(fs.is_finite() && fs > 0.0 && fs <= fc / 2.0) {
            return Err(RigError::SampleRate {
                fs,
                reason: format!(
                    "the {fc} Hz controller plays drives sampled at up to {} Hz",
                    fc / 2.0
                ),
            });
        }
        for (i, u) in drive.units().iter().enumerate() {
            if !u.is_empty() && u != "m" {
                return Err(RigError::Other(format!(
                    "drive channel '{}' is in '{u}': the actuator references are in m",
                    CUBE6_ACTUATORS[i]
                )));
            }
        }
        let n = drive.len();
        let (names, units): (Vec<String>, Vec<String>) = self.observed.iter().cloned().unzip();
        if n == 0 {
            return Signals::zeros(fs, names, units, 0).map_err(|e| RigError::Other(e.to_string()));
        }
        let ch: [&[f64]; 6] = std::array::from_fn(|i| drive.channel(i));
        if self.params.stroke_limit {
            for (c, x) in ch.iter().enumerate() {
                if let Some(i) = x.iter().position(|v| v.abs() > self.params.stroke_m) {
                    return Err(RigError::Limit {
                        channel: CUBE6_ACTUATORS[c].to_string(),
                        index: i,
                        value: x[i].abs(),
                        limit: self.params.stroke_m,
                    });
                }
            }
        }
        let ratio = fc / fs;
        let last_tick = ((n - 1) as f64 * ratio).ceil() as usize;
        let inv_ratio = fs / fc;
        let aa_fc = self.params.anti_alias_hz.min(0.4 * fs);
        let aa = butter_lowpass(self.params.anti_alias_order, aa_fc, fc)
            .map_err(|e| RigError::Other(format!("anti-alias filter: {e}")))?;
        // filtered quantities at the drive's time stamps
        let mut res: Vec<Obs> = Vec::with_capacity(n);
        let stream = self.plays;
        self.plays += 1;
        let reference = |k: usize| -> [f64; 6] {
            let q = k as f64 * inv_ratio;
            let j = q as usize;
            if j + 1 >= n {
                std::array::from_fn(|c| ch[c][n - 1])
            } else {
                let f = q - j as f64;
                // plain arithmetic in closures (no mul_add): they may be compiled
                // outside the FMA path
                std::array::from_fn(|c| ch[c][j] + f * (ch[c][j + 1] - ch[c][j]))
            }
        };
        let sink = |k: usize, prev: &Obs, y: &Obs| {
            let kf = k as f64;
            while res.len() < n {
                let pi = res.len() as f64 * ratio;
                if pi > kf {
                    break;
                }
                let f = pi - (kf - 1.0);
                res.push(std::array::from_fn(|c| prev[c] + f * (y[c] - prev[c])));
            }
        };
        self.simulate(last_tick, stream, Some(&aa), reference, sink)
            .map_err(|t| self.trip_error(t, ratio))?;
        while res.len() < n {
            let last = *res.last().unwrap_or(&[0.0; NF]);
            res.push(last);
        }
        Signals::new(fs, names, units, self.assemble(&res, stream))
            .map_err(|e| RigError::Other(e.to_string()))
    }
}

impl Cube6Rig {
    /// The response channels from the filtered quantities: the accelerometers from
    /// `q''` at their points, with their noise (white at the response's rate).
    fn assemble(&self, res: &[Obs], stream: u64) -> Vec<Vec<f64>> {
        let p = &self.params;
        let n = res.len();
        let col = |c: usize| res.iter().map(|o| o[c]).collect::<Vec<f64>>();
        let mut out: Vec<Vec<f64>> = (0..F_QDD).map(col).collect();
        let points = [
            [0.0; 3],
            p.accelerometer_corners_m[0],
            p.accelerometer_corners_m[1],
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(STREAMS_PER_PLAY * stream + 2);
        let acc_noise = if p.noise {
            p.accelerometer_noise_rms_m_per_s2
        } else {
            0.0
        };
        let mut noisy = |mut x: Vec<f64>| {
            if acc_noise > 0.0 {
                for v in x.iter_mut() {
                    let w: f64 = StandardNormal.sample(&mut rng);
                    *v += acc_noise * w;
                }
            }
            x
        };
        for pt in points {
            let pj = point_jacobian(pt);
            for row in pj {
                let x: Vec<f64> = res
                    .iter()
                    .map(|o| (0..6).map(|c| row[c] * o[F_QDD + c]).sum())
                    .collect();
                out.push(noisy(x));
            }
        }
        if p.quarter_car().is_some() {
            for r in 0..4 {
                out.push(noisy(col(F_QC + r)));
            }
        }
        debug_assert!(out.iter().all(|c| c.len() == n));
        out
    }
}
