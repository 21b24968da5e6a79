//! Behaviour of the virtual table against hand calculations (issue 3, "Verified by").
#![allow(clippy::field_reassign_with_default)]

use num_complex::Complex64;
use std::f64::consts::PI;
use twr_core::{Rig, RigError, Signals};
use twr_rig::*;

const FS: f64 = 1024.0;

fn sine(f: f64, amp: f64, n: usize) -> Vec<f64> {
    (0..n)
        .map(|i| amp * (2.0 * PI * f * i as f64 / FS).sin())
        .collect()
}

fn drive(a1: Vec<f64>, a2: Vec<f64>) -> Signals {
    Signals::from_channels(FS, &["a1", "a2"], vec![a1, a2]).unwrap()
}

/// Complex amplitude of `x` at `f` Hz over samples `start..` (an integer number of
/// periods is assumed: callers choose f and lengths so that it is).
fn phasor(x: &[f64], f: f64, start: usize) -> Complex64 {
    let n = x.len() - start;
    let mut acc = Complex64::new(0.0, 0.0);
    for (i, v) in x[start..].iter().enumerate() {
        let t = (start + i) as f64 / FS;
        acc += v * Complex64::from_polar(1.0, -2.0 * PI * f * t);
    }
    acc * (2.0 / n as f64)
}

/// Response P/Z (true positions) of a rig to a pure Z sine at `f` Hz (1 mm), steady state.
fn pitch_over_z(rig_name: &str, f: f64, channels: [&str; 2]) -> Complex64 {
    let mut rig = VirtualRig::preset(rig_name, 0).unwrap();
    let n = 8 * 1024; // 8 s; f chosen as a multiple of 0.25 Hz -> integer periods over 4 s
    let z = sine(f, 1e-3, n);
    let r = rig.play(&drive(z.clone(), z)).unwrap();
    let a1 = r.by_name(channels[0]).unwrap();
    let a2 = r.by_name(channels[1]).unwrap();
    let zz: Vec<f64> = a1.iter().zip(a2).map(|(x, y)| 0.5 * (x + y)).collect();
    let pp: Vec<f64> = a1.iter().zip(a2).map(|(x, y)| 0.5 * (x - y)).collect();
    phasor(&pp, f, n / 2) / phasor(&zz, f, n / 2)
}

/// First-order position loop of actuator i: L = wc g (1 + ki/(kp s)) / s / (1 + s/wv),
/// T = L / (1 + L), with wc = kp (K_q/span_nominal) / A = 100 rad/s for the defaults.
fn t_loop(s: Complex64, gain_ratio: f64, wv: f64) -> Complex64 {
    let p = RigParams::default();
    let wc = p.pid_z.kp * p.flow_per_volt()[0] / p.piston_area_m2;
    let l = wc * gain_ratio * (1.0 + p.pid_z.ki / (p.pid_z.kp * s)) / s / (1.0 + s / wv);
    l / (1.0 + l)
}

fn close(sim: Complex64, hand: Complex64, rel: f64) -> bool {
    (sim - hand).norm() <= rel * hand.norm()
}

#[test]
fn perfect_rig_under_pure_z_has_exactly_zero_pitch() {
    // Bitwise: the plant runs in pair-modal coordinates, whose matrices are exactly
    // block-structured for B, so the pitch states stay exactly 0.0.
    let mut rig = VirtualRig::preset("B", 3).unwrap();
    let n = 4096;
    let z: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / FS;
            1e-3 * (2.0 * PI * 5.0 * t).sin()
                + 4e-4 * (2.0 * PI * 47.3 * t).sin()
                + 2e-4 * (2.0 * PI * 131.0 * t).cos() * (t / 4.0)
        })
        .collect();
    let r = rig.play(&drive(z.clone(), z)).unwrap();
    for (c1, c2) in [
        ("a1", "a2"),
        ("a1_true", "a2_true"),
        ("spool1", "spool2"),
        ("dp1", "dp2"),
        ("u1", "u2"),
    ] {
        let x1 = r.by_name(c1).unwrap();
        let x2 = r.by_name(c2).unwrap();
        assert!(
            x1.iter().zip(x2).all(|(a, b)| a.to_bits() == b.to_bits()),
            "{c1} != {c2}"
        );
    }
    assert!(twr_core::rms(r.by_name("a1_true").unwrap()) > 5e-4);
}

