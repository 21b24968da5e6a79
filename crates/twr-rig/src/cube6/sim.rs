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

use crate::cube6::model::{self, Dims, Discrete, IF, IQ, NA};
use crate::cube6::params::{Cube6Error, Cube6Params, QuarterCar};
use crate::shared::acquisition::{
    anti_alias, check_drive_rate, check_drive_stroke, empty_response, interpolate, lerp,
    pad_with_last, response, stroke_bound, Resampler, SosBank, Timing,
};
use crate::shared::controller::{DiscretePid, Dither, Lvdts, PidState};
use crate::shared::hydraulics::flow_noise_band;
use crate::shared::streams;
use nalgebra::Matrix6;
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use twr_core::filter::{sosfilt, Sos};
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

/// One simulation's inputs: `ticks + 1` controller samples from rest as play number
/// `stream`; `reference(k)` gives the actuator references at sample `k`,
/// `sink(k, prev, obs)` receives the quantities of samples `k - 1` (zeros at `k = 0`)
/// and `k`, through the anti-alias filter `aa` when one is given.
struct Play<'a, R, S> {
    ticks: usize,
    stream: u64,
    aa: Option<&'a [Sos]>,
    reference: R,
    sink: S,
}

/// Where a play's references come from: actuator references (m) at a controller
/// sample.
trait References: FnMut(usize) -> [f64; 6] {}
impl<T: FnMut(usize) -> [f64; 6]> References for T {}

/// Where a play's quantities go: `(k, quantities of k - 1, quantities of k)`.
trait Sink: FnMut(usize, &Obs, &Obs) {}
impl<T: FnMut(usize, &Obs, &Obs)> Sink for T {}

impl Cube6Rig {
    /// Builds the rig (validating and discretising); `seed` seeds every noise source.
    pub fn new(params: Cube6Params, seed: u64) -> Result<Cube6Rig, Cube6Error> {
        params.validate()?;
        let fc = params.controller_rate_hz;
        // the flow noise has the power spectrum of a Butterworth band-pass (HP 2 + LP 4),
        // as on the 2-DOF table
        let sos = flow_noise_band(params.hydraulic_noise_band_hz, fc)
            .map_err(|r| Cube6Error::refused(r, "cube6 parameters"))?;
        let hyd_gain = noise_gain(&sos, params.hydraulic_noise_band_hz[0], fc);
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
        self.simulate(Play {
            ticks: refs.len() - 1,
            stream,
            aa: None,
            reference: |k| refs[k],
            sink: |_, _: &Obs, o: &Obs| out.push(*o),
        })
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

    /// Runs a play, on the FMA path where the CPU has it.
    fn simulate<R: References, S: Sink>(&self, play: Play<'_, R, S>) -> Result<(), StrokeTrip> {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx") && std::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU supports AVX and FMA, checked just above.
                return unsafe { self.simulate_fma(play) };
            }
        }
        self.dispatch(play)
    }

    /// # Safety
    /// The CPU must support AVX and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx,fma")]
    unsafe fn simulate_fma<R: References, S: Sink>(
        &self,
        play: Play<'_, R, S>,
    ) -> Result<(), StrokeTrip> {
        self.dispatch(play)
    }

    /// The play on the plant's kernel (its padding chosen by the number of states).
    #[inline(always)]
    fn dispatch<R: References, S: Sink>(&self, play: Play<'_, R, S>) -> Result<(), StrokeTrip> {
        match (&self.plant.k24, &self.plant.k32) {
            (Some(k), _) => self.simulate_impl(k, play),
            (_, Some(k)) => self.simulate_impl(k, play),
            _ => unreachable!("a plant always has one kernel"),
        }
    }

    #[inline(always)]
    fn simulate_impl<const P: usize, R: References, S: Sink>(
        &self,
        kern: &Kernel<P>,
        mut play: Play<'_, R, S>,
    ) -> Result<(), StrokeTrip> {
        let ctl = Controller::new(&self.params, &self.plant);
        let mut noise = self.noise(play.stream);
        let mut st = LoopState::<P>::new(&self.params, &self.plant);
        // two buffers, alternating: the sink sees the previous sample without a copy
        let mut bufs: [Obs; 2] = [[0.0; NF]; 2];
        let mut bank = play.aa.map(SosBank::<NF>::new);
        for k in 0..=play.ticks {
            let mref = mat6_vec(&ctl.pl.t, &(play.reference)(k));
            let rp = st.ref_prev.unwrap_or(mref);
            st.ref_prev = Some(mref);
            // true actuator positions and the stroke
            let a = ctl.positions(&st.m, k)?;
            let y = ctl.sense(a, &mut noise);
            // the quarter car's correction force from the state at the start of the sample
            let fnl = ctl.correction_force(&st.m);
            let (cur, old) = if k % 2 == 0 {
                let (a, b) = bufs.split_at_mut(1);
                (&mut a[0], &b[0])
            } else {
                let (a, b) = bufs.split_at_mut(1);
                (&mut b[0], &a[0])
            };
            ctl.observe(kern, &st, a, y, fnl, cur);
            if let Some(b) = bank.as_mut() {
                b.process_fused(cur);
            }
            (play.sink)(k, old, cur);
            // controller: modal PID in pair coordinates, output from the next sample on
            let u_new = ctl.control(&mut st, mref, rp, &y);
            let flow = noise.flow(ctl.noise_on);
            st.step(kern, ctl.pl, &u_new, flow, fnl);
        }
        Ok(())
    }

    /// The noise sources of play `stream`: LVDT noise white at the controller rate,
    /// flow noise white through the band-pass with the six valves as lanes.
    fn noise(&self, stream: u64) -> Noise {
        let p = &self.params;
        let s0 = STREAMS_PER_PLAY * stream;
        let factor = p
            .pair_view(0)
            .hydraulic_noise_factor(p.oil_temperature_c)
            .unwrap_or(1.0);
        Noise {
            lvdt: streams::stream(self.seed, s0),
            flow: streams::stream(self.seed, s0 + 1),
            lvdt_rms: p.lvdt_noise_rms_m,
            flow_sigma: p.hydraulic_noise_flow_rms_m3_per_s * factor / self.hyd_gain,
            band: SosBank::new(&self.hyd_sos),
        }
    }
}

