//! The FRF-predicted correlation a response must reach (`offline::MIN_PREDICTED_CORRELATION`),
//! measured on the virtual rig: genuine responses of presets B and F (linear) and of
//! preset F with `lab` physics and noise pass with margin; wrong files (swapped
//! channels, a response of another play, shifted or reversed in time) do not. Run with
//! `--nocapture` to see the values the threshold's comment quotes.

#[path = "../../twr-engine/tests/common/mod.rs"]
mod common;

use common::copy_dir;
use std::path::Path;
use twr_core::Signals;
use twr_rig::{Overrides, Physics, RigModel, SimRig};
use twr_session::offline::{self, NextOptions, MIN_PREDICTED_CORRELATION};
use twr_session::schema::Play;

const CONFIG: &str = r#"
strategy = "modal"
seed = 3
[target]
file = "target.csv"
[si]
averages = 16
[iteration]
updates = 2
[files]
drive_format = "csv"
"#;

/// The virtual rig `preset` (with `lab` physics and noise when `lab`).
fn rig(preset: &str, lab: bool) -> (RigModel, Box<dyn SimRig>) {
    let o = Overrides {
        noise: lab.then_some(true),
        physics: lab.then_some(Physics::Lab),
    };
    let m = RigModel::load(preset, &o).unwrap();
    let r = m.build(11).unwrap();
    (m, r)
}

fn write(path: &Path, s: &Signals) -> std::path::PathBuf {
    twr_formats::write_signals(path, s).unwrap();
    path.to_path_buf()
}

fn with_data(s: &Signals, f: impl Fn(&mut Vec<Vec<f64>>)) -> Signals {
    let mut d = s.data().to_vec();
    f(&mut d);
    Signals::new(s.fs(), s.names().to_vec(), s.units().to_vec(), d).unwrap()
}

/// The judged channel's gain (prediction onto response) furthest from 1.
fn worst_gain(dir: &Path, f: &Path) -> f64 {
    let v = offline::response_correlation(dir, f).unwrap();
    v.iter()
        .filter(|c| c.judged)
        .map(|c| c.gain)
        .max_by(|a, b| a.ln().abs().total_cmp(&b.ln().abs()))
        .unwrap()
}

fn min_rho(dir: &Path, f: &Path) -> (String, f64) {
    let v = offline::response_correlation(dir, f).unwrap();
    let w = v
        .iter()
        .filter(|c| c.judged)
        .min_by(|a, b| a.correlation.total_cmp(&b.correlation))
        .unwrap();
    (w.channel.clone(), w.correlation)
}

/// A 60 s road profile on Z and an independent one, half as large, on P: both actuators
/// move differently, so swapped channels differ from the genuine response.
fn write_target(path: &Path) {
    let z = twr_engine::targets::road(1024.0, 60.0, 5);
    let p = twr_engine::targets::road(1024.0, 60.0, 6);
    let t = Signals::new(
        1024.0,
        vec!["Z".into(), "P".into()],
        vec!["m".into(), "m".into()],
        vec![
            z.channel(0).to_vec(),
            p.channel(0).iter().map(|v| 0.5 * v).collect(),
        ],
    )
    .unwrap();
    write(path, &t);
}