#[test]
fn span_mismatch_c_couples_through_the_valve_gain() {
    // Hand calculation: span_1 = 1.025 span lowers valve 1's static flow gain to 1/1.025
    // of nominal (and raises its bandwidth). With a first-order position loop per actuator
    // T_i = L_i/(1 + L_i), L_i = wc g_i (1 + ki/(kp s))/s, wc = kp K_q/(span A) = 100 rad/s,
    // a pure Z reference gives P/Z = (T1 - T2)/(T1 + T2). At 5 Hz (s = j 31.4):
    // ~ -0.025 (s/wc)/(1 + s/wc) = 0.0072 at a phase of about -107 deg: a lag, growing with
    // frequency (pitch mostly at higher frequency). At 1 Hz only ~0.0016.
    let p = RigParams::preset("C").unwrap();
    let wv = p.valve_bandwidth();
    for f in [1.0, 5.0, 10.0] {
        let s = Complex64::new(0.0, 2.0 * PI * f);
        let t1 = t_loop(s, 1.0 / 1.025, wv[0]);
        let t2 = t_loop(s, 1.0 / 0.975, wv[1]);
        let hand = (t1 - t2) / (t1 + t2);
        let sim = pitch_over_z("C", f, ["a1_true", "a2_true"]);
        assert!(close(sim, hand, 0.25), "C at {f} Hz: sim {sim} hand {hand}");
    }
    let low = pitch_over_z("C", 1.0, ["a1_true", "a2_true"]).norm();
    let high = pitch_over_z("C", 20.0, ["a1_true", "a2_true"]).norm();
    assert!(high > 5.0 * low, "C: |P/Z| {low} at 1 Hz, {high} at 20 Hz");
}

#[test]
fn valve_gain_mismatch_d_couples_only_through_the_valve_bandwidth() {
    // Hand calculation: K_vl,1 = 1.025 K_vl moves only the valve-loop bandwidth,
    // w_v,i = (1 +/- 0.025) 2 pi 600 rad/s; the static gain is unchanged. With
    // T_i = L_i/(1+L_i), L_i = wc (1 + ki/(kp s)) / s / (1 + s/w_v,i):
    // P/Z ~ 0.025 T s^2/(wc w_v) for s << w_v: 2.6e-4 at 10 Hz, rising as f^2 (so D's
    // coupling is much smaller than C's at low frequency and grows at high frequency).
    // The oil column and the delay (ignored here) add common lag; factor-2 agreement and
    // the sign of the real part are what the hand calculation can promise.
    let p = RigParams::preset("D").unwrap();
    let wv = p.valve_bandwidth();
    for f in [10.0, 20.0] {
        let s = Complex64::new(0.0, 2.0 * PI * f);
        let t1 = t_loop(s, 1.0, wv[0]);
        let t2 = t_loop(s, 1.0, wv[1]);
        let hand = (t1 - t2) / (t1 + t2);
        let sim = pitch_over_z("D", f, ["a1_true", "a2_true"]);
        let ratio = sim.norm() / hand.norm();
        assert!(
            (0.5..2.0).contains(&ratio),
            "D at {f} Hz: sim {sim} hand {hand}"
        );
        assert_eq!(
            sim.re.signum(),
            hand.re.signum(),
            "D at {f} Hz: sim {sim} hand {hand}"
        );
    }
    let d10 = pitch_over_z("D", 10.0, ["a1_true", "a2_true"]).norm();
    let d40 = pitch_over_z("D", 40.0, ["a1_true", "a2_true"]).norm();
    let c10 = pitch_over_z("C", 10.0, ["a1_true", "a2_true"]).norm();
    assert!(
        d40 > 5.0 * d10,
        "D grows ~f^2: {d10} at 10 Hz, {d40} at 40 Hz"
    );
    assert!(c10 > 10.0 * d10, "D << C at 10 Hz: C {c10}, D {d10}");
}