/// The rms of the band-pass `sos`'s output for unit white input: the energy of its
/// impulse response (100 time constants of the high-pass edge at `lo` Hz are enough).
fn noise_gain(sos: &[Sos], lo: f64, fc: f64) -> f64 {
    let len = ((100.0 * fc / (2.0 * PI * lo)) as usize).clamp(1024, 4_000_000);
    let mut imp = vec![0.0; len];
    imp[0] = 1.0;
    sosfilt(sos, &imp).iter().map(|h| h * h).sum::<f64>().sqrt()
}

/// The noise of a play.
struct Noise {
    lvdt: ChaCha8Rng,
    flow: ChaCha8Rng,
    /// LVDT noise, m rms.
    lvdt_rms: f64,
    /// The white input of the flow-noise band-pass, m^3/s rms.
    flow_sigma: f64,
    /// The flow-noise band-pass on the six valves.
    band: SosBank<8>,
}

impl Noise {
    /// The six valves' flow noise of a controller sample (m^3/s), zeros when off.
    #[inline(always)]
    fn flow(&mut self, on: bool) -> Option<Lanes> {
        if !on {
            return None;
        }
        let mut w = [0.0; 8];
        for wi in w.iter_mut().take(6) {
            let z = streams::normal(&mut self.flow);
            *wi = self.flow_sigma * z;
        }
        self.band.process_fused(&mut w);
        Some(w)
    }
}

/// The constants of a play's controller loop and sensors.
struct Controller<'a> {
    pl: &'a Plant,
    lvdts: Lvdts<6>,
    inv_area: f64,
    /// Delta-P feedback, V/Pa.
    kdp: f64,
    /// Velocity feed-forward per controller sample, V/m.
    kff: f64,
    pids: [DiscretePid; 6],
    /// The stroke a true position must stay inside (infinite without the limit), m.
    stroke: f64,
    qc: Option<QuarterCar>,
    noise_on: bool,
}

