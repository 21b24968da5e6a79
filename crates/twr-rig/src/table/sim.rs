//! The time-domain simulation of the virtual table and its `Rig` interface.

use crate::table::model::{self, ix, Mat, MatU, Vecx, NX};
use crate::table::params::{RigParamError, RigParams};
use nalgebra::SVector;
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use std::f64::consts::PI;
use twr_core::filter::{butter_highpass, butter_lowpass, sos_response, Sos};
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

/// Columns of one plant step of the flow-corrected path: the states and the inputs.
const NSTEP: usize = NX + model::NU;

/// The discretised plant for one oil temperature.
#[derive(Debug, Clone)]
struct Plant {
    /// Continuous modal plant (for RK4).
    a_c: Mat,
    b_c: MatU,
    /// Columns of [Phi | Gamma | dither columns] at the controller rate, for a fast
    /// column-wise update.
    cols: Vec<[f64; NX]>,
    /// Columns of [Phi_h | Gamma_h] over one plant step (the flow-corrected path).
    step_cols: [[f64; NX]; NSTEP],
    /// Effect over one plant step of a unit spool-velocity input on x_S and on x_D,
    /// held over the step (m/s): how a spool on its stop is held there.
    hold_cols: [[f64; NX]; 2],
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
        let step_cols: [[f64; NX]; NSTEP] = std::array::from_fn(|j| {
            std::array::from_fn(|i| {
                if j < NX {
                    disc.phi_step[(i, j)]
                } else {
                    disc.gamma_step[(i, j - NX)]
                }
            })
        });
        let mut e = nalgebra::DMatrix::<f64>::zeros(NX, 2);
        e[(ix::XSS, 0)] = 1.0;
        e[(ix::XSD, 1)] = 1.0;
        let (_, hold) = model::zoh(&a, &e, params.plant_dt());
        let hold_cols = [0, 1].map(|j| std::array::from_fn(|i| hold[(i, j)]));
        Plant {
            a_c: model::to_static(&a),
            b_c: model::to_static(&b),
            cols,
            step_cols,
            hold_cols,
        }
    }
}

/// How a play steps the plant between controller samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stepper {
    /// The exact ZOH update over a whole controller sample (linear plant).
    Zoh,
    /// The exact ZOH update over each plant step with the nonlinear flow correction
    /// held as a flow input over the step.
    FlowCorrected,
    /// Fixed-step RK4 of the full nonlinear plant.
    Rk4,
}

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

/// The nonlinear flow law of a valve, as constants for the hot loop.
#[derive(Debug, Clone, Copy)]
struct FlowLaw {
    kq: f64,
    /// K_h / A: force rate per unit of flow, N/m^3.
    kh_a: f64,
    inv_area: f64,
    inv_ps: f64,
    orifice: bool,
    /// Flow limit, m^3/s (infinite when off).
    limit: f64,
    /// Spool stop, m (infinite when off).
    stop: f64,
    /// Main-stage gain K_ps (spool velocity per pilot displacement), 1/s.
    kps: f64,
}

/// Width of the band of `1 - sgn(x_s) p_L / P_s` around zero where the orifice
/// factor is linear instead of a square root: a finite slope, so the flow stays smooth
/// and the integration stable as |p_L| reaches P_s (within 0.1 % of it).
const ORIFICE_LINEAR_BAND: f64 = 1e-3;

/// The orifice factor g(r) for r = 1 - sgn(x_s) p_L / P_s: sqrt(r) for r >= the
/// band, sgn(r) sqrt(|r|) beyond P_s (the flow reverses into the supply, pushing the
/// load pressure back), and linear through zero inside the band (continuous at its
/// edges).
#[inline(always)]
fn orifice_factor(r: f64) -> f64 {
    if r >= ORIFICE_LINEAR_BAND {
        r.sqrt()
    } else if r <= -ORIFICE_LINEAR_BAND {
        -(-r).sqrt()
    } else {
        r / ORIFICE_LINEAR_BAND.sqrt()
    }
}

impl FlowLaw {
    fn new(p: &RigParams) -> FlowLaw {
        FlowLaw {
            kq: p.spool_flow_gain_m2_per_s,
            kh_a: p.hydraulic_stiffness() / p.piston_area_m2,
            inv_area: 1.0 / p.piston_area_m2,
            inv_ps: 1.0 / p.supply_pressure_pa,
            orifice: p.orifice_nonlinearity,
            limit: if p.flow_limit_m3_per_s > 0.0 {
                p.flow_limit_m3_per_s
            } else {
                f64::INFINITY
            },
            stop: if p.spool_saturation {
                p.spool_stop_m()
            } else {
                f64::INFINITY
            },
            kps: p.main_stage_gain_per_s,
        }
    }