#[test]
fn lvdt_error_e_gives_true_pitch_of_minus_eps_z() {
    // Hand calculation: y_i = g_i a_i with g = 1 +/- 0.025. With equal modal gains the
    // modal PID acts on each actuator alone: a_i = C G (r - g_i a_i), so
    // a_i = r T_i / g_i with T_i = g_i L/(1 + g_i L). At DC T_i = 1: y1 = y2 = Z,
    // a1 = Z/1.025, a2 = Z/0.975, and the true P/Z = (1/1.025 - 1/0.975)/(1/1.025 +
    // 1/0.975) = -0.025 exactly: the controller pitches the table by -eps_1 Z. At 0.5 Hz
    // (near the PI zero ki/kp = 3 rad/s) the T_i differ slightly: -0.0254.
    let f = 0.5;
    let p = RigParams::preset("E").unwrap();
    let wv = p.valve_bandwidth();
    let s = Complex64::new(0.0, 2.0 * PI * f);
    let a1 = t_loop(s, 1.025, wv[0]) / 1.025;
    let a2 = t_loop(s, 0.975, wv[1]) / 0.975;
    let hand = (a1 - a2) / (a1 + a2);
    assert!((hand.re + 0.025).abs() < 1e-3, "{hand}");
    let truth = pitch_over_z("E", f, ["a1_true", "a2_true"]);
    let sensed = pitch_over_z("E-prime", f, ["a1", "a2"]);
    assert!(close(truth, hand, 0.01), "true P/Z {truth}, hand {hand}");
    assert!(sensed.norm() < 0.05 * 0.025, "sensed P/Z {sensed}");
}

#[test]
fn cg_offset_f_couples_through_the_inertia_forces() {
    // Hand calculation: with the CG offset e = 0.05 d/2 towards actuator 2 (r1 = d/2 - e,
    // r2 = -d/2 - e), a pure translation needs forces F1 - F2 = (2e/d) M z''. The oil
    // columns yield by F_i/K_h, so the uncontrolled pitch is P = -(F1 - F2)/(2 K_h) =
    // (e/d) (M w^2/K_h) Z = 0.025 (w^2 M/K_h) Z (in phase with Z); the pitch loop rejects
    // it by S = 1/(1 + L), L = wc (1 + ki/(kp s))/s. The leakage (lam = 4 beta K_ce/V =
    // 267 1/s) softens the columns below ~40 Hz: the force a column holds is
    // K_h s/(s + lam) times its compression, so P = 0.025 (w^2 M/K_h)(s + lam)/s S Z.
    // At 20 Hz: 0.025 x 0.0263 x 2.35 x 0.78 = 1.2e-3 at -26 deg (without the leakage
    // term the estimate would be 3x too small). 20 % agreement, positive real part.
    let p = RigParams::preset("F").unwrap();
    let kh = p.hydraulic_stiffness();
    for f in [20.0, 30.0] {
        let w = 2.0 * PI * f;
        let s = Complex64::new(0.0, w);
        let wc = p.pid_pitch.kp * p.flow_per_volt()[0] / p.piston_area_m2;
        let l = wc * (1.0 + p.pid_pitch.ki / (p.pid_pitch.kp * s)) / s;
        let lam = p.leakage_rate();
        let hand = (p.cg_offset_m / p.actuator_spacing_m) * p.total_mass() * w * w / kh * (s + lam)
            / s
            / (1.0 + l);
        let sim = pitch_over_z("F", f, ["a1_true", "a2_true"]);
        assert!(close(sim, hand, 0.2), "F at {f} Hz: sim {sim} hand {hand}");
        assert!(sim.re > 0.0, "F at {f} Hz: sim {sim}");
    }
}