impl<'a> Controller<'a> {
    #[inline(always)]
    fn new(p: &Cube6Params, pl: &'a Plant) -> Controller<'a> {
        let tc = 1.0 / p.controller_rate_hz;
        Controller {
            pl,
            lvdts: Lvdts::new(&p.lvdt_gain, &p.lvdt_eps, &p.lvdt_zero_m, &p.lvdt_offset_m),
            inv_area: 1.0 / p.piston_area_m2,
            kdp: p.delta_p_feedback_v_per_pa,
            kff: p.velocity_ff_v_per_m_s / tc,
            pids: p.pids().map(|g| DiscretePid::new(&g, tc)),
            stroke: stroke_bound(p.stroke_limit, p.stroke_m),
            qc: p.quarter_car().copied(),
            noise_on: p.noise,
        }
    }

    /// The true actuator positions (m), refused when one left the stroke.
    #[inline(always)]
    fn positions<const P: usize>(&self, m: &[f64; P], k: usize) -> Result<Lanes, StrokeTrip> {
        let a = mat6_vec(&self.pl.jac, &m[..6]);
        match a.iter().position(|x| x.abs() > self.stroke) {
            Some(i) => Err(StrokeTrip {
                actuator: i,
                tick: k,
                value: a[i],
            }),
            None => Ok(a),
        }
    }

    /// The LVDT readings of the true positions `a` (m), with their noise when on.
    #[inline(always)]
    fn sense(&self, a: Lanes, noise: &mut Noise) -> [f64; 6] {
        std::array::from_fn(|i| {
            let nz: f64 = if self.noise_on {
                noise.lvdt_rms * streams::normal(&mut noise.lvdt)
            } else {
                0.0
            };
            self.lvdts.read(i, a[i], nz)
        })
    }

    /// The quarter car's nonlinear suspension force (N) of the state `m`, 0 without it.
    #[inline(always)]
    fn correction_force<const P: usize>(&self, m: &[f64; P]) -> f64 {
        match &self.qc {
            Some(q) => q.nonlinear_force(m[IQ + 2] - m[IQ + 3], m[IQ + 6] - m[IQ + 7]),
            None => 0.0,
        }
    }

    /// The quantities of the sample into `obs`: sensed `y` and true `a` positions,
    /// spools, load pressures, commands, `q''` and the quarter car's accelerations
    /// (with its correction force `fnl`).
    #[inline(always)]
    fn observe<const P: usize>(
        &self,
        kern: &Kernel<P>,
        st: &LoopState<P>,
        a: Lanes,
        y: [f64; 6],
        fnl: f64,
        obs: &mut Obs,
    ) {
        let mut acc = [0.0f64; 16];
        gemv_cols(&kern.acc_cols, &kern.acc_idx, &st.m, &mut acc);
        for r in 0..4 {
            acc[6 + r] = self.pl.acc_f[r].mul_add(fnl, acc[6 + r]);
        }
        for i in 0..6 {
            obs[F_Y + i] = y[i];
            obs[F_A + i] = a[i];
            obs[F_XS + i] = st.v[2][i];
            obs[F_DP + i] = st.m[IF + i] * self.inv_area;
            obs[F_U + i] = st.u_del[i];
            obs[F_QDD + i] = acc[i];
        }
        obs[F_QC..F_QC + 4].copy_from_slice(&acc[6..10]);
    }

    /// The modal PID on the sensed positions `y` for the modal references `mref` (the
    /// previous ones `rp`), through the drive map: the valve commands of the next
    /// sample, V.
    #[inline(always)]
    fn control<const P: usize>(
        &self,
        st: &mut LoopState<P>,
        mref: Lanes,
        rp: Lanes,
        y: &[f64; 6],
    ) -> Lanes {
        let ms = mat6_vec(&self.pl.t, y);
        let mut um = [0.0; 6];
        for d in 0..6 {
            let e = mref[d] - ms[d];
            um[d] = self.pids[d].step(&mut st.pid[d], e) + self.kff * (mref[d] - rp[d]);
        }
        let mut u_new = mat6_vec(&self.pl.dmap, &um);
        for (i, u) in u_new.iter_mut().take(6).enumerate() {
            *u -= self.kdp * st.m[IF + i] * self.inv_area;
        }
        u_new
    }
}

/// The state of a play: the mechanical and hydraulic states, the valves', the
/// commands in the delay line, the PIDs, the previous references, the dither and the
/// work vectors of the plant update.
struct LoopState<const P: usize> {
    m: [f64; P],
    v: [Lanes; 3],
    u_del: Lanes,
    pid: [PidState; 6],
    ref_prev: Option<Lanes>,
    dither: Dither,
    /// The coefficients of the plant update (see `kernel`).
    coef: Vec<f64>,
    /// The dither command of each plant step of the sample.
    dith: Vec<f64>,
}

impl<const P: usize> LoopState<P> {
    /// At rest.
    #[inline(always)]
    fn new(p: &Cube6Params, pl: &Plant) -> LoopState<P> {
        let dims = pl.dims;
        let nsub = p.plant_steps_per_sample;
        let tc = 1.0 / p.controller_rate_hz;
        LoopState {
            m: [0.0; P],
            v: [[0.0; 8]; 3],
            u_del: [0.0; 8],
            pid: [PidState::default(); 6],
            ref_prev: None,
            dither: Dither::new(
                p.dither_fraction * p.rated_command_v,
                p.dither_freq_hz,
                tc / nsub as f64,
            ),
            coef: vec![0.0; dims.n + dims.ni + nsub],
            dith: vec![0.0; nsub],
        }
    }

