//! The time-domain simulation of the virtual table and its `Rig` interface.

use crate::shared::acquisition::{
    anti_alias, check_drive_rate, check_drive_stroke, check_drive_units, empty_response,
    interpolate, lerp, padded_response, stroke_bound, Resampler, SosBank, Timing,
};
use crate::shared::controller::{DiscretePid, Dither, Lvdts, PidGains, PidState};
use crate::shared::hydraulics::flow_noise_band;
use crate::shared::streams::{self, MAX_PLAY};
use crate::table::model::{ix, Vecx};
use crate::table::params::{RigParamError, RigParams};
use crate::table::plant::{Plant, Stepper, Stepping};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use twr_core::filter::sos_response;
use twr_core::noise::{NoiseGenerator, NoiseSpec, Shape};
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

/// Record lengths whose flow-noise generators a rig keeps (a TWR session alternates
/// between an identification record and the target's length).
const NOISE_CACHE: usize = 3;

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
/// `seed` draws from ChaCha8 streams `STREAMS_PER_PLAY k + j` of that seed, so
/// repeated plays differ, as on real hydraulics, while a whole session is reproducible
/// from the seed. The flow-noise generators (FFT plans, spectral gains) are made once
/// per record length and kept by the rig.
///
/// A play whose true positions become non-finite or grow beyond 100 x the larger of
/// the stroke and the drive's peak stops with a [`RigError`] saying that the rig's
/// closed loop diverged, when, and that its gains may be unstable.
#[derive(Debug, Clone)]
pub struct VirtualRig {
    params: RigParams,
    seed: u64,
    plays: u64,
    stepper: Stepper,
    plant: Plant,
    /// Spectrum of the hydraulic flow noise (the band-pass's |H|^2 as breakpoints).
    hyd_spec: NoiseSpec,
    /// Flow-noise generators by record length, one per valve (so the two draw at
    /// once), most recently used last.
    noise_gens: Vec<[NoiseGenerator; 2]>,
    /// The flow noise of the current play, valves 1 and 2 (kept to reuse the memory).
    flow_noise_bufs: [Vec<f64>; 2],
    /// The LVDTs' standard normal draws of the current play, actuator 1 and 2
    /// interleaved per controller sample (the order the loop once drew them in).
    lvdt_noise_buf: Vec<f64>,
}

/// Why a simulation stopped early.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Trip {
    /// A true position left the stroke (with `stroke_limit` on).
    Stroke {
        actuator: usize,
        tick: usize,
        value: f64,
    },
    /// A true position became non-finite or exceeded the divergence bound.
    Diverged {
        actuator: usize,
        tick: usize,
        value: f64,
        bound: f64,
    },
}

/// Where a drive's references come from, one controller sample at a time.
pub(crate) trait References {
    /// Actuator references at controller sample `k`, m.
    fn at(&mut self, k: usize) -> [f64; 2];
}

/// Where the observed quantities of each controller sample go.
pub(crate) trait Observer {
    /// The observed quantities at controller sample `k` (order of
    /// [`OBSERVED_CHANNELS`], unfiltered).
    fn take(&mut self, k: usize, obs: &[f64; NOBS]);
}

/// The spectrum of the hydraulic flow noise: the power spectrum of the Butterworth
/// band-pass (HP 2 + LP 4) applied to white noise, as breakpoints 0.1 decade apart
/// (the band-pass's |H|^2 is smooth), for `twr_core::noise` to draw over a record.
fn flow_noise_spectrum(p: &RigParams) -> Result<NoiseSpec, RigParamError> {
    let fc = p.controller_rate_hz;
    let hyd_sos = flow_noise_band(p.hydraulic_noise_band_hz, fc)
        .map_err(|r| RigParamError::refused(r, "rig parameters"))?;
    let f0 = p.hydraulic_noise_band_hz[0] / 20.0;
    let f1 = fc / 2.0;
    let npts = 64;
    let points: Vec<(f64, f64)> = (0..npts)
        .map(|i| {
            let f = f0 * (f1 / f0).powf(i as f64 / (npts - 1) as f64);
            (f, sos_response(&hyd_sos, f, fc).norm_sqr().max(1e-300))
        })
        .collect();
    Ok(NoiseSpec {
        shape: Shape::Asd(points),
        f_lo: f0,
        f_hi: f1,
        rms: 1.0,
        taper_s: 0.0,
    })
}