#[test]
fn oil_column_frequencies_match_the_stiffness_formulas() {
    // Z: sqrt(2 K_h / M); pitch: sqrt(K_h d^2 / (2 J)) (K = 2 K_h in Z, per-actuator K_h in
    // pitch). With leakage rate lam = 4 beta K_ce/V and damping c, each DOF's blocked-valve
    // characteristic is s (M s^2 + (c + M lam) s + K + c lam): undamped natural frequency
    // sqrt((K + c lam)/M) exactly, within 0.3 % of sqrt(K/M).
    for (payload, fz_model, fp_model) in [(0.0, 174.0, 113.0), (450.0, 97.0, 66.0)] {
        let mut p = RigParams::default();
        p.payload_kg = payload;
        let kh = p.hydraulic_stiffness();
        let lam = p.leakage_rate();
        let m = p.total_mass();
        let j = p.total_pitch_inertia();
        let d = p.actuator_spacing_m;
        let c = p.parasitic_damping_n_s_per_m[0];
        let modes = oil_column_modes(&p);
        assert_eq!(modes.len(), 2);
        let z = modes.iter().find(|m| m.dof == "Z").unwrap();
        let pi = modes.iter().find(|m| m.dof == "pitch").unwrap();
        let fz = ((2.0 * kh + 2.0 * c * lam) / m).sqrt() / (2.0 * PI);
        let fp = ((kh * d * d / 2.0 + c * d * d / 2.0 * lam) / j).sqrt() / (2.0 * PI);
        assert!(
            (z.freq_hz - fz).abs() < 1e-9 * fz,
            "Z {} vs {fz}",
            z.freq_hz
        );
        assert!(
            (pi.freq_hz - fp).abs() < 1e-9 * fp,
            "pitch {} vs {fp}",
            pi.freq_hz
        );
        let fz0 = (2.0 * kh / m).sqrt() / (2.0 * PI);
        let fp0 = (kh * d * d / (2.0 * j)).sqrt() / (2.0 * PI);
        assert!((z.freq_hz / fz0 - 1.0).abs() < 3e-3);
        assert!((pi.freq_hz / fp0 - 1.0).abs() < 3e-3);
        // MODEL.md's rounded values
        assert!((z.freq_hz - fz_model).abs() < 1.0, "Z {}", z.freq_hz);
        assert!((pi.freq_hz - fp_model).abs() < 1.0, "pitch {}", pi.freq_hz);
        // damping ratio (c + M lam) / (2 sqrt(M (K + c lam))): 0.126 empty, 0.222 at 450 kg
        let zeta = (2.0 * c + m * lam) / (2.0 * (m * (2.0 * kh + 2.0 * c * lam)).sqrt());
        assert!(
            (z.damping_ratio - zeta).abs() < 1e-9,
            "{} vs {zeta}",
            z.damping_ratio
        );
    }
    // without leakage and damping the formulas hold exactly
    let mut p = RigParams::default();
    p.leakage_m3_per_s_pa = 0.0;
    p.parasitic_damping_n_s_per_m = [0.0, 0.0];
    let modes = oil_column_modes(&p);
    let fz = (2.0 * p.hydraulic_stiffness() / 200.0).sqrt() / (2.0 * PI);
    assert!((modes[1].freq_hz - fz).abs() < 1e-9 * fz);
    assert!(modes[1].damping_ratio.abs() < 1e-9);
}

#[test]
fn zoh_discretisation_matches_fine_rk4_integration() {
    // Closed-loop step response of the coupled rig F (all 12 plant states active, dither
    // on), once with the exact ZOH matrices and once with RK4 at 100 steps per 50 us.
    let mut p = RigParams::preset("F").unwrap();
    p.payload_kg = 200.0;
    let refs: Vec<[f64; 2]> = (0..3000)
        .map(|k| if k < 10 { [0.0, 0.0] } else { [1e-3, 6e-4] })
        .collect();
    let mut zoh = VirtualRig::new(p.clone(), 0).unwrap();
    let a = zoh.run_at_controller_rate(&refs).unwrap();
    p.integrator = Integrator::Rk4;
    p.rk4_substeps = 100;
    let mut rk = VirtualRig::new(p, 0).unwrap();
    let b = rk.run_at_controller_rate(&refs).unwrap();
    let scale = [1e-3, 1e-3, 1e-3, 1e-3, 1e-4, 1e-4, 1e6, 1e6, 1.0, 1.0];
    let mut worst: f64 = 0.0;
    for (x, y) in a.iter().zip(&b) {
        for c in 0..NOBS {
            worst = worst.max((x[c] - y[c]).abs() / scale[c]);
        }
    }
    assert!(worst < 1e-9, "largest scaled difference {worst:e}");
    // and the response is a real step response (reaches the reference)
    let last = a.last().unwrap();
    assert!(
        (last[0] - 1e-3).abs() < 2e-5 && (last[1] - 6e-4).abs() < 2e-5,
        "{last:?}"
    );
}

