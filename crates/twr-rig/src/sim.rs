//! The time-domain simulation of the virtual table and its `Rig` interface.

use crate::model::{self, ix, Mat, MatU, Vecx, NX};
use crate::params::{Integrator, RigParamError, RigParams};
use nalgebra::SVector;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::PI;
use twr_core::filter::{butter_highpass, butter_lowpass, sos_response, Sos};
use twr_core::noise::{noise as seeded_noise, NoiseSpec, Shape};
use twr_core::rig::check_drive_channels;
use twr_core::{Rig, RigError, Signals};

/// Drive channel names: the actuator position references, m.
pub const DRIVE_CHANNELS: [&str; 2] = ["a1", "a2"];

/// Observed channel names, in the order of a response.
///
/// - `a1`, `a2`: sensed LVDT positions y = (1 + eps) a + noise, m (what the controller sees);
/// - `a1_true`, `a2_true`: true actuator positions a = z + r theta, m (an external reference);
/// - `spool1`, `spool2`: main-stage spool positions, m;
/// - `dp1`, `dp2`: load pressures F/A, Pa;
/// - `u1`, `u2`: valve commands from the controller (without the dither), V;
/// - `ref_a1`, `ref_a2`: the external pose reference (a Krypton K600-like camera
///   system) at the two actuator points, m: the TRUE positions sampled at
///   `reference_rate_hz`, held between its samples, with their own noise
///   (`reference_noise_rms_m` when `noise` is on), not through the anti-alias filter.
pub const OBSERVED_CHANNELS: [&str; N_OBSERVED] = [
    "a1", "a2", "a1_true", "a2_true", "spool1", "spool2", "dp1", "dp2", "u1", "u2", "ref_a1",
    "ref_a2",
];
/// Units of [`OBSERVED_CHANNELS`].
pub const OBSERVED_UNITS: [&str; N_OBSERVED] =
    ["m", "m", "m", "m", "m", "m", "Pa", "Pa", "V", "V", "m", "m"];
/// Number of quantities simulated per controller sample (the first `NOBS` observed
/// channels; the reference channels are sampled from the true positions).
pub const NOBS: usize = 10;
/// Number of observed channels of a play.
pub const N_OBSERVED: usize = NOBS + 2;

/// Random streams used per play: play k draws ChaCha8 streams `STREAMS_PER_PLAY k + j`
/// of the rig's seed: j = 0 LVDT noise, 1 and 2 the flow noise of valves 1 and 2
/// (through `twr_core::noise::noise`), 3 the reference noise, 4 the play's oil
/// temperature.
pub const STREAMS_PER_PLAY: u64 = 5;

/// The discretised plant for one oil temperature.
#[derive(Debug, Clone)]
struct Plant {
    /// Continuous modal plant (for RK4).
    a_c: Mat,
    b_c: MatU,
    /// Columns of [Phi | Gamma | dither columns] at the controller rate, for a fast
    /// column-wise update.
    cols: Vec<[f64; NX]>,
}

impl Plant {
    fn new(params: &RigParams) -> Plant {
        let disc = model::discretise(params);
        let (a, b) = model::continuous_modal(params);
        let mut cols: Vec<[f64; NX]> = Vec::new();
        for j in 0..NX {
            cols.push(std::array::from_fn(|i| disc.phi[(i, j)]));
        }
        for j in 0..model::NU {
            cols.push(std::array::from_fn(|i| disc.gamma[(i, j)]));
        }
        for c in &disc.dither_cols {
            cols.push(std::array::from_fn(|i| c[i]));
        }
        Plant {
            a_c: model::to_static(&a),
            b_c: model::to_static(&b),
            cols,
        }
    }
}

/// The virtual 2-DOF servo-hydraulic table of MODEL.md, playable as a [`Rig`].
///
/// Each [`Rig::play`] starts from rest (every plant, controller and filter state zero;
/// the drive should therefore start near zero) and simulates the digital controller at
/// `controller_rate_hz` with the plant between samples. The drive is interpolated
/// linearly to the controller rate; the observed channels pass an anti-alias
/// Butterworth low-pass at the controller rate and are resampled (linear interpolation)
/// at the drive's time stamps, so the response has the drive's rate and length.
///
/// Noise (when `params.noise` is on) is seeded: play number `k` of a rig made with
/// `seed` draws from ChaCha8 stream `k` of that seed, so repeated plays differ, as on
/// real hydraulics, while a whole session is reproducible from the seed.
#[derive(Debug, Clone)]
pub struct VirtualRig {
    params: RigParams,
    seed: u64,
    plays: u64,
    use_rk4: bool,
    plant: Plant,
    /// Spectrum of the hydraulic flow noise (the band-pass's |H|^2 as breakpoints).
    hyd_spec: NoiseSpec,
}