impl VirtualRig {
    /// Builds the rig (validating the parameters and discretising the plant).
    /// `seed` seeds every noise source.
    pub fn new(params: RigParams, seed: u64) -> Result<VirtualRig, RigParamError> {
        params.validate()?;
        Ok(VirtualRig {
            hyd_spec: flow_noise_spectrum(&params)?,
            stepper: Stepper::of(&params),
            plant: Plant::new(&params),
            seed,
            plays: 0,
            noise_gens: Vec::new(),
            flow_noise_bufs: [Vec::new(), Vec::new()],
            lvdt_noise_buf: Vec::new(),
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

    /// Sets the number of the next play (to resume a session's noise sequence); at most
    /// [`MAX_PLAY`].
    pub fn set_plays(&mut self, plays: u64) {
        debug_assert!(plays <= MAX_PLAY, "play {plays} beyond MAX_PLAY");
        self.plays = plays;
    }

    /// The oil temperature of play `stream`, degC: the rig's, or drawn uniformly in
    /// its band (run-to-run variation) when the noise is on and the band is not zero.
    fn play_temperature(&self, stream: u64) -> f64 {
        let p = &self.params;
        let mut t_play = p.oil_temperature_c;
        if p.noise && p.oil_temperature_band_c > 0.0 {
            let mut trng = streams::stream(self.seed, STREAMS_PER_PLAY * stream + 4);
            t_play += p.oil_temperature_band_c * trng.random_range(-1.0..=1.0);
        }
        t_play
    }

    /// Draws the noise of play `stream` over `samples` controller samples: the two
    /// valves' flow noise, m^3/s, into `flow_noise_bufs` (drawn at a fast FFT length
    /// and cut to the record: stationary noise, from the generators this rig keeps for
    /// that length), and the LVDTs' standard normal draws into `lvdt_noise_buf`.
    ///
    /// The three are independent streams, so they are drawn in parallel (`rayon::join`:
    /// inside a busy pool, such as a study's, the same thread runs them in turn). Each
    /// stream's values do not depend on the order, so the play is bit-identical on any
    /// number of threads.
    fn draw_noise(&mut self, samples: usize, stream: u64, t_play: f64) {
        let p = &self.params;
        // validated: the cleanliness code parses
        let factor = p.hydraulic_noise_factor(t_play).unwrap_or(1.0);
        let rms = p.hydraulic_noise_flow_rms_m3_per_s * factor;
        let len = next_fast_len(samples);
        let [g1, g2] = generators(
            &mut self.noise_gens,
            len,
            p.controller_rate_hz,
            &self.hyd_spec,
        );
        let seed = self.seed;
        let s0 = STREAMS_PER_PLAY * stream;
        let [q1, q2] = &mut self.flow_noise_bufs;
        let lvdt = &mut self.lvdt_noise_buf;
        let flow = |g: &mut NoiseGenerator, j: u64, q: &mut Vec<f64>| {
            g.draw_into(seed, s0 + 1 + j, rms, q);
            q.truncate(samples);
        };
        rayon::join(
            || flow(g1, 0, q1),
            || rayon::join(|| flow(g2, 1, q2), || lvdt_normals(seed, s0, samples, lvdt)),
        );
    }

    /// Simulates `ticks + 1` controller samples (0..=ticks) from rest as play number
    /// `stream`, with the references of `reference` and every sample's observed
    /// quantities given to `observer`. `divergence_bound` (m) is the largest true
    /// position a play may reach before it counts as diverged.
    pub(crate) fn simulate<R: References, O: Observer>(
        &mut self,
        ticks: usize,
        stream: u64,
        divergence_bound: f64,
        reference: &mut R,
        observer: &mut O,
    ) -> Result<(), Trip> {
        let t_play = self.play_temperature(stream);
        if self.params.noise {
            self.draw_noise(ticks + 1, stream, t_play);
        }
        let varied;
        let plant = if t_play != self.params.oil_temperature_c {
            let mut q = self.params.clone();
            q.oil_temperature_c = t_play;
            varied = Plant::new(&q);
            &varied
        } else {
            &self.plant
        };
        let run = Run {
            rig: self,
            stepping: Stepping::new(&self.params, plant, self.stepper),
            hyd: self.params.noise.then_some(&self.flow_noise_bufs),
            lvdt: &self.lvdt_noise_buf,
            divergence_bound,
        };
        // The same code compiled with 4-wide AVX vectors where the CPU has them. AVX
        // (without FMA, which is not enabled) rounds exactly like SSE2, so both paths
        // give bit-identical results.
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx") {
                // SAFETY: the CPU supports AVX, checked just above.
                return unsafe { run.simulate_avx(ticks, reference, observer) };
            }
        }
        run.simulate_impl(ticks, reference, observer)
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
        let peak = refs.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
        let bound = self.divergence_bound(peak);
        let mut source = SampleRefs(refs);
        let mut sink = Collect(Vec::with_capacity(refs.len()));
        let fc = self.params.controller_rate_hz;
        self.simulate(refs.len() - 1, stream, bound, &mut source, &mut sink)
            .map_err(|t| self.trip_error(t, fc, 1.0))?;
        Ok(sink.0)
    }

    /// The true position beyond which a play counts as diverged: 100 x the larger of
    /// the stroke and the drive's peak `drive_peak_m` (a table that follows its drive
    /// never gets there; an unstable loop grows exponentially and does at once).
    fn divergence_bound(&self, drive_peak_m: f64) -> f64 {
        100.0 * self.params.stroke_m.max(drive_peak_m)
    }

    /// The error of a trip at controller sample `tick`; `ratio` controller samples per
    /// drive sample at the drive's rate `fs`.
    fn trip_error(&self, t: Trip, fs: f64, ratio: f64) -> RigError {
        match t {
            Trip::Stroke {
                actuator,
                tick,
                value,
            } => RigError::Limit {
                channel: OBSERVED_CHANNELS[2 + actuator].to_string(),
                index: (tick as f64 / ratio).floor() as usize,
                value: value.abs(),
                limit: self.params.stroke_m,
            },
            Trip::Diverged {
                actuator,
                tick,
                value,
                bound,
            } => {
                let t_s = tick as f64 / self.params.controller_rate_hz;
                let what = if value.is_finite() {
                    format!(
                        "reached {value:.3e} m, beyond {bound:.3e} m (100 x the larger of the \
                         stroke and the drive's peak)"
                    )
                } else {
                    format!("became {value}")
                };
                let p = &self.params;
                let gains = |g: &PidGains| format!("kp {} ki {} kd {}", g.kp, g.ki, g.kd);
                RigError::Other(format!(
                    "the rig's closed loop diverged at t = {t_s:.4} s (sample {} at {fs} Hz): \
                     the true position {} {what}; the controller gains may be unstable \
                     (pid_z {}, pid_pitch {}): `twr rig info` shows the closed-loop poles",
                    (tick as f64 / ratio).floor() as usize,
                    OBSERVED_CHANNELS[2 + actuator],
                    gains(&p.pid_z),
                    gains(&p.pid_pitch),
                ))
            }
        }
    }

    /// The acquisition of a play of `n` drive samples at `fs` (play `stream`): the
    /// anti-alias filter, the resampling at the drive's time stamps and the external
    /// reference with its noise stream.
    fn acquisition(&self, n: usize, fs: f64, stream: u64) -> Result<Acquisition, RigError> {
        let p = &self.params;
        let fc = p.controller_rate_hz;
        let aa = anti_alias(p.anti_alias_order, p.anti_alias_hz, fs, fc)?;
        Ok(Acquisition {
            bank: SosBank::new(&aa),
            out: (0..N_OBSERVED).map(|_| Vec::with_capacity(n)).collect(),
            prev: [0.0; NOBS],
            resampler: Resampler::new(n, fc / fs),
            // the external reference: true positions sampled every 1/reference_rate_hz
            ref_ratio: p.reference_rate_hz / fc,
            ref_noise: if p.noise {
                p.reference_noise_rms_m
            } else {
                0.0
            },
            ref_rng: streams::stream(self.seed, STREAMS_PER_PLAY * stream + 3),
            ref_sample: None,
            ref_held: [0.0; 2],
        })
    }
}

/// The two flow-noise generators of records `len` long in `cache`, made once per
/// length (at most [`NOISE_CACHE`] lengths kept, the least recently used dropped) for
/// the spectrum `spec` at the controller rate `fc`.
fn generators<'a>(
    cache: &'a mut Vec<[NoiseGenerator; 2]>,
    len: usize,
    fc: f64,
    spec: &NoiseSpec,
) -> &'a mut [NoiseGenerator; 2] {
    match cache.iter().position(|g| g[0].len() == len) {
        Some(i) => {
            let g = cache.remove(i);
            cache.push(g);
        }
        None => {
            if cache.len() == NOISE_CACHE {
                cache.remove(0);
            }
            let g = NoiseGenerator::new(len, fc, spec);
            cache.push([g.clone(), g]);
        }
    }
    cache.last_mut().expect("a generator was just put in place")
}