#[test]
fn closed_loop_is_stable_at_default_gains_and_not_past_the_margin() {
    for payload in [0.0, 450.0] {
        let mut p = RigParams::default();
        p.payload_kg = payload;
        let info = rig_info(&p);
        assert!(
            info.stable,
            "payload {payload}: radius {}",
            info.spectral_radius
        );
        assert!(info.closed_loop_poles.iter().all(|q| q.damping_ratio > 0.0));
    }
    // MODEL.md: K_p = 2.5 V/mm is unstable with 450 kg (both modal loops raised)
    let mut p = RigParams::default();
    p.payload_kg = 450.0;
    p.pid_z.kp = 2500.0;
    p.pid_pitch.kp = 2500.0;
    let info = rig_info(&p);
    assert!(!info.stable, "radius {}", info.spectral_radius);
    let worst = &info.closed_loop_poles[0];
    assert!(worst.z_abs > 1.0 && worst.damping_ratio < 0.0);
    assert!(
        (40.0..120.0).contains(&worst.freq_hz),
        "unstable at {} Hz",
        worst.freq_hz
    );
    // Our Z loop alone sits right at its margin there: MODEL.md's frequency-domain check
    // gives a gain margin of about 2.5 with 450 kg; this model's is a little above 2.5
    // (least damped pole near 92 Hz with damping ratio below 0.005), while the pitch
    // loop at 2.5 V/mm is unstable (near 63 Hz).
    let mut z_only = RigParams::default();
    z_only.payload_kg = 450.0;
    z_only.pid_z.kp = 2500.0;
    let zi = rig_info(&z_only);
    assert!(zi.spectral_radius > 0.9999, "{}", zi.spectral_radius);
    let mut p_only = z_only.clone();
    p_only.pid_z.kp = 1000.0;
    p_only.pid_pitch.kp = 2500.0;
    assert!(!rig_info(&p_only).stable);
    // 3 V/mm is unstable on the empty table too
    let mut p = RigParams::default();
    p.pid_z.kp = 3000.0;
    let info = rig_info(&p);
    assert!(!info.stable);
    // the check a CLI calls before playing names the loop, the pole and |z|
    let e = p.check_closed_loop_stable().unwrap_err();
    match &e {
        RigParamError::ClosedLoopUnstable {
            loop_name,
            magnitude,
            ..
        } => {
            assert_eq!(loop_name, "Z");
            assert!((*magnitude - info.spectral_radius).abs() < 1e-9);
        }
        other => panic!("{other}"),
    }
    let text = e.to_string();
    assert!(
        text.contains("Z loop") && text.contains("pid_z.kp = 3000") && text.contains("|z| = 1.0"),
        "{text}"
    );
    let e = p_only.check_closed_loop_stable().unwrap_err().to_string();
    assert!(
        e.contains("pitch loop") && e.contains("pid_pitch.kp = 2500"),
        "{e}"
    );
    RigParams::default().check_closed_loop_stable().unwrap();
    // the time simulation agrees: a small step grows without bound, and the play
    // reports the rig's divergence, not a fault of the drive
    let mut rig = VirtualRig::new(p, 0).unwrap();
    let refs: Vec<[f64; 2]> = (0..20_000).map(|_| [1e-4, 1e-4]).collect();
    let e = rig.run_at_controller_rate(&refs).unwrap_err().to_string();
    assert!(
        e.contains("closed loop diverged at t = 0.") && e.contains("gains may be unstable"),
        "{e}"
    );
}

#[test]
fn default_gains_with_450_kg_ring_in_pitch() {
    // Reported, not tuned away: with 450 kg the default pitch loop overshoots only ~3 %
    // but rings (closed-loop pole near 61 Hz, damping ~0.2), so the verdict is
    // "oscillates" and the paper's rule is not met; the Z loop meets it.
    let mut p = RigParams::default();
    p.payload_kg = 450.0;
    let rep = square_wave_test(&p, &SquareWaveOptions::default()).unwrap();
    assert!(rep.z.meets_5pct_rule, "{:?}", rep.z);
    assert!(
        rep.pitch.overshoot_pct < 5.0 && rep.pitch.oscillates,
        "{:?}",
        rep.pitch
    );
}