/// A true position left the stroke during a play.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StrokeTrip {
    pub actuator: usize,
    pub tick: usize,
    pub value: f64,
}

impl VirtualRig {
    /// Builds the rig (validating the parameters and discretising the plant).
    /// `seed` seeds every noise source.
    pub fn new(params: RigParams, seed: u64) -> Result<VirtualRig, RigParamError> {
        params.validate()?;
        let fc = params.controller_rate_hz;
        let [lo, hi] = params.hydraulic_noise_band_hz;
        let mut hyd_sos = butter_highpass(2, lo, fc).map_err(|e| RigParamError::Invalid {
            source_name: "rig parameters".into(),
            key: "hydraulic_noise_band_hz".into(),
            value: format!("[{lo}, {hi}]"),
            reason: e.to_string(),
        })?;
        hyd_sos.extend(
            butter_lowpass(4, hi, fc).map_err(|e| RigParamError::Invalid {
                source_name: "rig parameters".into(),
                key: "hydraulic_noise_band_hz".into(),
                value: format!("[{lo}, {hi}]"),
                reason: e.to_string(),
            })?,
        );
        // The flow noise has the power spectrum of the Butterworth band-pass (HP 2 + LP 4)
        // applied to white noise, drawn over the whole record by twr_core::noise.
        let f0 = lo / 20.0;
        let f1 = fc / 2.0;
        let npts = 64; // 0.1 decade apart: the band-pass's |H|^2 is smooth
        let points: Vec<(f64, f64)> = (0..npts)
            .map(|i| {
                let f = f0 * (f1 / f0).powf(i as f64 / (npts - 1) as f64);
                (f, sos_response(&hyd_sos, f, fc).norm_sqr().max(1e-300))
            })
            .collect();
        let hyd_spec = NoiseSpec {
            shape: Shape::Asd(points),
            f_lo: f0,
            f_hi: f1,
            rms: 1.0,
            taper_s: 0.0,
        };
        let use_rk4 = params.is_nonlinear() || params.integrator == Integrator::Rk4;
        Ok(VirtualRig {
            plant: Plant::new(&params),
            seed,
            plays: 0,
            use_rk4,
            hyd_spec,
            params,
        })
    }

    /// A rig from a preset name (see [`RigParams::preset`]).
    pub fn preset(name: &str, seed: u64) -> Result<VirtualRig, RigParamError> {
        VirtualRig::new(RigParams::preset(name)?, seed)
    }

    /// The parameters.
    pub fn params(&self) -> &RigParams {
        &self.params
    }

    /// The noise seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Number of plays so far (the noise stream the next play draws from).
    pub fn plays(&self) -> u64 {
        self.plays
    }

    /// Sets the number of the next play (to resume a session's noise sequence).
    pub fn set_plays(&mut self, plays: u64) {
        self.plays = plays;
    }