/// Runs a session on `preset`; returns the smallest genuine correlation and the largest
/// wrong one, printing each.
fn measure(preset: &str, lab: bool) -> (f64, f64) {
    let tmp = tempfile::tempdir().unwrap();
    write_target(&tmp.path().join("target.csv"));
    let (cfg, files) = twr_session::config::config_from_str(CONFIG, "t.toml").unwrap();
    let (model, mut rig) = rig(preset, lab);
    let (_, mut other) = self::rig("C", lab);
    let dir = tmp.path().join("s");
    offline::init(&cfg, &files, tmp.path(), &dir, Some(&model.describe())).unwrap();
    let mut play = |drive: &Signals, id: u64| -> Signals {
        rig.set_play(id);
        rig.play(drive).unwrap()
    };
    let mut genuine = f64::INFINITY;
    let mut wrong = f64::NEG_INFINITY;
    let mut previous: Option<Signals> = None;
    let mut k = 0;
    while let Some(p) = offline::read_state(&dir).unwrap().awaiting {
        k += 1;
        let drive = twr_formats::read_signals(&dir.join(&p.engine_file), None).unwrap();
        let resp = play(&drive, k);
        if let Play::Update { number } = p.play {
            let f = write(&tmp.path().join(format!("g{k}.csv")), &resp);
            let (c, r) = min_rho(&dir, &f);
            let g = worst_gain(&dir, &f);
            println!("{preset} lab={lab} update {number}: genuine {c} {r:.4}, gain {g:.4}");
            genuine = genuine.min(r);
            // The amplitude check's margin (offline::MAX_GAIN_FACTOR = 3): genuine
            // responses are at the prediction's scale within a few per cent.
            assert!((g - 1.0).abs() < 0.02, "{preset} lab={lab}: gain {g}");
            let shift = (0.25 * resp.fs()) as usize;
            let mut cases: Vec<(String, Signals)> = vec![
                (
                    "swapped".into(),
                    with_data(&resp, |d| {
                        d.swap(resp.index_of("a1").unwrap(), resp.index_of("a2").unwrap())
                    }),
                ),
                (
                    "reversed".into(),
                    with_data(&resp, |d| d.iter_mut().for_each(|c| c.reverse())),
                ),
                (
                    "shifted 0.25 s".into(),
                    with_data(&resp, |d| d.iter_mut().for_each(|c| c.rotate_right(shift))),
                ),
            ];
            for ms in [5usize, 20, 50] {
                let k = ms * resp.fs() as usize / 1000;
                cases.push((
                    format!("shifted {ms} ms"),
                    with_data(&resp, |d| d.iter_mut().for_each(|c| c.rotate_right(k))),
                ));
            }
            cases.push(("another rig's (C)".into(), other.play(&drive).unwrap()));
            if let Some(prev) = &previous {
                cases.push(("the previous update's".into(), prev.clone()));
            }
            for (name, s) in &cases {
                let f = write(&tmp.path().join("w.csv"), s);
                let (c, r) = min_rho(&dir, &f);
                println!("{preset} lab={lab} update {number}: {name} {c} {r:.4}");
                // Not distinguishable by any FRF check (and printed only): a shift
                // much shorter than the band's period, a response of another
                // position-controlled table, the previous update's response once the
                // iteration has converged (their drives hardly differ).
                let asserted = ["swapped", "reversed", "shifted 0.25 s", "shifted 50 ms"];
                if asserted.contains(&name.as_str()) {
                    wrong = wrong.max(r);
                }
            }
            previous = Some(resp.clone());
        }
        let opts = NextOptions {
            ignore_time: true,
            ..Default::default()
        };
        if p.play == (Play::Si { pass: 0 }) {
            refuses_a_unit_slip_at_si(&dir, tmp.path(), &resp, &opts);
        }
        let f = write(&tmp.path().join(format!("r{k}.csv")), &resp);
        let out = offline::next(&dir, &f, &opts).unwrap();
        for s in &out.si_scales {
            println!(
                "{preset} lab={lab}: SI scale {} {:.4} at {}-{} Hz",
                s.dof, s.gain, s.from_hz, s.to_hz
            );
            // A position-controlled table tracks its drive at the band's low end.
            assert!((s.gain - 1.0).abs() < 0.1, "{preset} lab={lab}: {s:?}");
        }
        if p.play == (Play::Si { pass: 0 }) {
            assert_eq!(out.si_scales.len(), 2, "{preset}: Z and P are judged");
        }
    }
    println!("{preset} lab={lab}: genuine >= {genuine:.3}, wrong <= {wrong:.3}");
    (genuine, wrong)
}

#[test]
fn genuine_responses_pass_with_margin_and_wrong_files_do_not() {
    let all: Vec<_> = [("B", false), ("F", false), ("F", true)]
        .into_iter()
        .map(|(p, l)| (p, l, measure(p, l)))
        .collect();
    for (preset, lab, (genuine, wrong)) in all {
        assert!(
            genuine > MIN_PREDICTED_CORRELATION + 0.1,
            "{preset} lab={lab}: genuine {genuine}"
        );
        assert!(
            wrong < MIN_PREDICTED_CORRELATION - 0.2,
            "{preset} lab={lab}: wrong {wrong}"
        );
    }
}

/// The identification response in the wrong units (mm or inch values under an `[m]`
/// header, or m values under `[mm]`) is refused as mis-scaled and changes nothing; a
/// calibration error of 20 % is not a slip; `accept_si_scale` takes even the slip.
fn refuses_a_unit_slip_at_si(dir: &Path, work: &Path, resp: &Signals, opts: &NextOptions) {
    for (factor, name) in [(1000.0, "mm as m"), (1e-3, "m as mm"), (39.37, "inch as m")] {
        let f = write(
            &work.join("slip.csv"),
            &with_data(resp, |d| d.iter_mut().flatten().for_each(|v| *v *= factor)),
        );
        let before = std::fs::read(dir.join("offline.json")).unwrap();
        let e = offline::next(dir, &f, opts).unwrap_err().to_string();
        assert!(
            e.contains("refused") && e.contains("other units than its header says"),
            "{name}: {e}"
        );
        assert_eq!(std::fs::read(dir.join("offline.json")).unwrap(), before);
    }
    // Taken with the override (in a copy: the real response goes to the session).
    let copy = copy_of(dir, work);
    let f = write(
        &work.join("slip.csv"),
        &with_data(resp, |d| d.iter_mut().flatten().for_each(|v| *v *= 1000.0)),
    );
    let accept = NextOptions {
        accept_si_scale: true,
        ..opts.clone()
    };
    let out = offline::next(&copy, &f, &accept).unwrap();
    assert!(
        out.si_scales.iter().all(|s| s.gain > 900.0),
        "{:?}",
        out.si_scales
    );
    std::fs::remove_dir_all(&copy).unwrap();
    let cal = copy_of(dir, work);
    let f = write(
        &work.join("cal.csv"),
        &with_data(resp, |d| d.iter_mut().flatten().for_each(|v| *v *= 1.2)),
    );
    offline::next(&cal, &f, opts).unwrap();
    std::fs::remove_dir_all(&cal).unwrap();
}

fn copy_of(dir: &Path, work: &Path) -> std::path::PathBuf {
    let c = work.join("copy");
    copy_dir(dir, &c);
    c
}