/// Standard normal draws for the two LVDTs over `samples` controller samples, into
/// `out` (cleared first): stream `stream` of `seed`, two per sample.
fn lvdt_normals(seed: u64, stream: u64, samples: usize, out: &mut Vec<f64>) {
    let mut rng = streams::stream(seed, stream);
    out.clear();
    out.extend((0..2 * samples).map(|_| streams::normal(&mut rng)));
}

/// One play's inputs, shared by the SSE2 and the AVX compilation of the loop.
struct Run<'a> {
    rig: &'a VirtualRig,
    stepping: Stepping<'a>,
    hyd: Option<&'a [Vec<f64>; 2]>,
    /// The LVDTs' standard normal draws (two per controller sample; read when the
    /// noise is on).
    lvdt: &'a [f64],
    divergence_bound: f64,
}

/// The constants of the controller loop and its sensors, computed once per play.
#[derive(Debug, Clone, Copy)]
struct Controller {
    /// Arms of the two actuators about the CG, m.
    arms: [f64; 2],
    lvdts: Lvdts<2>,
    /// LVDT noise, m rms.
    lvdt_rms: f64,
    /// 1 / piston area, 1/m^2.
    inv_area: f64,
    /// Delta-P feedback, V/Pa.
    kdp: f64,
    /// Velocity feed-forward per controller sample, V/m.
    kff: f64,
    /// The Z and pitch PIDs.
    pids: [DiscretePid; 2],
    /// The stroke a true position must stay inside (infinite without the limit), m.
    stroke: f64,
    /// The divergence bound, m.
    bound: f64,
}