    /// Simulates `ticks + 1` controller samples (0..=ticks) from rest.
    ///
    /// `reference(k)` gives the actuator references at controller sample `k`;
    /// `sink(k, obs)` receives the observed quantities at sample `k` in the order of
    /// [`OBSERVED_CHANNELS`] (unfiltered).
    pub(crate) fn simulate<R, S>(
        &self,
        ticks: usize,
        stream: u64,
        reference: R,
        sink: S,
    ) -> Result<(), StrokeTrip>
    where
        R: FnMut(usize) -> [f64; 2],
        S: FnMut(usize, &[f64; NOBS]),
    {
        // The same code compiled with 4-wide AVX vectors where the CPU has them. AVX
        // (without FMA, which is not enabled) rounds exactly like SSE2, so both paths
        // give bit-identical results.
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx") {
                // SAFETY: the CPU supports AVX, checked just above.
                return unsafe { self.simulate_avx(ticks, stream, reference, sink) };
            }
        }
        self.simulate_impl(ticks, stream, reference, sink)
    }

    /// # Safety
    /// The CPU must support AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn simulate_avx<R, S>(
        &self,
        ticks: usize,
        stream: u64,
        reference: R,
        sink: S,
    ) -> Result<(), StrokeTrip>
    where
        R: FnMut(usize) -> [f64; 2],
        S: FnMut(usize, &[f64; NOBS]),
    {
        self.simulate_impl(ticks, stream, reference, sink)
    }

    #[inline(always)]
    fn simulate_impl<R, S>(
        &self,
        ticks: usize,
        stream: u64,
        mut reference: R,
        mut sink: S,
    ) -> Result<(), StrokeTrip>
    where
        R: FnMut(usize) -> [f64; 2],
        S: FnMut(usize, &[f64; NOBS]),
    {
        let p = &self.params;
        // the oil temperature of this play (run-to-run variation when noise is on)
        let noise_on = p.noise;
        let mut t_play = p.oil_temperature_c;
        if noise_on && p.oil_temperature_band_c > 0.0 {
            let mut trng = ChaCha8Rng::seed_from_u64(self.seed);
            trng.set_stream(STREAMS_PER_PLAY * stream + 4);
            t_play += p.oil_temperature_band_c * trng.random_range(-1.0..=1.0);
        }
        let varied;
        let plant = if t_play != p.oil_temperature_c {
            let mut q = p.clone();
            q.oil_temperature_c = t_play;
            varied = Plant::new(&q);
            &varied
        } else {
            &self.plant
        };
        let tc = p.controller_dt();
        let r = p.arms();
        let g = [
            p.lvdt_gain[0] * (1.0 + p.lvdt_eps[0]),
            p.lvdt_gain[1] * (1.0 + p.lvdt_eps[1]),
        ];
        let y0 = [
            p.lvdt_gain[0] * p.lvdt_zero_m[0] + p.lvdt_offset_m[0],
            p.lvdt_gain[1] * p.lvdt_zero_m[1] + p.lvdt_offset_m[1],
        ];
        let inv_area = 1.0 / p.piston_area_m2;
        let kdp = p.delta_p_feedback_v_per_pa;
        let kff = p.velocity_ff_v_per_m_s / tc;
        let gains = [p.pid_z, p.pid_pitch];
        let dd = gains.map(|g| g.kd / (g.derivative_filter_s + tc));
        let dk = gains.map(|g| g.derivative_filter_s / (g.derivative_filter_s + tc));
        let kit = gains.map(|g| g.ki * tc);
        let kp = gains.map(|g| g.kp);
        let stroke = if p.stroke_limit {
            p.stroke_m
        } else {
            f64::INFINITY
        };

        // noise
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        rng.set_stream(STREAMS_PER_PLAY * stream);
        let lvdt_rms = p.lvdt_noise_rms_m;
        let (hyd1, hyd2) = if noise_on {
            // validated: the cleanliness code parses
            let factor = p.hydraulic_noise_factor(t_play).unwrap_or(1.0);
            let spec = NoiseSpec {
                rms: p.hydraulic_noise_flow_rms_m3_per_s * factor,
                ..self.hyd_spec.clone()
            };
            let fc = p.controller_rate_hz;
            let s0 = STREAMS_PER_PLAY * stream;
            // drawn at a fast FFT length and cut to the record (stationary noise)
            let len = next_fast_len(ticks + 1);
            let mut q1 = seeded_noise(len, fc, &spec, self.seed, s0 + 1);
            let mut q2 = seeded_noise(len, fc, &spec, self.seed, s0 + 2);
            q1.truncate(ticks + 1);
            q2.truncate(ticks + 1);
            (q1, q2)
        } else {
            (Vec::new(), Vec::new())
        };

        // dither phasor, advanced once per plant step
        let nsub = p.plant_steps_per_sample;
        let hstep = p.plant_dt();
        let damp = p.dither_amplitude_v();
        let (sd, cd) = (2.0 * PI * p.dither_freq_hz * hstep).sin_cos();
        let (mut ds, mut dc) = (0.0f64, 1.0f64);

        let mut x = Vecx::zeros();
        let mut u_del = [0.0f64; 2]; // modal commands applied during this sample
        let mut integ = [0.0f64; 2];
        let mut dstate = [0.0f64; 2];
        let mut e_prev = [0.0f64; 2];
        let mut ref_prev: Option<[f64; 2]> = None;
        let mut obs = [0.0f64; NOBS];

        for k in 0..=ticks {
            let rf = reference(k);
            let mref = [0.5 * (rf[0] + rf[1]), 0.5 * (rf[0] - rf[1])];
            let rp = ref_prev.unwrap_or(mref);
            ref_prev = Some(mref);
            // sensors
            let a1 = x[ix::Z] + r[0] * x[ix::TH];
            let a2 = x[ix::Z] + r[1] * x[ix::TH];
            if a1.abs() > stroke || a2.abs() > stroke {
                let (actuator, value) = if a1.abs() > stroke { (0, a1) } else { (1, a2) };
                return Err(StrokeTrip {
                    actuator,
                    tick: k,
                    value,
                });
            }
            let (mut n1, mut n2, mut q1, mut q2) = (0.0, 0.0, 0.0, 0.0);
            if noise_on {
                let w: [f64; 2] = [
                    StandardNormal.sample(&mut rng),
                    StandardNormal.sample(&mut rng),
                ];
                n1 = lvdt_rms * w[0];
                n2 = lvdt_rms * w[1];
                q1 = hyd1[k];
                q2 = hyd2[k];
            }
            let y1 = g[0] * a1 + y0[0] + p.lvdt_gain[0] * n1;
            let y2 = g[1] * a2 + y0[1] + p.lvdt_gain[1] * n2;
            let sensed = [0.5 * (y1 + y2), 0.5 * (y1 - y2)];
            obs[0] = y1;
            obs[1] = y2;
            obs[2] = a1;
            obs[3] = a2;
            obs[4] = x[ix::XSS] + x[ix::XSD];
            obs[5] = x[ix::XSS] - x[ix::XSD];
            obs[6] = (x[ix::FS] + x[ix::FD]) * inv_area;
            obs[7] = (x[ix::FS] - x[ix::FD]) * inv_area;
            obs[8] = u_del[0] + u_del[1];
            obs[9] = u_del[0] - u_del[1];
            sink(k, &obs);
            // controller: modal PID, output applied from the next sample on
            let fmod = [x[ix::FS] * inv_area, x[ix::FD] * inv_area];
            let mut u_new = [0.0; 2];
            for m in 0..2 {
                let e = mref[m] - sensed[m];
                integ[m] += kit[m] * e;
                dstate[m] = dk[m] * dstate[m] + dd[m] * (e - e_prev[m]);
                e_prev[m] = e;
                u_new[m] =
                    kp[m] * e + integ[m] + dstate[m] + kff * (mref[m] - rp[m]) - kdp * fmod[m];
            }
            // plant over one controller sample with u_del held
            let qs = 0.5 * (q1 + q2);
            let qd = 0.5 * (q1 - q2);
            if self.use_rk4 {
                for _ in 0..nsub {
                    let w = SVector::<f64, 4>::new(u_del[0] + damp * ds, u_del[1], qs, qd);
                    rk4_step(p, plant, &mut x, &w, hstep);
                    let s2 = ds * cd + dc * sd;
                    dc = dc * cd - ds * sd;
                    ds = s2;
                }
            } else {
                // x <- Phi x + Gamma w + sum_j dither_j d_j, column by column
                let mut xn = [0.0f64; NX];
                let w = [u_del[0], u_del[1], qs, qd];
                let (phi_cols, rest) = plant.cols.split_at(NX);
                let (gam_cols, dith_cols) = rest.split_at(model::NU);
                for (col, &c) in phi_cols.iter().zip(x.iter()) {
                    axpy(&mut xn, col, c);
                }
                // the flow-noise columns only when noise is on (they would add zeros)
                let nw = if noise_on { model::NU } else { 2 };
                for (col, &c) in gam_cols[..nw].iter().zip(w.iter()) {
                    axpy(&mut xn, col, c);
                }
                if damp != 0.0 {
                    for col in dith_cols {
                        axpy(&mut xn, col, damp * ds);
                        let s2 = ds * cd + dc * sd;
                        dc = dc * cd - ds * sd;
                        ds = s2;
                    }
                }
                x = Vecx::from(xn);
            }
            u_del = u_new;
        }
        Ok(())
    }

    /// Runs the controller on references given at every controller sample (`refs[k]`,
    /// actuator references in m) and returns the unfiltered observed quantities at the
    /// controller rate, one `[f64; NOBS]` per sample (order of [`OBSERVED_CHANNELS`]).
    /// Uses (and advances) the noise stream like a play.
    pub fn run_at_controller_rate(
        &mut self,
        refs: &[[f64; 2]],
    ) -> Result<Vec<[f64; NOBS]>, RigError> {
        if refs.is_empty() {
            return Ok(Vec::new());
        }
        let stream = self.plays;
        self.plays += 1;
        let mut out = Vec::with_capacity(refs.len());
        self.simulate(refs.len() - 1, stream, |k| refs[k], |_, o| out.push(*o))
            .map_err(|t| self.trip_error(t, self.params.controller_rate_hz, 1.0))?;
        Ok(out)
    }

    fn trip_error(&self, t: StrokeTrip, fs: f64, ratio: f64) -> RigError {
        let _ = fs;
        RigError::Limit {
            channel: OBSERVED_CHANNELS[2 + t.actuator].to_string(),
            index: (t.tick as f64 / ratio).floor() as usize,
            value: t.value.abs(),
            limit: self.params.stroke_m,
        }
    }
}