    /// Flow of one valve less the linear model's K_q x_s, m^3/s: the spool stop, the
    /// flow limit and the orifice factor at spool position `xs` (m) and load pressure
    /// `pl` (Pa).
    #[inline(always)]
    fn correction(&self, xs: f64, pl: f64) -> f64 {
        let q_lin = self.kq * xs;
        let mut q = (self.kq * xs.clamp(-self.stop, self.stop)).clamp(-self.limit, self.limit);
        if self.orifice {
            let s = if xs >= 0.0 { 1.0 } else { -1.0 };
            q *= orifice_factor(1.0 - s * pl * self.inv_ps);
        }
        q - q_lin
    }

    /// Modal flow corrections [S, D] of the state (pair-modal coordinates), m^3/s.
    #[inline(always)]
    fn modal_correction(&self, x: &[f64; NX]) -> [f64; 2] {
        let c1 = self.correction(
            x[ix::XSS] + x[ix::XSD],
            (x[ix::FS] + x[ix::FD]) * self.inv_area,
        );
        let c2 = self.correction(
            x[ix::XSS] - x[ix::XSD],
            (x[ix::FS] - x[ix::FD]) * self.inv_area,
        );
        [0.5 * (c1 + c2), 0.5 * (c1 - c2)]
    }

    /// Modal spool-velocity inputs [S, D] (m/s) over a plant step from `x0` that hold
    /// each spool on its stop: for a spool on its stop pushing outward, minus its
    /// velocity; for one that reaches its stop during the step (inside at `x0`, beyond
    /// it after the free linear step `x1`), minus its velocity at the crossing for the
    /// part of the step after it (first order in the crossing time); zero otherwise.
    #[inline(always)]
    fn spool_hold(&self, x0: &[f64; NX], x1: &[f64; NX]) -> [f64; 2] {
        let on = self.stop * (1.0 - 1e-12);
        let xs = |x: &[f64; NX]| [x[ix::XSS] + x[ix::XSD], x[ix::XSS] - x[ix::XSD]];
        let v = |x: &[f64; NX]| {
            [
                self.kps * (x[ix::XPS] + x[ix::XPD]),
                self.kps * (x[ix::XPS] - x[ix::XPD]),
            ]
        };
        let (s0, s1, v0) = (xs(x0), xs(x1), v(x0));
        let h = [0, 1].map(|i| {
            if s0[i].abs() >= on {
                // on the stop: held while it pushes outward
                if v0[i] * s0[i] > 0.0 {
                    -v0[i]
                } else {
                    0.0
                }
            } else if s1[i].abs() > self.stop {
                let lim = self.stop.copysign(s1[i]);
                let th = ((lim - s0[i]) / (s1[i] - s0[i])).clamp(0.0, 1.0);
                let vc = v0[i] + th * (v(x1)[i] - v0[i]);
                if vc * s1[i] > 0.0 {
                    -vc * (1.0 - th)
                } else {
                    0.0
                }
            } else {
                0.0
            }
        });
        [0.5 * (h[0] + h[1]), 0.5 * (h[0] - h[1])]
    }

    /// A spool that was held on its stop over a step and still pushes outward at the
    /// step's end is on the stop (the hold input cancels only the initial velocity, so
    /// the linear step leaves it a little inside).
    #[inline(always)]
    fn keep_on_stop(&self, x: &mut [f64; NX]) {
        let mut xs = [x[ix::XSS] + x[ix::XSD], x[ix::XSS] - x[ix::XSD]];
        let v = [
            self.kps * (x[ix::XPS] + x[ix::XPD]),
            self.kps * (x[ix::XPS] - x[ix::XPD]),
        ];
        let mut moved = false;
        for i in 0..2 {
            if xs[i].abs() >= 0.99 * self.stop && v[i] * xs[i] > 0.0 {
                xs[i] = self.stop.copysign(xs[i]);
                moved = true;
            }
        }
        if moved {
            x[ix::XSS] = 0.5 * (xs[0] + xs[1]);
            x[ix::XSD] = 0.5 * (xs[0] - xs[1]);
        }
    }