/// The state of a play: the plant, the command in the delay line, the PIDs, the
/// previous references and the dither.
#[derive(Debug, Clone, Copy)]
struct LoopState {
    x: Vecx,
    /// Modal commands applied during this sample.
    u_del: [f64; 2],
    pid: [PidState; 2],
    ref_prev: Option<[f64; 2]>,
    /// The flow correction of the previous plant step (flow-corrected path).
    c_prev: [f64; 2],
    dither: Dither,
}

impl Controller {
    #[inline(always)]
    fn new(p: &RigParams, divergence_bound: f64) -> Controller {
        let tc = p.controller_dt();
        Controller {
            arms: p.arms(),
            lvdts: Lvdts::new(&p.lvdt_gain, &p.lvdt_eps, &p.lvdt_zero_m, &p.lvdt_offset_m),
            lvdt_rms: p.lvdt_noise_rms_m,
            inv_area: 1.0 / p.piston_area_m2,
            kdp: p.delta_p_feedback_v_per_pa,
            kff: p.velocity_ff_v_per_m_s / tc,
            pids: [
                DiscretePid::new(&p.pid_z, tc),
                DiscretePid::new(&p.pid_pitch, tc),
            ],
            stroke: stroke_bound(p.stroke_limit, p.stroke_m),
            bound: divergence_bound,
        }
    }