fn deriv(p: &RigParams, plant: &Plant, x: &Vecx, w: &SVector<f64, 4>) -> Vecx {
    let mut dx = plant.a_c * x + plant.b_c * w;
    if p.is_nonlinear() {
        let kq = p.spool_flow_gain_m2_per_s;
        let kh_a = p.hydraulic_stiffness() / p.piston_area_m2;
        let mut corr = [0.0; 2];
        for (i, c) in corr.iter_mut().enumerate() {
            let sgn = if i == 0 { 1.0 } else { -1.0 };
            let xs = x[ix::XSS] + sgn * x[ix::XSD];
            let pl = (x[ix::FS] + sgn * x[ix::FD]) / p.piston_area_m2;
            let q_lin = kq * xs;
            let mut q = q_lin;
            if p.flow_limit_m3_per_s > 0.0 {
                q = q.clamp(-p.flow_limit_m3_per_s, p.flow_limit_m3_per_s);
            }
            if p.orifice_nonlinearity {
                let s = if xs >= 0.0 { 1.0 } else { -1.0 };
                q *= (1.0 - s * pl / p.supply_pressure_pa).max(0.0).sqrt();
            }
            *c = kh_a * (q - q_lin);
        }
        dx[ix::FS] += 0.5 * (corr[0] + corr[1]);
        dx[ix::FD] += 0.5 * (corr[0] - corr[1]);
    }
    dx
}