    /// Puts spools that passed their stop back on it (the stop absorbs the spool's
    /// motion: nothing winds up beyond it).
    #[inline(always)]
    fn project(&self, x: &mut [f64; NX]) {
        let xs1 = x[ix::XSS] + x[ix::XSD];
        let xs2 = x[ix::XSS] - x[ix::XSD];
        if xs1.abs() > self.stop || xs2.abs() > self.stop {
            let (s1, s2) = (
                xs1.clamp(-self.stop, self.stop),
                xs2.clamp(-self.stop, self.stop),
            );
            x[ix::XSS] = 0.5 * (s1 + s2);
            x[ix::XSD] = 0.5 * (s1 - s2);
        }
    }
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
        let stepper = match params.integration_method() {
            "rk4" => Stepper::Rk4,
            "zoh" => Stepper::Zoh,
            _ => Stepper::FlowCorrected,
        };
        Ok(VirtualRig {
            plant: Plant::new(&params),
            seed,
            plays: 0,
            stepper,
            hyd_spec,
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
    /// [`crate::MAX_PLAY`].
    pub fn set_plays(&mut self, plays: u64) {
        debug_assert!(plays <= crate::MAX_PLAY, "play {plays} beyond MAX_PLAY");
        self.plays = plays;
    }

    /// The oil temperature of play `stream`, degC: the rig's, or drawn uniformly in
    /// its band (run-to-run variation) when the noise is on and the band is not zero.
    fn play_temperature(&self, stream: u64) -> f64 {
        let p = &self.params;
        let mut t_play = p.oil_temperature_c;
        if p.noise && p.oil_temperature_band_c > 0.0 {
            let mut trng = ChaCha8Rng::seed_from_u64(self.seed);
            trng.set_stream(STREAMS_PER_PLAY * stream + 4);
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
        let fc = p.controller_rate_hz;
        let len = next_fast_len(samples);
        let gens = match self.noise_gens.iter().position(|g| g[0].len() == len) {
            Some(i) => {
                let g = self.noise_gens.remove(i);
                self.noise_gens.push(g);
                self.noise_gens.last_mut()
            }
            None => {
                if self.noise_gens.len() == NOISE_CACHE {
                    self.noise_gens.remove(0);
                }
                let g = NoiseGenerator::new(len, fc, &self.hyd_spec);
                self.noise_gens.push([g.clone(), g]);
                self.noise_gens.last_mut()
            }
        }
        .expect("a generator was just put in place");
        let seed = self.seed;
        let s0 = STREAMS_PER_PLAY * stream;
        let [g1, g2] = gens;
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
            plant,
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
                RigError::Other(format!(
                    "the rig's closed loop diverged at t = {t_s:.4} s (sample {} at {fs} Hz): \
                     the true position {} {what}; the controller gains may be unstable \
                     (pid_z kp {} ki {} kd {}, pid_pitch kp {} ki {} kd {}): `twr rig info` \
                     shows the closed-loop poles",
                    (tick as f64 / ratio).floor() as usize,
                    OBSERVED_CHANNELS[2 + actuator],
                    p.pid_z.kp,
                    p.pid_z.ki,
                    p.pid_z.kd,
                    p.pid_pitch.kp,
                    p.pid_pitch.ki,
                    p.pid_pitch.kd,
                ))
            }
        }
    }
}

/// Standard normal draws for the two LVDTs over `samples` controller samples, into
/// `out` (cleared first): stream `stream` of `seed`, two per sample.
fn lvdt_normals(seed: u64, stream: u64, samples: usize, out: &mut Vec<f64>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    out.clear();
    out.extend((0..2 * samples).map(|_| -> f64 { StandardNormal.sample(&mut rng) }));
}

/// One play's inputs, shared by the SSE2 and the AVX compilation of the loop.
struct Run<'a> {
    rig: &'a VirtualRig,
    plant: &'a Plant,
    hyd: Option<&'a [Vec<f64>; 2]>,
    /// The LVDTs' standard normal draws (two per controller sample; read when the
    /// noise is on).
    lvdt: &'a [f64],
    divergence_bound: f64,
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