    /// The true actuator positions a = z + r theta, m, refused when one left the
    /// stroke or diverged.
    #[inline(always)]
    fn positions(&self, x: &Vecx, k: usize) -> Result<[f64; 2], Trip> {
        let (r, stroke, bound) = (self.arms, self.stroke, self.bound);
        let a1 = x[ix::Z] + r[0] * x[ix::TH];
        let a2 = x[ix::Z] + r[1] * x[ix::TH];
        if a1.abs() > stroke || a2.abs() > stroke {
            let (actuator, value) = if a1.abs() > stroke { (0, a1) } else { (1, a2) };
            return Err(Trip::Stroke {
                actuator,
                tick: k,
                value,
            });
        }
        // written so that NaN fails the test too
        if !(a1.abs() <= bound && a2.abs() <= bound) {
            let (actuator, value) = if a1.abs() <= bound { (1, a2) } else { (0, a1) };
            return Err(Trip::Diverged {
                actuator,
                tick: k,
                value,
                bound,
            });
        }
        Ok([a1, a2])
    }

    /// The observed quantities of the sample (order of [`OBSERVED_CHANNELS`]) from the
    /// true positions `a` and the LVDTs' noise draws `n` (standard normal).
    #[inline(always)]
    fn observe(&self, st: &LoopState, a: [f64; 2], n: [f64; 2], obs: &mut [f64; NOBS]) {
        let x = &st.x;
        let (n1, n2) = (self.lvdt_rms * n[0], self.lvdt_rms * n[1]);
        obs[0] = self.lvdts.read(0, a[0], n1);
        obs[1] = self.lvdts.read(1, a[1], n2);
        obs[2] = a[0];
        obs[3] = a[1];
        obs[4] = x[ix::XSS] + x[ix::XSD];
        obs[5] = x[ix::XSS] - x[ix::XSD];
        obs[6] = (x[ix::FS] + x[ix::FD]) * self.inv_area;
        obs[7] = (x[ix::FS] - x[ix::FD]) * self.inv_area;
        obs[8] = st.u_del[0] + st.u_del[1];
        obs[9] = st.u_del[0] - st.u_del[1];
    }

    /// The modal PID on the sensed positions `y` for the modal references `mref`
    /// (the previous ones `rp`): the modal valve commands of the next sample, V.
    #[inline(always)]
    fn control(&self, st: &mut LoopState, mref: [f64; 2], rp: [f64; 2], y: [f64; 2]) -> [f64; 2] {
        let sensed = [0.5 * (y[0] + y[1]), 0.5 * (y[0] - y[1])];
        let fmod = [st.x[ix::FS] * self.inv_area, st.x[ix::FD] * self.inv_area];
        std::array::from_fn(|m| {
            let e = mref[m] - sensed[m];
            self.pids[m].step(&mut st.pid[m], e) + self.kff * (mref[m] - rp[m]) - self.kdp * fmod[m]
        })
    }
}