fn rk4_step(p: &RigParams, plant: &Plant, x: &mut Vecx, w: &SVector<f64, 4>, h: f64) {
    let n = p.rk4_substeps;
    let hs = h / n as f64;
    for _ in 0..n {
        let k1 = deriv(p, plant, x, w);
        let k2 = deriv(p, plant, &(*x + k1 * (hs / 2.0)), w);
        let k3 = deriv(p, plant, &(*x + k2 * (hs / 2.0)), w);
        let k4 = deriv(p, plant, &(*x + k3 * hs), w);
        *x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (hs / 6.0);
    }
}

/// The smallest 2^a 3^b 5^c >= n (a fast FFT length).
fn next_fast_len(n: usize) -> usize {
    let mut best = n.next_power_of_two();
    let mut p5 = 1usize;
    while p5 < best {
        let mut p35 = p5;
        while p35 < best {
            let mut v = p35;
            while v < n {
                v *= 2;
            }
            best = best.min(v);
            p35 *= 3;
        }
        p5 *= 5;
    }
    best
}

#[inline(always)]
fn axpy(y: &mut [f64; NX], col: &[f64; NX], c: f64) {
    for i in 0..NX {
        y[i] += col[i] * c;
    }
}

/// Anti-alias filter bank: the same cascade on every observed channel.
struct AaBank {
    b: Vec<[f64; 3]>,
    a: Vec<[f64; 2]>,
    s0: Vec<[f64; NOBS]>,
    s1: Vec<[f64; NOBS]>,
}

impl AaBank {
    fn new(sos: &[Sos]) -> Self {
        Self {
            b: sos.iter().map(|s| s.b).collect(),
            a: sos.iter().map(|s| s.a).collect(),
            s0: vec![[0.0; NOBS]; sos.len()],
            s1: vec![[0.0; NOBS]; sos.len()],
        }
    }

    #[inline(always)]
    fn process(&mut self, x: &mut [f64; NOBS]) {
        for sec in 0..self.b.len() {
            let [b0, b1, b2] = self.b[sec];
            let [a1, a2] = self.a[sec];
            let s0 = &mut self.s0[sec];
            let s1 = &mut self.s1[sec];
            for c in 0..NOBS {
                let v = x[c];
                let y = b0 * v + s0[c];
                s0[c] = b1 * v - a1 * y + s1[c];
                s1[c] = b2 * v - a2 * y;
                x[c] = y;
            }
        }
    }
}