    #[inline(always)]
    fn simulate_impl<R: References, O: Observer>(
        &self,
        ticks: usize,
        reference: &mut R,
        observer: &mut O,
    ) -> Result<(), Trip> {
        let p = &self.rig.params;
        let plant = self.plant;
        let stepper = self.rig.stepper;
        let noise_on = p.noise;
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
        let bound = self.divergence_bound;
        let law = FlowLaw::new(p);

        // noise
        let lvdt_rms = p.lvdt_noise_rms_m;
        let empty: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
        let [hyd1, hyd2] = self.hyd.unwrap_or(&empty);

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
        // the flow correction of the previous plant step (flow-corrected path)
        let mut c_prev = [0.0f64; 2];

        for k in 0..=ticks {
            let rf = reference.at(k);
            let mref = [0.5 * (rf[0] + rf[1]), 0.5 * (rf[0] - rf[1])];
            let rp = ref_prev.unwrap_or(mref);
            ref_prev = Some(mref);
            // sensors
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
            let (mut n1, mut n2, mut q1, mut q2) = (0.0, 0.0, 0.0, 0.0);
            if noise_on {
                n1 = lvdt_rms * self.lvdt[2 * k];
                n2 = lvdt_rms * self.lvdt[2 * k + 1];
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
            observer.take(k, &obs);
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
            match stepper {
                Stepper::Rk4 => {
                    for _ in 0..nsub {
                        let w = SVector::<f64, 4>::new(u_del[0] + damp * ds, u_del[1], qs, qd);
                        rk4_step(p, &law, plant, &mut x, &w, hstep);
                        let s2 = ds * cd + dc * sd;
                        dc = dc * cd - ds * sd;
                        ds = s2;
                    }
                }
                Stepper::FlowCorrected => {
                    let mut xa: [f64; NX] = x.into();
                    for _ in 0..nsub {
                        let u = [u_del[0] + damp * ds, u_del[1], qs, qd];
                        flow_corrected_step(&law, plant, &mut xa, &mut c_prev, u);
                        let s2 = ds * cd + dc * sd;
                        dc = dc * cd - ds * sd;
                        ds = s2;
                    }
                    x = Vecx::from(xa);
                }
                Stepper::Zoh => {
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
            }
            u_del = u_new;
        }
        Ok(())
    }
}

/// One plant step of the flow-corrected integrator: the exact ZOH step of the linear
/// plant, `x <- Phi_h x + Gamma_h [u_S, u_D, q_S + c_S, q_D + c_D]`, with the nonlinear
/// flow correction c (spool stop, flow limit, orifice factor; `FlowLaw::correction`)
/// entering as a flow input held over the step. `u` holds the modal valve commands
/// (dither included) and the modal flow noise; `c_prev` the previous step's
/// correction.
///
/// - The correction is extrapolated to the step's midpoint from this step's and the
///   previous one's, `1.5 c_k - 0.5 c_(k-1)` (second order, like Adams-Bashforth 2;
///   holding c_k alone is first order and ten times less accurate, see the test
///   `flow_corrected_zoh_matches_fine_rk4`).
/// - A spool on its stop that pushes outward is held there by a spool-velocity input
///   cancelling its velocity; a spool that reaches its stop during the step is held
///   from the crossing on (first order in the crossing time), and a held spool still
///   pushing outward at the step's end is put exactly on the stop. So the oil column
///   sees the flow of a spool that stops, and the pilot stage sees the spool where it
///   is: no windup beyond the stop.
#[inline(always)]
fn flow_corrected_step(
    law: &FlowLaw,
    plant: &Plant,
    x: &mut [f64; NX],
    c_prev: &mut [f64; 2],
    u: [f64; 4],
) {
    let c = law.modal_correction(x);
    let mut v = [0.0f64; NSTEP];
    v[..NX].copy_from_slice(x);
    v[NX..].copy_from_slice(&[
        u[0],
        u[1],
        u[2] + 1.5 * c[0] - 0.5 * c_prev[0],
        u[3] + 1.5 * c[1] - 0.5 * c_prev[1],
    ]);
    *c_prev = c;
    // four partial sums: a dependency chain a quarter as long as one running sum
    let mut acc = [[0.0f64; NX]; 4];
    for j in (0..NSTEP).step_by(4) {
        for q in 0..4 {
            axpy(&mut acc[q], &plant.step_cols[j + q], v[j + q]);
        }
    }
    let mut xn = [0.0f64; NX];
    for i in 0..NX {
        xn[i] = (acc[0][i] + acc[1][i]) + (acc[2][i] + acc[3][i]);
    }
    if law.stop.is_finite() {
        let hold = law.spool_hold(x, &xn);
        if hold != [0.0, 0.0] {
            axpy(&mut xn, &plant.hold_cols[0], hold[0]);
            axpy(&mut xn, &plant.hold_cols[1], hold[1]);
            law.keep_on_stop(&mut xn);
        }
        law.project(&mut xn);
    }
    *x = xn;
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
        let (d1, d2) = (self.d1, self.d2);
        let n = d1.len();
        let q = k as f64 * self.inv_ratio;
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
    }
}

/// The acquisition of a play: the external reference sampled and held at its own
/// rate, the anti-alias filter at the controller rate and the linear resampling at
/// the drive's time stamps.
struct Acquisition {
    bank: AaBank,
    out: Vec<Vec<f64>>,
    prev: [f64; NOBS],
    next_i: usize,
    n: usize,
    /// Controller samples per drive sample.
    ratio: f64,
    /// Reference samples per controller sample.
    ref_ratio: f64,
    ref_noise: f64,
    ref_rng: ChaCha8Rng,
    ref_sample: Option<u64>,
    ref_held: [f64; 2],
}

impl Observer for Acquisition {
    #[inline(always)]
    fn take(&mut self, k: usize, o: &[f64; NOBS]) {
        let j = (k as f64 * self.ref_ratio + 1e-9).floor() as u64;
        if self.ref_sample != Some(j) {
            self.ref_sample = Some(j);
            for (c, held) in self.ref_held.iter_mut().enumerate() {
                let w: f64 = if self.ref_noise > 0.0 {
                    StandardNormal.sample(&mut self.ref_rng)
                } else {
                    0.0
                };
                *held = o[2 + c] + self.ref_noise * w;
            }
        }
        let mut y = *o;
        self.bank.process(&mut y);
        if k == 0 {
            self.prev = y;
        }
        let kf = k as f64;
        while self.next_i < self.n {
            let pi = self.next_i as f64 * self.ratio;
            if pi > kf {
                break;
            }
            let f = pi - (kf - 1.0);
            for ((ch, &p), &v) in self.out.iter_mut().zip(&self.prev).zip(&y) {
                ch.push(p + f * (v - p));
            }
            self.out[NOBS].push(self.ref_held[0]);
            self.out[NOBS + 1].push(self.ref_held[1]);
            self.next_i += 1;
        }
        self.prev = y;
    }
}

fn deriv(law: &FlowLaw, plant: &Plant, x: &Vecx, w: &SVector<f64, 4>) -> Vecx {
    let mut dx = plant.a_c * x + plant.b_c * w;
    let xa: [f64; NX] = (*x).into();
    let [cs, cd] = law.modal_correction(&xa);
    dx[ix::FS] += law.kh_a * cs;
    dx[ix::FD] += law.kh_a * cd;
    if law.stop.is_finite() {
        // a spool on its stop does not move further out
        let xs = [x[ix::XSS] + x[ix::XSD], x[ix::XSS] - x[ix::XSD]];
        let mut v = [
            law.kps * (x[ix::XPS] + x[ix::XPD]),
            law.kps * (x[ix::XPS] - x[ix::XPD]),
        ];
        for i in 0..2 {
            if xs[i].abs() >= law.stop && v[i] * xs[i] > 0.0 {
                v[i] = 0.0;
            }
        }
        dx[ix::XSS] = 0.5 * (v[0] + v[1]);
        dx[ix::XSD] = 0.5 * (v[0] - v[1]);
    }
    dx
}

fn rk4_step(
    p: &RigParams,
    law: &FlowLaw,
    plant: &Plant,
    x: &mut Vecx,
    w: &SVector<f64, 4>,
    h: f64,
) {
    let n = p.rk4_substeps;
    let hs = h / n as f64;
    for _ in 0..n {
        let k1 = deriv(law, plant, x, w);
        let k2 = deriv(law, plant, &(*x + k1 * (hs / 2.0)), w);
        let k3 = deriv(law, plant, &(*x + k2 * (hs / 2.0)), w);
        let k4 = deriv(law, plant, &(*x + k3 * hs), w);
        *x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (hs / 6.0);
        let mut xa: [f64; NX] = (*x).into();
        law.project(&mut xa);
        *x = Vecx::from(xa);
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

/// Refuses drive channels whose unit is not `si` (or empty: SI by convention), naming
/// the channel, its unit and what the rig plays. `what` says what the channels are.
pub(crate) fn check_drive_units(drive: &Signals, si: &str, what: &str) -> Result<(), RigError> {
    for (name, unit) in drive.names().iter().zip(drive.units()) {
        let u = unit.trim();
        if !(u.is_empty() || u == si) {
            return Err(RigError::Other(format!(
                "drive channel '{name}' is in '{unit}': the rig plays {what} in {si} (files in \
                 mm, um, cm or in are converted when read; any other unit is refused rather \
                 than played as {si})"
            )));
        }
    }
    Ok(())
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
        let aa_fc = self.params.anti_alias_hz.min(0.4 * fs);
        let aa = butter_lowpass(self.params.anti_alias_order, aa_fc, fc)
            .map_err(|e| RigError::Other(format!("anti-alias filter: {e}")))?;
        let stream = self.plays;
        self.plays += 1;
        let mut ref_rng = ChaCha8Rng::seed_from_u64(self.seed);
        ref_rng.set_stream(STREAMS_PER_PLAY * stream + 3);
        let mut acq = Acquisition {
            bank: AaBank::new(&aa),
            out: (0..N_OBSERVED).map(|_| Vec::with_capacity(n)).collect(),
            prev: [0.0; NOBS],
            next_i: 0,
            n,
            ratio,
            // the external reference: true positions sampled every 1/reference_rate_hz
            ref_ratio: self.params.reference_rate_hz / fc,
            ref_noise: if self.params.noise {
                self.params.reference_noise_rms_m
            } else {
                0.0
            },
            ref_rng,
            ref_sample: None,
            ref_held: [0.0; 2],
        };
        let mut refs = DriveRefs {
            d1,
            d2,
            inv_ratio: fs / fc,
        };
        let peak = d1.iter().chain(d2).fold(0.0f64, |m, v| m.max(v.abs()));
        let bound = self.divergence_bound(peak);
        self.simulate(last_tick, stream, bound, &mut refs, &mut acq)
            .map_err(|t| self.trip_error(t, fs, ratio))?;
        let mut out = acq.out;
        for ch in out.iter_mut() {
            while ch.len() < n {
                let last = *ch.last().unwrap_or(&0.0);
                ch.push(last);
            }
        }
        Signals::new(fs, names, units, out).map_err(|e| RigError::Other(e.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orifice_factor_is_a_guarded_signed_square_root() {
        for r in [0.0025, 0.3, 1.0, 1.7, 2.0] {
            assert_eq!(orifice_factor(r), r.sqrt());
            assert_eq!(orifice_factor(-r), -r.sqrt());
        }
        // continuous at the edges of the linear band, finite slope inside it
        let b = ORIFICE_LINEAR_BAND;
        assert!((orifice_factor(b * (1.0 - 1e-12)) - b.sqrt()).abs() < 1e-12);
        assert_eq!(orifice_factor(0.0), 0.0);
        let slope = (orifice_factor(b / 2.0) - orifice_factor(-b / 2.0)) / b;
        assert!((slope - 1.0 / b.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn flow_law_of_the_lab_valve() {
        let mut p = RigParams::default();
        p.apply_physics(crate::Physics::Lab);
        let law = FlowLaw::new(&p);
        let (kq, ps) = (p.spool_flow_gain_m2_per_s, p.supply_pressure_pa);
        let flow = |xs: f64, pl: f64| kq * xs + law.correction(xs, pl);
        let xs = 4e-4;
        // no load: the linear flow; Merritt's law q = K_q x_s sqrt(1 - sgn(x_s) p_L/P_s)
        assert_eq!(flow(xs, 0.0), kq * xs);
        assert!((flow(xs, 0.75 * ps) - 0.5 * kq * xs).abs() < 1e-18);
        assert!((flow(-xs, 0.75 * ps) + kq * xs * 1.75f64.sqrt()).abs() < 1e-18);
        assert!((flow(-xs, -0.75 * ps) + 0.5 * kq * xs).abs() < 1e-18);
        // at and beyond P_s: no flow, then reversed flow into the supply
        assert_eq!(flow(xs, ps), 0.0);
        assert!((flow(xs, 1.25 * ps) + 0.5 * kq * xs).abs() < 1e-18);
        // the spool stop caps the opening at the rated flow
        let stop = p.spool_stop_m();
        assert_eq!(flow(3.0 * stop, 0.0), p.rated_flow_m3_per_s);
        assert_eq!(flow(-3.0 * stop, 0.0), -p.rated_flow_m3_per_s);
        assert!((flow(3.0 * stop, 0.75 * ps) - 0.5 * p.rated_flow_m3_per_s).abs() < 1e-18);
    }

    #[test]
    fn next_fast_len_is_the_smallest_5_smooth_length() {
        assert_eq!(next_fast_len(599_991), 600_000);
        assert_eq!(next_fast_len(1025), 1080);
        assert_eq!(next_fast_len(7), 8);
        assert_eq!(next_fast_len(1), 1);
    }
}