impl Run<'_> {
    /// # Safety
    /// The CPU must support AVX.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    unsafe fn simulate_avx<R: References, O: Observer>(
        &self,
        ticks: usize,
        reference: &mut R,
        observer: &mut O,
    ) -> Result<(), Trip> {
        self.simulate_impl(ticks, reference, observer)
    }

    /// The draws of sample `k`: the LVDTs' standard normals and the valves' flow
    /// noise (m^3/s), zeros when the noise is off.
    #[inline(always)]
    fn noise_at(&self, k: usize) -> ([f64; 2], [f64; 2]) {
        match self.hyd {
            Some([hyd1, hyd2]) => ([self.lvdt[2 * k], self.lvdt[2 * k + 1]], [hyd1[k], hyd2[k]]),
            None => ([0.0; 2], [0.0; 2]),
        }
    }

    #[inline(always)]
    fn simulate_impl<R: References, O: Observer>(
        &self,
        ticks: usize,
        reference: &mut R,
        observer: &mut O,
    ) -> Result<(), Trip> {
        let p = &self.rig.params;
        let ctl = Controller::new(p, self.divergence_bound);
        let mut st = LoopState {
            x: Vecx::zeros(),
            u_del: [0.0; 2],
            pid: [PidState::default(); 2],
            ref_prev: None,
            c_prev: [0.0; 2],
            dither: Dither::new(p.dither_amplitude_v(), p.dither_freq_hz, p.plant_dt()),
        };
        let mut obs = [0.0f64; NOBS];
        for k in 0..=ticks {
            let rf = reference.at(k);
            let mref = [0.5 * (rf[0] + rf[1]), 0.5 * (rf[0] - rf[1])];
            let rp = st.ref_prev.unwrap_or(mref);
            st.ref_prev = Some(mref);
            let a = ctl.positions(&st.x, k)?;
            let (n, q) = self.noise_at(k);
            ctl.observe(&st, a, n, &mut obs);
            observer.take(k, &obs);
            // controller: modal PID, output applied from the next sample on
            let u_new = ctl.control(&mut st, mref, rp, [obs[0], obs[1]]);
            // plant over one controller sample with u_del held
            let q_modal = [0.5 * (q[0] + q[1]), 0.5 * (q[0] - q[1])];
            self.stepping
                .sample(&mut st.x, &mut st.c_prev, &mut st.dither, st.u_del, q_modal);
            st.u_del = u_new;
        }
        Ok(())
    }
}

/// References given at every controller sample.
struct SampleRefs<'a>(&'a [[f64; 2]]);

impl References for SampleRefs<'_> {
    #[inline(always)]
    fn at(&mut self, k: usize) -> [f64; 2] {
        self.0[k]
    }
}

/// Keeps every controller sample's observed quantities.
struct Collect(Vec<[f64; NOBS]>);

impl Observer for Collect {
    #[inline(always)]
    fn take(&mut self, _k: usize, obs: &[f64; NOBS]) {
        self.0.push(*obs);
    }
}

/// A drive's two channels interpolated linearly to the controller rate.
struct DriveRefs<'a> {
    d1: &'a [f64],
    d2: &'a [f64],
    /// Drive samples per controller sample.
    inv_ratio: f64,
}

impl References for DriveRefs<'_> {
    #[inline(always)]
    fn at(&mut self, k: usize) -> [f64; 2] {
        let q = k as f64 * self.inv_ratio;
        [interpolate(self.d1, q), interpolate(self.d2, q)]
    }
}

/// The acquisition of a play: the external reference sampled and held at its own
/// rate, the anti-alias filter at the controller rate and the linear resampling at
/// the drive's time stamps.
struct Acquisition {
    bank: SosBank<NOBS>,
    out: Vec<Vec<f64>>,
    prev: [f64; NOBS],
    resampler: Resampler,
    /// Reference samples per controller sample.
    ref_ratio: f64,
    ref_noise: f64,
    ref_rng: ChaCha8Rng,
    ref_sample: Option<u64>,
    ref_held: [f64; 2],
}

impl Acquisition {
    /// The external reference: the true positions of sample `k` when a new
    /// reference sample begins, with its noise, held until the next.
    #[inline(always)]
    fn sample_reference(&mut self, k: usize, o: &[f64; NOBS]) {
        let j = (k as f64 * self.ref_ratio + 1e-9).floor() as u64;
        if self.ref_sample != Some(j) {
            self.ref_sample = Some(j);
            for (c, held) in self.ref_held.iter_mut().enumerate() {
                let w: f64 = if self.ref_noise > 0.0 {
                    streams::normal(&mut self.ref_rng)
                } else {
                    0.0
                };
                *held = o[2 + c] + self.ref_noise * w;
            }
        }
    }
}