impl Rig for VirtualRig {
    fn drive_channels(&self) -> Vec<String> {
        DRIVE_CHANNELS.iter().map(|s| s.to_string()).collect()
    }

    fn observed_channels(&self) -> Vec<String> {
        OBSERVED_CHANNELS.iter().map(|s| s.to_string()).collect()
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
        let n = drive.len();
        let names: Vec<String> = self.observed_channels();
        let units: Vec<String> = OBSERVED_UNITS.iter().map(|s| s.to_string()).collect();
        if n == 0 {
            return Signals::zeros(fs, names, units, 0).map_err(|e| RigError::Other(e.to_string()));
        }
        let d1 = drive.channel(0);
        let d2 = drive.channel(1);
        if self.params.stroke_limit {
            for (c, ch) in [d1, d2].iter().enumerate() {
                if let Some(i) = ch.iter().position(|v| v.abs() > self.params.stroke_m) {
                    return Err(RigError::Limit {
                        channel: DRIVE_CHANNELS[c].to_string(),
                        index: i,
                        value: ch[i].abs(),
                        limit: self.params.stroke_m,
                    });
                }
            }
        }
        let ratio = fc / fs; // controller samples per drive sample
        let last_tick = ((n - 1) as f64 * ratio).ceil() as usize;
        let inv_ratio = fs / fc;
        let aa_fc = self.params.anti_alias_hz.min(0.4 * fs);
        let aa = butter_lowpass(self.params.anti_alias_order, aa_fc, fc)
            .map_err(|e| RigError::Other(format!("anti-alias filter: {e}")))?;
        let mut bank = AaBank::new(&aa);
        let mut out: Vec<Vec<f64>> = (0..N_OBSERVED).map(|_| Vec::with_capacity(n)).collect();
        let mut prev = [0.0f64; NOBS];
        let mut next_i = 0usize;
        let stream = self.plays;
        self.plays += 1;
        // the external reference: true positions sampled every 1/reference_rate_hz
        let ref_ratio = self.params.reference_rate_hz / fc;
        let ref_noise = if self.params.noise {
            self.params.reference_noise_rms_m
        } else {
            0.0
        };
        let mut ref_rng = ChaCha8Rng::seed_from_u64(self.seed);
        ref_rng.set_stream(STREAMS_PER_PLAY * stream + 3);
        let mut ref_sample: Option<u64> = None;
        let mut ref_held = [0.0f64; 2];
        let reference = |k: usize| -> [f64; 2] {
            let q = k as f64 * inv_ratio;
            let j = q as usize; // q >= 0: truncation is floor (and avoids a libm call)
            if j + 1 >= n {
                [d1[n - 1], d2[n - 1]]
            } else {
                let f = q - j as f64;
                [
                    d1[j] + f * (d1[j + 1] - d1[j]),
                    d2[j] + f * (d2[j + 1] - d2[j]),
                ]
            }
        };
        let sink = |k: usize, o: &[f64; NOBS]| {
            let j = (k as f64 * ref_ratio + 1e-9).floor() as u64;
            if ref_sample != Some(j) {
                ref_sample = Some(j);
                for (c, held) in ref_held.iter_mut().enumerate() {
                    let w: f64 = if ref_noise > 0.0 {
                        StandardNormal.sample(&mut ref_rng)
                    } else {
                        0.0
                    };
                    *held = o[2 + c] + ref_noise * w;
                }
            }
            let mut y = *o;
            bank.process(&mut y);
            if k == 0 {
                prev = y;
            }
            let kf = k as f64;
            while next_i < n {
                let pi = next_i as f64 * ratio;
                if pi > kf {
                    break;
                }
                let f = pi - (kf - 1.0);
                for c in 0..NOBS {
                    out[c].push(prev[c] + f * (y[c] - prev[c]));
                }
                out[NOBS].push(ref_held[0]);
                out[NOBS + 1].push(ref_held[1]);
                next_i += 1;
            }
            prev = y;
        };
        self.simulate(last_tick, stream, reference, sink)
            .map_err(|t| self.trip_error(t, fs, ratio))?;
        for ch in out.iter_mut() {
            while ch.len() < n {
                let last = *ch.last().unwrap_or(&0.0);
                ch.push(last);
            }
        }
        Signals::new(fs, names, units, out).map_err(|e| RigError::Other(e.to_string()))
    }
}