#[test]
fn default_gains_meet_the_five_percent_overshoot_rule_on_the_empty_table() {
    let rep = square_wave_test(&RigParams::default(), &SquareWaveOptions::default()).unwrap();
    for l in [&rep.z, &rep.pitch] {
        assert!(l.meets_5pct_rule, "{l:?}");
        // type-2 loop: the PI zero at ki/kp = 3 rad/s gives a small, slow overshoot
        assert!(l.overshoot_pct > 1.0 && l.overshoot_pct < 5.0, "{l:?}");
        // rise time of a ~16 Hz first-order loop: 2.2/wc = 22 ms
        assert!(l.rise_time_s > 0.010 && l.rise_time_s < 0.030, "{l:?}");
    }
    // a hot pitch gain fails the rule
    let mut p = RigParams::default();
    p.pid_pitch.kp = 2000.0;
    let rep = square_wave_test(&p, &SquareWaveOptions::default()).unwrap();
    assert!(
        rep.z.meets_5pct_rule && !rep.pitch.meets_5pct_rule,
        "{:?}",
        rep.pitch
    );
}

#[test]
fn response_has_the_drive_length_and_channels_at_any_playable_rate() {
    for fs in [100.0, 1000.0, 1024.0, 2048.5, 5000.0] {
        let mut rig = VirtualRig::preset("C", 0).unwrap();
        let n = (0.7 * fs) as usize;
        let z: Vec<f64> = (0..n)
            .map(|i| 1e-3 * (2.0 * PI * 3.0 * i as f64 / fs).sin())
            .collect();
        let d = Signals::from_channels(fs, &["a1", "a2"], vec![z.clone(), z]).unwrap();
        let r = rig.play(&d).unwrap();
        assert_eq!(r.len(), n);
        assert_eq!(r.fs(), fs);
        assert_eq!(r.names(), rig.observed_channels().as_slice());
        assert_eq!(r.units()[6], "Pa");
    }
}

#[test]
fn tracks_low_frequencies_like_the_first_order_loop() {
    // Flat at low frequency with the PI's small peak near its zero (ki/kp = 3 rad/s):
    // T = L/(1 + L), L = wc (1 + ki/(kp s))/s: |T| = 1.016 at 0.5 Hz, 0.98 at 4 Hz.
    for (f, n) in [(0.5, 8192), (4.0, 4096)] {
        let mut rig = VirtualRig::preset("B", 0).unwrap();
        let z = sine(f, 1e-3, n);
        let r = rig.play(&drive(z.clone(), z)).unwrap();
        let h = phasor(r.by_name("a1").unwrap(), f, n / 2) / phasor(&sine(f, 1e-3, n), f, n / 2);
        let s = Complex64::new(0.0, 2.0 * PI * f);
        let hand = t_loop(s, 1.0, 2.0 * PI * 600.0);
        assert!(
            (h.norm() - hand.norm()).abs() < 0.01,
            "{f} Hz: {h} vs {hand}"
        );
    }
}

#[test]
fn same_seed_same_bytes_and_fresh_noise_per_play() {
    let mut p = RigParams::preset("F").unwrap();
    p.noise = true;
    let z = sine(5.0, 1e-3, 2048);
    let d = drive(z.clone(), z);
    let mut r1 = VirtualRig::new(p.clone(), 42).unwrap();
    let mut r2 = VirtualRig::new(p.clone(), 42).unwrap();
    let a = r1.play(&d).unwrap();
    let b = r2.play(&d).unwrap();
    let bits =
        |s: &Signals| -> Vec<u64> { s.data().iter().flatten().map(|v| v.to_bits()).collect() };
    assert_eq!(bits(&a), bits(&b));
    let a2 = r1.play(&d).unwrap();
    assert_ne!(bits(&a), bits(&a2), "a second play must draw fresh noise");
    let b2 = r2.play(&d).unwrap();
    assert_eq!(bits(&a2), bits(&b2));
    let mut r3 = VirtualRig::new(p, 43).unwrap();
    assert_ne!(bits(&r3.play(&d).unwrap()), bits(&a));
}