    /// The plant over one controller sample with the commands in the delay line held,
    /// the flow noise `flow` (none when off), the quarter car's force `fnl` and the
    /// dither of each plant step; then the commands `u_new` enter the delay line.
    #[inline(always)]
    fn step(&mut self, kern: &Kernel<P>, pl: &Plant, u_new: &Lanes, flow: Option<Lanes>, fnl: f64) {
        let dims = pl.dims;
        let (nm, n) = (dims.nm, dims.n);
        let coef = &mut self.coef;
        coef[..nm].copy_from_slice(&self.m[..nm]);
        for i in 0..6 {
            for (st, vs) in self.v.iter().enumerate() {
                coef[nm + 3 * i + st] = vs[i];
            }
            coef[n + i] = self.u_del[i];
        }
        if let Some(w) = flow {
            coef[n + NA..n + 2 * NA].copy_from_slice(&w[..6]);
        }
        if dims.qc {
            coef[n + 2 * NA] = fnl;
        }
        for dj in self.dith.iter_mut() {
            *dj = self.dither.command();
            self.dither.advance();
        }
        coef[n + dims.ni..].copy_from_slice(&self.dith);
        let mut mn = [0.0f64; P];
        for &c in &kern.unit {
            mn[c] = self.m[c];
        }
        let ncols = if flow.is_some() {
            kern.cols.len()
        } else {
            kern.quiet_cols
        };
        gemv_cols(&kern.cols[..ncols], &kern.col_coef[..ncols], coef, &mut mn);
        self.v = step_valves(pl, &self.v, &self.u_del, &self.dith);
        self.m = mn;
        self.u_del = *u_new;
    }
}

/// The six valves over one controller sample: `v <- Phi v + Gamma u + sum_j dither_j
/// d_j`, one state of every valve per vector operation.
#[inline(always)]
fn step_valves(pl: &Plant, v: &[Lanes; 3], u_del: &Lanes, dith: &[f64]) -> [Lanes; 3] {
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
    nv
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

/// Refuses drive channels in another unit than m (an empty unit is SI by convention).
fn check_drive_units(drive: &Signals) -> Result<(), RigError> {
    match drive.units().iter().position(|u| !u.is_empty() && u != "m") {
        Some(i) => Err(RigError::Other(format!(
            "drive channel '{}' is in '{}': the actuator references are in m",
            CUBE6_ACTUATORS[i],
            drive.units()[i]
        ))),
        None => Ok(()),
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
        check_drive_rate(fs, fc)?;
        check_drive_units(drive)?;
        let n = drive.len();
        let (names, units): (Vec<String>, Vec<String>) = self.observed.iter().cloned().unzip();
        if n == 0 {
            return empty_response(fs, names, units);
        }
        let ch: [&[f64]; 6] = std::array::from_fn(|i| drive.channel(i));
        if self.params.stroke_limit {
            check_drive_stroke(&ch, &CUBE6_ACTUATORS, self.params.stroke_m)?;
        }
        let timing = Timing::new(n, fs, fc);
        let p = &self.params;
        let aa = anti_alias(p.anti_alias_order, p.anti_alias_hz, fs, fc)?;
        // filtered quantities at the drive's time stamps
        let mut res: Vec<Obs> = Vec::with_capacity(n);
        let mut resampler = Resampler::new(n, timing.ratio);
        let stream = self.plays;
        self.plays += 1;
        self.simulate(Play {
            ticks: timing.last_tick,
            stream,
            aa: Some(&aa),
            reference: |k| {
                let q = k as f64 * timing.inv_ratio;
                std::array::from_fn(|c| interpolate(ch[c], q))
            },
            sink: |k, prev: &Obs, y: &Obs| {
                resampler.take(k, |f| {
                    res.push(std::array::from_fn(|c| lerp(prev[c], y[c], f)));
                });
            },
        })
        .map_err(|t| self.trip_error(t, timing.ratio))?;
        pad_with_last(&mut res, n, [0.0; NF]);
        response(fs, names, units, self.assemble(&res, stream))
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
        let mut rng = streams::stream(self.seed, STREAMS_PER_PLAY * stream + 2);
        let acc_noise = if p.noise {
            p.accelerometer_noise_rms_m_per_s2
        } else {
            0.0
        };
        let mut noisy = |mut x: Vec<f64>| {
            if acc_noise > 0.0 {
                for v in x.iter_mut() {
                    let w = streams::normal(&mut rng);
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