impl Observer for Acquisition {
    #[inline(always)]
    fn take(&mut self, k: usize, o: &[f64; NOBS]) {
        self.sample_reference(k, o);
        let mut y = *o;
        self.bank.process(&mut y);
        if k == 0 {
            self.prev = y;
        }
        let (out, prev, held) = (&mut self.out, &self.prev, self.ref_held);
        self.resampler.take(k, |f| {
            for ((ch, &p), &v) in out.iter_mut().zip(prev).zip(&y) {
                ch.push(lerp(p, v, f));
            }
            out[NOBS].push(held[0]);
            out[NOBS + 1].push(held[1]);
        });
        self.prev = y;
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

impl Rig for VirtualRig {
    fn drive_channels(&self) -> Vec<String> {
        DRIVE_CHANNELS.iter().map(|s| s.to_string()).collect()
    }

    fn observed_channels(&self) -> Vec<String> {
        OBSERVED_CHANNELS.iter().map(|s| s.to_string()).collect()
    }

    fn play(&mut self, drive: &Signals) -> Result<Signals, RigError> {
        check_drive_channels(&self.drive_channels(), drive)?;
        check_drive_units(drive, "m", "actuator position references (a length)")?;
        let fs = drive.fs();
        let fc = self.params.controller_rate_hz;
        check_drive_rate(fs, fc)?;
        let n = drive.len();
        let names: Vec<String> = self.observed_channels();
        let units: Vec<String> = OBSERVED_UNITS.iter().map(|s| s.to_string()).collect();
        if n == 0 {
            return empty_response(fs, names, units);
        }
        let (d1, d2) = (drive.channel(0), drive.channel(1));
        if self.params.stroke_limit {
            check_drive_stroke(&[d1, d2], &DRIVE_CHANNELS, self.params.stroke_m)?;
        }
        let timing = Timing::new(n, fs, fc);
        let stream = self.plays;
        let mut acq = self.acquisition(n, fs, stream)?;
        self.plays += 1;
        let mut refs = DriveRefs {
            d1,
            d2,
            inv_ratio: timing.inv_ratio,
        };
        let peak = d1.iter().chain(d2).fold(0.0f64, |m, v| m.max(v.abs()));
        let bound = self.divergence_bound(peak);
        self.simulate(timing.last_tick, stream, bound, &mut refs, &mut acq)
            .map_err(|t| self.trip_error(t, fs, timing.ratio))?;
        padded_response(fs, names, units, acq.out, n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The divergence message names both loops' gains in the words it always had.
    #[test]
    fn a_diverged_play_names_the_gains_of_both_loops() {
        let mut p = RigParams::default();
        p.pid_z.kp = 3000.0;
        p.pid_pitch.kd = 0.25;
        let mut rig = VirtualRig::new(p, 0).unwrap();
        let refs = vec![[1e-4, 1e-4]; 20_000];
        let e = rig.run_at_controller_rate(&refs).unwrap_err().to_string();
        assert!(
            e.starts_with("the rig's closed loop diverged at t = ")
                && e.contains(" Hz): the true position a1_true reached ")
                && e.ends_with(
                    "the controller gains may be unstable (pid_z kp 3000 ki 3000 kd 0, \
                     pid_pitch kp 1000 ki 3000 kd 0.25): `twr rig info` shows the \
                     closed-loop poles"
                ),
            "{e}"
        );
    }

    #[test]
    fn next_fast_len_is_the_smallest_5_smooth_length() {
        assert_eq!(next_fast_len(599_991), 600_000);
        assert_eq!(next_fast_len(1025), 1080);
        assert_eq!(next_fast_len(7), 8);
        assert_eq!(next_fast_len(1), 1);
    }
}