#[test]
fn noise_level_is_about_five_micrometres() {
    // Default "noise on": table position noise about 5 um rms, LVDT noise 1 um rms.
    let mut p = RigParams::default();
    p.noise = true;
    let mut rig = VirtualRig::new(p, 11).unwrap();
    let n = 30 * 1024;
    let d = drive(vec![0.0; n], vec![0.0; n]);
    let r = rig.play(&d).unwrap();
    let a1 = &r.by_name("a1_true").unwrap()[1024..];
    let y1 = &r.by_name("a1").unwrap()[1024..];
    let rms = twr_core::rms(a1);
    assert!((3.5e-6..7.0e-6).contains(&rms), "table noise {rms:e} m rms");
    let diff: Vec<f64> = a1.iter().zip(y1).map(|(a, y)| y - a).collect();
    // LVDT noise is white at 10 kHz: about 1 um x sqrt(400/5000) after the 400 Hz
    // anti-alias filter, i.e. ~0.3 um
    let dn = twr_core::rms(&diff);
    assert!((1.5e-7..5e-7).contains(&dn), "sensor noise {dn:e}");
    // the two valves are independent: pitch noise is present
    let a2 = &r.by_name("a2_true").unwrap()[1024..];
    let pr: Vec<f64> = a1.iter().zip(a2).map(|(x, y)| 0.5 * (x - y)).collect();
    assert!(twr_core::rms(&pr) > 0.3 * rms);
}

#[test]
fn bad_drives_are_refused_clearly() {
    let mut rig = VirtualRig::preset("B", 0).unwrap();
    let d = Signals::from_channels(FS, &["z1", "z2"], vec![vec![0.0; 4], vec![0.0; 4]]).unwrap();
    let e = rig.play(&d).unwrap_err();
    assert!(matches!(e, RigError::Channels { .. }));
    assert!(
        e.to_string().contains("a1, a2") && e.to_string().contains("z1, z2"),
        "{e}"
    );
    let d =
        Signals::from_channels(6000.0, &["a1", "a2"], vec![vec![0.0; 4], vec![0.0; 4]]).unwrap();
    let e = rig.play(&d).unwrap_err();
    assert!(
        matches!(e, RigError::SampleRate { fs, .. } if fs == 6000.0),
        "{e}"
    );
    assert!(e.to_string().contains("5000"), "{e}");
    // NaN never reaches the rig: Signals refuses it, naming channel and index
    let e = Signals::from_channels(FS, &["a1", "a2"], vec![vec![0.0, f64::NAN], vec![0.0; 2]])
        .unwrap_err();
    assert!(e.to_string().contains("'a1'") && e.to_string().contains("index 1"));
    // stroke limit, when on
    let mut p = RigParams::default();
    p.stroke_limit = true;
    let mut rig = VirtualRig::new(p, 0).unwrap();
    let d = drive(vec![0.0, 0.02, 0.0], vec![0.0; 3]);
    let e = rig.play(&d).unwrap_err();
    assert!(
        matches!(e, RigError::Limit { ref channel, index: 1, .. } if channel == "a1"),
        "{e}"
    );
    // non-physical parameters
    let mut p = RigParams::default();
    p.table_mass_kg = -1.0;
    let e = VirtualRig::new(p, 0).unwrap_err().to_string();
    assert!(e.contains("table_mass_kg") && e.contains("-1"), "{e}");
}

#[test]
fn orifice_nonlinearity_and_flow_limit_take_effect() {
    let z = sine(20.0, 2e-3, 2048);
    let d = drive(z.clone(), z);
    let lin = VirtualRig::preset("B", 0).unwrap().play(&d).unwrap();
    let mut p = RigParams::default();
    p.orifice_nonlinearity = true;
    let nl = VirtualRig::new(p.clone(), 0).unwrap().play(&d).unwrap();
    let a = lin.by_name("a1_true").unwrap();
    let b = nl.by_name("a1_true").unwrap();
    let diff: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let rel = twr_core::rms(&diff) / twr_core::rms(a);
    // load pressure stays well below P_s here: a small but real effect
    assert!(rel > 1e-6 && rel < 0.05, "orifice effect {rel}");
    // a tight flow limit: the table cannot reach 2 mm at 20 Hz (needs 0.25 m/s x A =
    // 3.8e-4 m^3/s of flow)
    p.orifice_nonlinearity = false;
    p.flow_limit_m3_per_s = 1.0e-4;
    let fl = VirtualRig::new(p, 0).unwrap().play(&d).unwrap();
    let amp_lin = phasor(a, 20.0, 1024).norm();
    let amp_fl = phasor(fl.by_name("a1_true").unwrap(), 20.0, 1024).norm();
    assert!(amp_fl < 0.8 * amp_lin, "flow-limited {amp_fl} vs {amp_lin}");
}

#[test]
fn payload_lowers_the_oil_column_and_example_file_loads() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/rig_F_payload.toml"
    ))
    .unwrap();
    let p = RigParams::from_toml_str(&text, "rig_F_payload.toml").unwrap();
    assert_eq!(p.payload_kg, 450.0);
    assert!((p.cg_offset_m - 0.01375).abs() < 1e-15);
    let info = rig_info(&p);
    assert!(info.stable);
    let z = info.oil_column_modes.iter().find(|m| m.dof == "Z").unwrap();
    assert!((z.freq_hz - 96.8).abs() < 1.0, "{z:?}");
    let json = serde_json::to_string(&info).unwrap();
    assert!(json.contains("\"oil_column_modes\"") && json.contains("\"freq_hz\""));
    assert!(json.contains("\"damping_ratio\"") && json.contains("\"stable\":true"));
}

#[test]
fn delta_p_feedback_raises_the_gain_margin() {
    // MODEL.md: K_p = 1.0 V/mm has a gain margin of about 2.7 (empty); delta-P feedback
    // (5e-8 V/Pa) raises it to about 6. Here: unstable at 2.7 V/mm without, stable at
    // 6 V/mm with it (and unstable again at 7 V/mm).
    let with = |kp: f64, kdp: f64| {
        let mut p = RigParams::default();
        p.pid_z.kp = kp;
        p.pid_pitch.kp = kp;
        p.delta_p_feedback_v_per_pa = kdp;
        rig_info(&p).stable
    };
    assert!(with(2500.0, 0.0) && !with(2700.0, 0.0));
    assert!(with(6000.0, 5e-8) && !with(7000.0, 5e-8));
}

#[test]
fn derivative_gain_analysis_agrees_with_the_simulation() {
    // kd = 2 V s/m: stable (analysis) and the square wave settles (simulation);
    // kd = 5 V s/m: unstable in both.
    for (kd, stable) in [(2.0, true), (5.0, false)] {
        let mut p = RigParams::default();
        p.pid_z.kd = kd;
        assert_eq!(rig_info(&p).stable, stable, "kd {kd}");
        let rep = square_wave_test(&p, &SquareWaveOptions::default()).unwrap();
        assert_eq!(rep.z.overshoot_pct < 50.0, stable, "kd {kd}: {:?}", rep.z);
    }
}

#[test]
fn velocity_feed_forward_reduces_the_tracking_lag() {
    // With A/(K_q/span) = 10 V/(m/s) the feed-forward supplies the flow a velocity needs,
    // so the 5 Hz phase lag of the ~16 Hz position loop (about -17 deg) nearly vanishes.
    let lag = |kff: f64| {
        let mut p = RigParams::default();
        p.velocity_ff_v_per_m_s = kff;
        let mut rig = VirtualRig::new(p, 0).unwrap();
        let n = 4096;
        let z = sine(5.0, 1e-3, n);
        let r = rig.play(&drive(z.clone(), z.clone())).unwrap();
        // true position (after the anti-alias filter) against the drive
        let h = phasor(r.by_name("a1_true").unwrap(), 5.0, n / 2) / phasor(&z, 5.0, n / 2);
        h.arg().to_degrees()
    };
    let (without, with) = (lag(0.0), lag(10.0));
    // both include the anti-alias filter's lag at 5 Hz (4th order at 400 Hz: -1.9 deg)
    assert!(without < -12.0, "without feed-forward: {without} deg");
    assert!(with > -4.0 && with < 0.0, "with feed-forward: {with} deg");
}
