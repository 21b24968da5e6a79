//! Offline sessions (`twr session` in the library): the same result as `twr run`,
//! refused responses that change nothing, and steps that survive a failure.

#[path = "../../twr-engine/tests/common/mod.rs"]
mod common;

use common::LinearRig;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use twr_core::{Rig, Signals};
use twr_engine::run::FnPlayer;
use twr_engine::PlayId;
use twr_formats::rpc3::{self, OverflowPolicy, Rpc3WriteOptions};
use twr_session::config::FilesConfig;
use twr_session::offline::{self, FailPoint, NextOptions};
use twr_session::run as session;
use twr_session::schema::{PendingDrive, Play};
use twr_session::SessionError;
use twr_session::{RunConfig, SessionOptions, Summary};

const CONFIG: &str = r#"
strategy = "two-stage"
seed = 3
[target]
builtin = "sine"
[si]
averages = 12
[iteration.two_stage]
z_updates = 3
p_updates = 2
"#;

fn config(files: &str) -> (RunConfig, FilesConfig) {
    twr_session::config::config_from_str(&format!("{CONFIG}\n{files}"), "test.toml").unwrap()
}

/// The deterministic rig, as `twr simulate` plays a file: read, play, write.
fn play_file(drive: &Path, out: &Path) {
    let d = twr_formats::read_signals(drive, None).unwrap();
    let r = LinearRig::coupled().play(&d).unwrap();
    twr_formats::write_signals(out, &r).unwrap();
}

fn respond(dir: &Path, work: &Path, ext: &str) -> PathBuf {
    let st = offline::read_state(dir).unwrap();
    let p = st.awaiting.expect("a drive awaits a response");
    let tag = match p.play {
        Play::Si { pass } => format!("si{pass}"),
        Play::Update { number } => format!("u{number}"),
    };
    let out = work.join(format!("resp_{tag}.{ext}"));
    play_file(&dir.join(&p.file), &out);
    out
}

/// Drives a whole offline session; returns the number of steps.
fn drive_all(dir: &Path, work: &Path, ext: &str) -> usize {
    let mut steps = 0;
    while offline::read_state(dir).unwrap().awaiting.is_some() {
        let r = respond(dir, work, ext);
        offline::next(dir, &r, &NextOptions::default()).unwrap();
        steps += 1;
        assert!(steps < 50, "the session does not stop");
    }
    steps
}

fn run_reference(cfg: &RunConfig, dir: &Path) -> Summary {
    let mut player = FnPlayer(|_: PlayId, d: &Signals| -> Result<Signals, SessionError> {
        Ok(LinearRig::coupled().play(d)?)
    });
    session::run_session(
        cfg,
        dir,
        dir,
        Some(&common::pair_description()),
        &mut player,
        &SessionOptions::default(),
    )
    .unwrap()
    .1
}

fn summary(dir: &Path) -> Summary {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// Every file under `dir` with its bytes.
fn snapshot(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(base: &Path, d: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                let rel = p.strip_prefix(base).unwrap().display().to_string();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

#[test]
fn a_csv_offline_session_gives_exactly_the_result_of_a_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (cfg, files) = config("[files]\ndrive_format = \"csv\"\n");
    let run_dir = tmp.path().join("run");
    let reference = run_reference(&cfg, &run_dir);
    assert_eq!(reference.updates, 5);

    let dir = tmp.path().join("offline");
    let p = init_pair(&cfg, &files, tmp.path(), &dir).unwrap();
    assert_eq!(p.file, "si/drive.csv");
    assert_eq!(p.play, Play::Si { pass: 0 });
    let steps = drive_all(&dir, tmp.path(), "csv");
    assert_eq!(steps, 1 + 5);
    let s = summary(&dir);
    assert_eq!(s.history, reference.history);
    assert_eq!(s.best, reference.best);
    assert_eq!(s.stop, reference.stop);
    assert_eq!(s.status, "stopped");
    // The same drives, bit for bit, and the same metrics files.
    for n in 1..=5 {
        for f in [
            "drive.csv",
            "drive_dofs.csv",
            "metrics.json",
            "response.csv",
        ] {
            let a = std::fs::read(run_dir.join(format!("update_{n:03}/{f}"))).unwrap();
            let b = std::fs::read(dir.join(format!("update_{n:03}/{f}"))).unwrap();
            assert!(a == b, "update {n} {f} differs");
        }
    }
    assert_eq!(
        std::fs::read(run_dir.join("frf.json")).unwrap(),
        std::fs::read(dir.join("frf.json")).unwrap()
    );
    let st = offline::status(&dir).unwrap();
    assert_eq!(st.phase, "stopped");
    assert_eq!(st.history.len(), 5);
    assert_eq!(st.margins_of.as_deref(), Some("update_005/drive.csv"));
    let m = &st.margins[0];
    assert_eq!(
        (m.channel.as_str(), m.quantity.as_str()),
        ("a1", "displacement")
    );
    assert!(m.peak > 5e-4 && m.peak < 5e-3, "{m:?}");
    assert!((m.margin.unwrap() - (1.0 - m.peak / 12.7e-3)).abs() < 1e-12);
    // A stopped session refuses more responses.
    let extra = tmp.path().join("resp_u5.csv");
    let e = offline::next(&dir, &extra, &NextOptions::default()).unwrap_err();
    assert!(e.to_string().contains("the session has stopped"), "{e}");
}

#[test]
fn an_rpc_session_in_millimetres_converges_like_the_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (cfg, files) = config("[files]\ndrive_format = \"drv\"\ndrive_units = \"mm\"\n");
    let reference = run_reference(&cfg, &tmp.path().join("run"));
    let dir = tmp.path().join("offline");
    let p = init_pair(&cfg, &files, tmp.path(), &dir).unwrap();
    assert_eq!(p.file, "si/drive.drv");
    let f = rpc3::read_rpc3(&dir.join("si/drive.drv")).unwrap();
    assert_eq!(f.channels[0].units, "mm");
    assert!(f
        .extra
        .iter()
        .any(|(k, v)| k == "TIME_TYPE" && v == "DRIVE"));
    // The file in mm holds the engine's drive in m to within half a count.
    let eng = twr_formats::read_signals(&dir.join("si/drive.csv"), None).unwrap();
    let scale_m = f.channels[0].scale * 1e-3;
    let played = twr_formats::read_signals(&dir.join("si/drive.drv"), None).unwrap();
    let worst = eng
        .channel(0)
        .iter()
        .zip(played.channel(0))
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        worst <= 0.5 * scale_m * (1.0 + 1e-9),
        "{worst} vs {scale_m}"
    );
    drive_all(&dir, tmp.path(), "rsp");
    let s = summary(&dir);
    assert_eq!(s.updates, 5);
    for (a, b) in s.history.iter().zip(&reference.history) {
        // 16-bit drives and responses: the errors agree to a fraction of a percent.
        assert!(
            (a.error - b.error).abs() < 2e-3 + 0.05 * b.error,
            "update {}: {} vs {}",
            a.number,
            a.error,
            b.error
        );
    }
    let last = s.history.last().unwrap().error;
    assert!(last < 0.5 * s.history[0].error, "{:?}", s.history);
}

fn refused(dir: &Path, resp: &Path, want: &str) {
    let before = snapshot(dir);
    let e = offline::next(dir, resp, &NextOptions::default()).unwrap_err();
    assert!(matches!(e, SessionError::Refused { .. }), "{e}");
    let msg = e.to_string();
    assert!(msg.contains(want), "expected '{want}' in: {msg}");
    assert!(msg.contains(&resp.display().to_string()), "{msg}");
    assert!(
        snapshot(dir) == before,
        "a refused response changed the folder: {msg}"
    );
}

fn write(path: &Path, s: &Signals) -> PathBuf {
    twr_formats::write_signals(path, s).unwrap();
    path.to_path_buf()
}

fn with_channel(s: &Signals, c: usize, f: impl Fn(&mut Vec<f64>)) -> Signals {
    let mut data = s.data().to_vec();
    f(&mut data[c]);
    Signals::new(s.fs(), s.names().to_vec(), s.units().to_vec(), data).unwrap()
}

/// Copies of the response `r` clipped three ways, each refused by the session in
/// `dir`: a flat top at a channel's peak, a sample at the configured full scale, RPC
/// III counts at the 16-bit limit.
fn refuse_clipped_copies(dir: &Path, w: &Path, r: &Signals) {
    // A flat top at the channel's peak.
    let flat = with_channel(r, 0, |x| {
        let (i, _) = x.iter().enumerate().fold((0, 0.0f64), |(im, m), (i, v)| {
            if v.abs() > m {
                (i, v.abs())
            } else {
                (im, m)
            }
        });
        let v = x[i];
        for y in &mut x[i..i + 6] {
            *y = v;
        }
    });
    let bad = write(&w.join("flat.csv"), &flat);
    refused(
        dir,
        &bad,
        "clipped: channel 'a1' stays at its largest |value|",
    );

    // At the configured recorder full scale.
    let big = with_channel(r, 1, |x| x[100] = 0.06);
    let bad = write(&w.join("fullscale.csv"), &big);
    refused(dir, &bad, "clipped: channel 'a2' sample 100");

    // RPC III counts at the 16-bit limit.
    let peak = r.channel(0).iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let opts = Rpc3WriteOptions {
        scales: Some(vec![0.8 * peak / 32767.0, 1e-7, 1e-7, 1e-7]),
        overflow: OverflowPolicy::Clip,
        ..Rpc3WriteOptions::default()
    };
    let f = rpc3::Rpc3File::from_signals(r, &opts).unwrap();
    assert!(f.clipped[0] > 0);
    let bad = w.join("clip.rsp");
    rpc3::write_rpc3(&bad, &f).unwrap();
    refused(dir, &bad, "is at the 16-bit limit");
}

#[test]
fn wrong_stale_duplicated_or_clipped_responses_are_refused_and_change_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let (cfg, files) = config("[files]\ndrive_format = \"csv\"\nfull_scale = { a2 = 0.05 }\n");
    let dir = w.join("s");
    init_pair(&cfg, &files, w, &dir).unwrap();
    let good = respond(&dir, w, "csv");
    let r = twr_formats::read_signals(&good, None).unwrap();

    let mut names = r.names().to_vec();
    names[0] = "LVDT1".into();
    let bad = write(&w.join("names.csv"), &r.clone().renamed(names).unwrap());
    refused(
        &dir,
        &bad,
        "no channel 'a1' (the file has: LVDT1, a2, a1_true, a2_true)",
    );

    let half = Signals::new(
        512.0,
        r.names().to_vec(),
        r.units().to_vec(),
        r.data().to_vec(),
    );
    let bad = write(&w.join("rate.csv"), &half.unwrap());
    refused(
        &dir,
        &bad,
        "sample rate 512 Hz, but the drive si/drive.csv it should answer is at 1024 Hz",
    );

    let bad = write(&w.join("short.csv"), &r.slice(0, r.len() - 1));
    refused(&dir, &bad, &format!("{} samples", r.len() - 1));

    let mut units = r.units().to_vec();
    units[1] = "V".into();
    let volts = Signals::new(r.fs(), r.names().to_vec(), units, r.data().to_vec()).unwrap();
    let bad = write(&w.join("volts.csv"), &volts);
    refused(&dir, &bad, "channel 'a2' is in 'V'");

    refuse_clipped_copies(&dir, w, &r);

    // The drive file changed after twr wrote it.
    let drive = dir.join("si/drive.csv");
    let keep = std::fs::read(&drive).unwrap();
    let mut changed = keep.clone();
    let last = changed.len() - 2;
    changed[last] = if changed[last] == b'1' { b'2' } else { b'1' };
    std::fs::write(&drive, &changed).unwrap();
    // The session's index names the file (whatever response is given).
    let before = snapshot(&dir);
    let e = offline::next(&dir, &good, &NextOptions::default()).unwrap_err();
    assert!(matches!(e, SessionError::Refused { .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("si/drive.csv: was changed since twr wrote it"),
        "{msg}"
    );
    assert!(msg.contains("restore the file"), "{msg}");
    assert!(snapshot(&dir) == before, "{msg}");
    std::fs::write(&drive, &keep).unwrap();
    // Restoring the bytes is not enough for the time check: the drive is newer now.
    refused(&dir, &good, "stale: last modified");
    let out = offline::next(
        &dir,
        &good,
        &NextOptions {
            ignore_time: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(out.accepted, Play::Si { pass: 0 });
    assert_eq!(out.next.as_ref().unwrap().play, Play::Update { number: 1 });

    // Update 1: the SI response again is refused (length), then a good one.
    refused(&dir, &good, "samples");
    let u1 = respond(&dir, w, "csv");
    offline::next(&dir, &u1, &NextOptions::default()).unwrap();
    // Update 2: update 1's response again is a duplicate; a copy of it too.
    refused(
        &dir,
        &u1,
        "duplicate: byte-identical to the response accepted for update 1",
    );
    let copy = w.join("copy.csv");
    std::fs::copy(&u1, &copy).unwrap();
    refused(&dir, &copy, "duplicate");
    // A response recorded before the drive it should answer was written is stale.
    let u2 = respond(&dir, w, "csv");
    let old = std::time::SystemTime::now() - std::time::Duration::from_secs(3600);
    std::fs::File::options()
        .write(true)
        .open(&u2)
        .unwrap()
        .set_modified(old)
        .unwrap();
    refused(
        &dir,
        &u2,
        "before the drive update_002/drive.csv it should answer was written",
    );
    let u2 = respond(&dir, w, "csv");
    let out = offline::next(&dir, &u2, &NextOptions::default()).unwrap();
    assert_eq!(out.record.unwrap().number, 2);
    let st = offline::read_state(&dir).unwrap();
    assert_eq!(st.accepted.len(), 3);
    assert_eq!(st.accepted[2].stored, "update_002/recorded.csv");
}

#[test]
fn a_step_interrupted_anywhere_leaves_the_folder_before_or_after_it() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let (cfg, files) = config("[files]\ndrive_format = \"csv\"\n");
    let clean = w.join("clean");
    init_pair(&cfg, &files, w, &clean).unwrap();
    drive_all(&clean, &w.join("."), "csv");
    let reference = summary(&clean);

    let dir = w.join("s");
    let work = w.join("work");
    std::fs::create_dir(&work).unwrap();
    init_pair(&cfg, &files, w, &dir).unwrap();
    let mut k = 0;
    while offline::read_state(&dir).unwrap().awaiting.is_some() {
        let r = respond(&dir, &work, "csv");
        let before = snapshot(&dir);
        // Fails before the commit: everything is as before once recovered.
        let e = offline::next(
            &dir,
            &r,
            &NextOptions {
                hook: offline::Hook {
                    fail: Some(FailPoint::BeforeCommit),
                },
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("simulated failure"), "{e}");
        let st = offline::status(&dir).unwrap();
        assert!(st.recovered.unwrap().contains("discarded"));
        assert!(snapshot(&dir) == before);
        // Fails after some files were moved: the next command completes the step.
        let e = offline::next(
            &dir,
            &r,
            &NextOptions {
                hook: offline::Hook {
                    fail: Some(FailPoint::AfterMoves(1 + k % 3)),
                },
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("simulated failure"), "{e}");
        assert!(
            offline::read_state(&dir).unwrap()
                == serde_json::from_slice(&before["offline.json"]).unwrap()
        );
        let st = offline::status(&dir).unwrap();
        assert!(st.recovered.unwrap().contains("completed"));
        assert!(!dir.join(twr_session::layout::STAGING).exists());
        k += 1;
    }
    assert_eq!(k, 6);
    assert_eq!(summary(&dir).history, reference.history);
}

/// `offline::init` on the 2-DOF pair.
fn init_pair(
    cfg: &RunConfig,
    files: &FilesConfig,
    base: &Path,
    dir: &Path,
) -> Result<PendingDrive, SessionError> {
    offline::init(cfg, files, base, dir, Some(&common::pair_description()))
}

#[test]
fn init_refuses_a_used_folder_and_bad_file_settings() {
    let tmp = tempfile::tempdir().unwrap();
    let (cfg, files) = config("");
    assert_eq!(files.drive_format, "drv");
    let dir = tmp.path().join("s");
    init_pair(&cfg, &files, tmp.path(), &dir).unwrap();
    let e = init_pair(&cfg, &files, tmp.path(), &dir).unwrap_err();
    assert!(e.to_string().contains("already holds files"), "{e}");
    let (tight, _) = config("[limits]\ndisplacement = 1e-4\n");
    let e = init_pair(&tight, &files, tmp.path(), &tmp.path().join("u")).unwrap_err();
    assert!(
        e.to_string()
            .contains("the SI drive was not played: drive channel 'a1' displacement"),
        "{e}"
    );
    assert!(!tmp.path().join("u").exists());
    let (_, bad) = config("[files]\ndrive_units = \"V\"\n");
    let e = init_pair(&cfg, &bad, tmp.path(), &tmp.path().join("t")).unwrap_err();
    assert!(e.to_string().contains("files.drive_units = 'V'"), "{e}");
    assert!(!tmp.path().join("t").exists());
}

#[test]
fn a_run_resume_refuses_an_offline_session() {
    let tmp = tempfile::tempdir().unwrap();
    let (cfg, files) = config("");
    let dir = tmp.path().join("s");
    init_pair(&cfg, &files, tmp.path(), &dir).unwrap();
    let before = std::fs::read_dir(&dir).unwrap().count();
    // It used to play the real rig's session on the given (virtual) player and write a
    // run's files beside the offline ones.
    let mut never = FnPlayer(|_: PlayId, _: &Signals| -> Result<Signals, SessionError> {
        panic!("an offline session's drive was played")
    });
    let e = session::resume_session(&dir, &mut never, &SessionOptions::default()).unwrap_err();
    assert!(matches!(e, SessionError::Refused { .. }), "{e:?}");
    assert!(e.to_string().contains("twr session next"), "{e}");
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), before);
}

/// The pair as a `matrix` space whose drive DOFs `dz`, `dp` have no response DOF of
/// their name (the response DOFs are the modal `Z`, `P` of the sine target).
const REMOTE_SPACE: &str = r#"[space]
kind = "matrix"
drives = ["a1", "a2"]
responses = ["a1", "a2"]
dofs = ["Z", "P"]
drive_dofs = ["dz", "dp"]
t = [[0.5, 0.5], [0.5, -0.5]]
drive_map = [[1.0, 1.0], [1.0, -1.0]]
"#;

/// The second SI pass of a session (`dir`) and of its run (`run`): the same files,
/// and the first pass's drive raised by one factor on every channel: the two remote
/// DOFs' rms together, 1.41e-5 in the first pass, brought to the first drive's, about
/// the sine's 0.71 mm rms on `dz` (factor 49.3).
fn assert_second_pass_raises_the_first(dir: &Path, run: &Path) {
    let read = |p: PathBuf| twr_formats::read_signals(&p, None).unwrap();
    for f in [
        "si/drive_refine1.csv",
        "si/response_refine1.csv",
        "frf.json",
    ] {
        assert_eq!(
            std::fs::read(dir.join(f)).unwrap(),
            std::fs::read(run.join(f)).unwrap(),
            "{f}"
        );
    }
    let (d0, d1) = (
        read(dir.join("si/drive.csv")),
        read(dir.join("si/drive_refine1.csv")),
    );
    let rms = |x: &[f64]| (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt();
    let k: Vec<f64> = d0
        .data()
        .iter()
        .zip(d1.data())
        .map(|(a, b)| rms(b) / rms(a))
        .collect();
    assert!(
        k[0] > 40.0 && k[0] < 60.0 && (k[0] - k[1]).abs() < 1e-6 * k[0],
        "{k:?}"
    );
}

#[test]
fn a_refinement_pass_and_a_limit_stop_are_steps_like_in_a_run() {
    let tmp = tempfile::tempdir().unwrap();
    for (name, si, extra, steps) in [
        ("refine", "refine = true\n", "[robust]\n", 2 + 5),
        (
            "limit",
            "level = 5e-5\n",
            "[limits]\ndisplacement = 5e-4\n",
            1,
        ),
        // Remote drive DOFs (no response DOF of their name) with an SI level far below
        // the drive: the level-true SI's second pass (steps counted below).
        ("remote", "level = 1e-5\n", REMOTE_SPACE, 0),
    ] {
        let config = if name == "remote" {
            CONFIG.replace("strategy = \"two-stage\"", "strategy = \"modal\"")
        } else {
            CONFIG.to_string()
        };
        let text = format!(
            "{}{extra}[files]\ndrive_format = \"csv\"\n",
            config.replace("averages = 12\n", &format!("averages = 12\n{si}"))
        );
        let (cfg, files) = twr_session::config::config_from_str(&text, name).unwrap();
        let reference = run_reference(&cfg, &tmp.path().join(format!("{name}-run")));
        let dir = tmp.path().join(name);
        init_pair(&cfg, &files, tmp.path(), &dir).unwrap();
        let steps = match steps {
            0 => drive_all(&dir, tmp.path(), "csv"),
            n => {
                assert_eq!(drive_all(&dir, tmp.path(), "csv"), n, "{name}");
                n
            }
        };
        let s = summary(&dir);
        assert_eq!(s.history, reference.history, "{name}");
        assert_eq!(s.stop, reference.stop, "{name}");
        let st = offline::status(&dir).unwrap();
        assert_eq!(st.phase, "stopped");
        if name == "remote" {
            assert_second_pass_raises_the_first(&dir, &tmp.path().join("remote-run"));
            assert_eq!(steps, 2 + s.history.len());
        } else if name == "refine" {
            assert!(dir.join("si/drive_refine1.csv").is_file());
            assert!(dir.join("si/response_refine1.csv").is_file());
            assert_eq!(
                std::fs::read(tmp.path().join("refine-run/frf.json")).unwrap(),
                std::fs::read(dir.join("frf.json")).unwrap()
            );
        } else {
            assert!(
                matches!(
                    s.stop,
                    Some(twr_engine::StopReason::Limit { update: 1, .. })
                ),
                "{:?}",
                s.stop
            );
            assert!(s.history.is_empty());
        }
    }
}

/// The level-true second pass on the remote space: raised less where the drive limits
/// ask (and never over them), and not played when switched off.
#[test]
fn the_second_si_pass_keeps_to_the_limits_and_can_be_switched_off() {
    let tmp = tempfile::tempdir().unwrap();
    let config = |extra: &str| {
        let text = format!(
            "{}{REMOTE_SPACE}{extra}",
            CONFIG
                .replace("strategy = \"two-stage\"", "strategy = \"modal\"")
                .replace("averages = 12\n", "averages = 12\nlevel = 1e-5\n")
        );
        RunConfig::from_toml_str(&text, "remote.toml").unwrap()
    };
    let peak = |p: PathBuf| {
        let s = twr_formats::read_signals(&p, None).unwrap();
        s.data()
            .iter()
            .flatten()
            .fold(0.0f64, |m, v| m.max(v.abs()))
    };
    // Unlimited, the pass is 49.3x the first (see above) and peaks at 2.7 mm; a
    // 1.5 mm stroke takes it down to the limit (less 1 %).
    let dir = tmp.path().join("tight");
    run_reference(&config("[limits]\ndisplacement = 1.5e-3\n"), &dir);
    let (p0, p1) = (
        peak(dir.join("si/drive.csv")),
        peak(dir.join("si/drive_refine1.csv")),
    );
    assert!(p1 <= 1.5e-3 && p1 > 0.98 * 1.5e-3, "{p1}");
    assert!(p1 / p0 > 10.0 && p1 / p0 < 49.0, "{}", p1 / p0);
    let free = tmp.path().join("free");
    run_reference(&config(""), &free);
    let pf = peak(free.join("si/drive_refine1.csv"));
    assert!((pf / p0 - 49.26).abs() < 0.05 && pf > 2.6e-3, "{pf} {p0}");
    // Switched off: one pass, the robust mechanisms otherwise as the default.
    let off = tmp.path().join("off");
    let s = run_reference(
        &config("[robust]\nsi = { first_drive_pass = false }\nline_gain = {}\nbackoff = {}\n"),
        &off,
    );
    assert!(!off.join("si/drive_refine1.csv").exists());
    assert!(off.join("si/drive.csv").is_file() && !s.history.is_empty());
}

/// A CSV session in `w/s` on the 2-DOF pair, with its first `steps` responses taken.
fn csv_session(w: &Path, steps: usize) -> PathBuf {
    let (cfg, files) = config("[files]\ndrive_format = \"csv\"\n");
    let dir = w.join("s");
    init_pair(&cfg, &files, w, &dir).unwrap();
    for _ in 0..steps {
        let r = respond(&dir, w, "csv");
        offline::next(&dir, &r, &NextOptions::default()).unwrap();
    }
    dir
}

/// `offline::undo` without a fail point.
fn undo(dir: &Path) -> Result<offline::UndoOutcome, SessionError> {
    offline::undo(dir, &offline::UndoOptions::default())
}

#[test]
fn undo_takes_each_step_back_to_the_folder_before_it() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let (cfg, files) = config("[files]\ndrive_format = \"csv\"\n");
    let clean = w.join("clean");
    init_pair(&cfg, &files, w, &clean).unwrap();
    drive_all(&clean, w, "csv");
    let reference = summary(&clean);

    let dir = w.join("s");
    let work = w.join("work");
    std::fs::create_dir(&work).unwrap();
    init_pair(&cfg, &files, w, &dir).unwrap();
    let e = undo(&dir).unwrap_err();
    assert!(e.to_string().contains("nothing to take back"), "{e}");
    let mut steps = 0;
    while let Some(p) = offline::read_state(&dir).unwrap().awaiting {
        let r = respond(&dir, &work, "csv");
        let before = snapshot(&dir);
        offline::next(&dir, &r, &NextOptions::default()).unwrap();
        assert_eq!(
            offline::status(&dir).unwrap().undoable,
            Some(p.play),
            "after {}",
            p.play
        );
        let out = undo(&dir).unwrap();
        assert_eq!(out.undone.as_ref().unwrap().play, p.play);
        assert_eq!(out.awaiting.as_ref(), Some(&p));
        assert_eq!(out.accepted, steps);
        assert!(
            snapshot(&dir) == before,
            "undo of {} left another folder",
            p.play
        );
        // The response taken back is no longer a duplicate: it is taken again.
        offline::next(&dir, &r, &NextOptions::default()).unwrap();
        steps += 1;
        assert!(steps < 50, "the session does not stop");
    }
    assert_eq!(steps, 6);
    assert_eq!(summary(&dir).history, reference.history);
    assert_eq!(summary(&dir).stop, reference.stop);

    // From the stop, back to the identification drive, one step at a time.
    let stopped = snapshot(&dir);
    for k in (0..steps).rev() {
        let out = undo(&dir).unwrap();
        assert_eq!(out.accepted, k);
        assert_eq!(
            offline::status(&dir).unwrap().history.len(),
            k.saturating_sub(1)
        );
    }
    let st = offline::status(&dir).unwrap();
    assert_eq!((st.phase.as_str(), st.undoable), ("identification", None));
    assert!(!dir.join(twr_session::layout::UNDO_DIR).exists());
    assert!(!dir.join("update_001").exists() && !dir.join("summary.json").exists());
    // And forward again with the same responses: the same session.
    drive_all(&dir, &work, "csv");
    assert_eq!(summary(&dir).history, reference.history);
    let again = snapshot(&dir);
    let differs: Vec<&String> = stopped
        .keys()
        .filter(|k| !k.ends_with("offline.json") && !k.contains("state.json"))
        .filter(|k| again.get(*k) != stopped.get(*k))
        .collect();
    assert!(
        differs.is_empty(),
        "differ after undo and redo: {differs:?}"
    );
}

#[test]
fn an_interrupted_undo_leaves_the_folder_before_or_after_it() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let dir = csv_session(w, 1);
    // Update 1's response, and the folders before and after the step that takes it.
    let r = respond(&dir, w, "csv");
    let before_step = snapshot(&dir);
    offline::next(&dir, &r, &NextOptions::default()).unwrap();
    let after_step = snapshot(&dir);
    for fail in [
        FailPoint::BeforeCommit,
        FailPoint::AfterMoves(0),
        FailPoint::BeforeState,
    ] {
        let e = offline::undo(
            &dir,
            &offline::UndoOptions {
                hook: offline::Hook { fail: Some(fail) },
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("simulated failure"), "{fail:?}: {e}");
        let st = offline::status(&dir).unwrap();
        if fail == FailPoint::BeforeCommit {
            assert!(st.recovered.unwrap().contains("discarded"));
            assert!(snapshot(&dir) == after_step, "{fail:?}");
        } else {
            assert!(st.recovered.unwrap().contains("completed"), "{fail:?}");
            assert!(snapshot(&dir) == before_step, "{fail:?}");
            offline::next(&dir, &r, &NextOptions::default()).unwrap();
            assert!(snapshot(&dir) == after_step, "{fail:?}");
        }
    }
}

#[test]
fn an_edited_undo_record_is_refused_and_changes_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let dir = csv_session(w, 2);
    let rec = dir.join("undo/step_002/restore/summary.json");
    let mut text = std::fs::read_to_string(&rec).unwrap();
    text.push(' ');
    std::fs::write(&rec, text).unwrap();
    let before = snapshot(&dir);
    let e = undo(&dir).unwrap_err().to_string();
    assert!(
        e.contains("undo/step_002/restore/summary.json") && e.contains("was changed"),
        "{e}"
    );
    assert!(snapshot(&dir) == before);
}

#[test]
fn an_offline_session_does_not_hold_the_rig_file_it_read_at_init() {
    // The rig file only named the channels: the rig is real, so an edit of the file
    // after `init` (here at an absolute path, which resolves from any folder) is no
    // change of the session.
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let rig = w.join("rig.toml");
    std::fs::write(&rig, "preset = \"B\"\n").unwrap();
    let (cfg, files) = config(&format!(
        "[rig]\nfile = \"{}\"\n[files]\ndrive_format = \"csv\"\n",
        rig.display()
    ));
    let dir = w.join("s");
    init_pair(&cfg, &files, w, &dir).unwrap();
    assert_eq!(offline::read_state(&dir).unwrap().record.rig_file, None);
    std::fs::write(&rig, "preset = \"D\"\n").unwrap();
    let r = respond(&dir, w, "csv");
    offline::next(&dir, &r, &NextOptions::default()).unwrap();
    assert_eq!(offline::status(&dir).unwrap().recovered, None);
}

#[test]
fn undo_run_again_after_an_interrupted_one_takes_back_one_step_only() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let dir = csv_session(w, 2);
    let r = respond(&dir, w, "csv");
    let before_step = snapshot(&dir);
    offline::next(&dir, &r, &NextOptions::default()).unwrap();
    // Killed after the commit (before and after the state moved): the user, who saw
    // no output, runs undo again; it completes the one undo and goes no further.
    for fail in [FailPoint::AfterMoves(0), FailPoint::BeforeState] {
        offline::undo(
            &dir,
            &offline::UndoOptions {
                hook: offline::Hook { fail: Some(fail) },
            },
        )
        .unwrap_err();
        let out = undo(&dir).unwrap();
        assert!(out.completed_interrupted, "{fail:?}");
        assert_eq!(out.accepted, 2, "{fail:?}");
        assert_eq!(
            out.undone.unwrap().play,
            Play::Update { number: 2 },
            "{fail:?}"
        );
        assert!(snapshot(&dir) == before_step, "{fail:?}");
        offline::next(&dir, &r, &NextOptions::default()).unwrap();
    }
}

#[test]
fn deleted_undo_records_leave_the_session_usable_and_undo_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let dir = csv_session(w, 2);
    std::fs::remove_dir_all(dir.join(twr_session::layout::UNDO_DIR)).unwrap();
    let st = offline::status(&dir).unwrap();
    assert_eq!(st.undoable, None);
    let before = snapshot(&dir);
    let e = undo(&dir).unwrap_err().to_string();
    assert!(
        e.contains("undo/step_002/") && e.contains("missing") && e.contains("without taking"),
        "{e}"
    );
    assert!(snapshot(&dir) == before);
    // The session goes on, and the new step can be taken back.
    let r = respond(&dir, w, "csv");
    offline::next(&dir, &r, &NextOptions::default()).unwrap();
    assert_eq!(
        offline::status(&dir).unwrap().undoable,
        Some(Play::Update { number: 2 })
    );
    assert_eq!(undo(&dir).unwrap().accepted, 2);
}

#[test]
fn undo_takes_back_a_configuration_change_accepted_with_its_step() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let dir = csv_session(w, 1);
    let cp = dir.join("config.toml");
    let text = std::fs::read_to_string(&cp).unwrap();
    let edited = text.replacen("seed = 3", "seed = 4", 1);
    assert_ne!(edited, text);
    std::fs::write(&cp, edited).unwrap();
    let r = respond(&dir, w, "csv");
    let accept = NextOptions {
        accept_config_change: true,
        ..Default::default()
    };
    offline::next(&dir, &r, &accept).unwrap();
    let out = undo(&dir).unwrap();
    assert_eq!(out.config_changes.len(), 1, "{:?}", out.config_changes);
    assert!(
        out.config_changes[0].contains("seed"),
        "{:?}",
        out.config_changes
    );
    let e = offline::next(&dir, &r, &NextOptions::default()).unwrap_err();
    assert!(e.to_string().contains("seed"), "{e}");
    offline::next(&dir, &r, &accept).unwrap();
}

/// Channel `c` of `s` with `lead` samples of recorder hum before it and `tail` after.
fn hummed(s: &[f64], lead: usize, tail: usize, c: usize) -> Vec<f64> {
    let hum = |k: usize| 1e-7 * ((k * 7 + c * 13) % 11) as f64;
    let mut v: Vec<f64> = (0..lead).map(hum).collect();
    v.extend_from_slice(s);
    v.extend((0..tail).map(|k| hum(lead + k)));
    v
}

/// A recording of the response to the awaiting drive (the data of `respond`) by a
/// recorder of its own: started `lead` samples before the drive, stopped `tail` after,
/// with `cmd(drive a1)` as channel `CMD1` in volts.
fn record_long(
    dir: &Path,
    work: &Path,
    lead: usize,
    tail: usize,
    cmd: impl Fn(&[f64]) -> Vec<f64>,
) -> PathBuf {
    record_long_as(dir, work, lead, tail, cmd, "csv")
}

/// [`record_long`] written as `ext` (`rsp`: RPC III, 16-bit counts).
fn record_long_as(
    dir: &Path,
    work: &Path,
    lead: usize,
    tail: usize,
    cmd: impl Fn(&[f64]) -> Vec<f64>,
    ext: &str,
) -> PathBuf {
    let r = twr_formats::read_signals(&respond(dir, work, "csv"), None).unwrap();
    let st = offline::read_state(dir).unwrap();
    let p = st.awaiting.unwrap();
    let d = twr_formats::read_signals(&dir.join(&p.file), None).unwrap();
    let mut data: Vec<Vec<f64>> = (0..r.n_channels())
        .map(|c| hummed(r.channel(c), lead, tail, c))
        .collect();
    data.push(hummed(&cmd(d.by_name("a1").unwrap()), lead, tail, 9));
    let mut names = r.names().to_vec();
    names.push("CMD1".into());
    let mut units = r.units().to_vec();
    units.push("V".into());
    let s = Signals::new(r.fs(), names, units, data).unwrap();
    let out = work.join(format!("long_{lead}_{tail}.{ext}"));
    write(&out, &s)
}

#[test]
fn rpc_recordings_longer_than_their_drive_give_the_session_of_recordings_of_its_length() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let plain = "[files]\ndrive_format = \"drv\"\ndrive_units = \"mm\"\n";
    let (cfg, files) = config(plain);
    let exact = w.join("exact");
    init_pair(&cfg, &files, w, &exact).unwrap();
    drive_all(&exact, w, "rsp");
    let (cfg, files) = config(&format!(
        "{plain}align = {{ channel = \"CMD1\", drive = \"a1\" }}\n"
    ));
    let dir = w.join("long");
    init_pair(&cfg, &files, w, &dir).unwrap();
    let mut k = 0;
    while offline::read_state(&dir).unwrap().awaiting.is_some() {
        let rec = if k == 0 {
            // A flat top at the response's own peak in the lead, before the drive:
            // 10 samples at the peak count, which the check must not see (the counts
            // are cut with the values).
            let csv = record_long(&dir, w, 100, 50, volts);
            let r = twr_formats::read_signals(&csv, None).unwrap();
            let peak = r.channel(0)[100..r.len() - 50]
                .iter()
                .copied()
                .fold(0.0f64, |m, v| if v.abs() > m.abs() { v } else { m });
            let topped = with_channel(&r, 0, |c| c[20..30].fill(peak));
            write(&w.join("topped.rsp"), &topped)
        } else {
            record_long_as(&dir, w, 100 + 611 * k, 50, volts, "rsp")
        };
        let out = offline::next(&dir, &rec, &NextOptions::default()).unwrap();
        assert_eq!(out.aligned.unwrap().offset, 100 + 611 * k);
        k += 1;
    }
    // The hum before and after is far below each channel's peak, so the 16-bit scale
    // and the counts of the cut are those of a recording of the drive's length.
    assert_eq!(summary(&dir).history, summary(&exact).history);
    assert_eq!(summary(&dir).history.len(), 5);
}

/// 10 V per 12.7 mm with a 20 mV offset: a controller's command output.
fn volts(a1: &[f64]) -> Vec<f64> {
    a1.iter().map(|v| v * 10.0 / 12.7e-3 + 0.02).collect()
}

const ALIGN: &str =
    "[files]\ndrive_format = \"csv\"\nalign = { channel = \"CMD1\", drive = \"a1\" }\n";

#[test]
fn recordings_longer_than_their_drive_are_cut_at_the_command_copy_and_give_the_run_result() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let (cfg, files) = config(ALIGN);
    let reference = run_reference(&cfg, &w.join("run"));
    let dir = w.join("s");
    init_pair(&cfg, &files, w, &dir).unwrap();
    // A different lead each play; the first recording is exactly the drive.
    let leads = [0usize, 1, 517, 2048, 33, 4099];
    let mut k = 0;
    while offline::read_state(&dir).unwrap().awaiting.is_some() {
        let (lead, tail) = (leads[k], if k == 0 { 0 } else { 300 + 7 * k });
        let samples = offline::read_state(&dir).unwrap().awaiting.unwrap().samples;
        let rec = record_long(&dir, w, lead, tail, volts);
        let out = offline::next(&dir, &rec, &NextOptions::default()).unwrap();
        let a = out.aligned.expect("cut");
        assert_eq!(a.offset, lead, "play {k}");
        assert!(a.correlation > 1.0 - 1e-9, "{a:?}");
        assert_eq!(a.recorded_samples, lead + samples + tail);
        k += 1;
    }
    assert_eq!(k, 6);
    let s = summary(&dir);
    assert_eq!(s.history, reference.history);
    assert_eq!(s.best, reference.best);
    // The recordings are kept as given, the cut recorded.
    let st = offline::read_state(&dir).unwrap();
    let offsets: Vec<usize> = st
        .accepted
        .iter()
        .map(|a| a.aligned.unwrap().offset)
        .collect();
    assert_eq!(offsets, leads);
    let kept = std::fs::read(dir.join("update_005/recorded.csv")).unwrap();
    assert_eq!(kept, std::fs::read(w.join("long_4099_335.csv")).unwrap());
    // The responses as the engine used them: the run's, and the cut copy of the command.
    for n in 1..=5 {
        let f = format!("update_{n:03}/response.csv");
        let a = twr_formats::read_signals(&w.join("run").join(&f), None).unwrap();
        let b = twr_formats::read_signals(&dir.join(&f), None).unwrap();
        let names: Vec<&str> = a.names().iter().map(String::as_str).collect();
        assert_eq!(b.names().last().map(String::as_str), Some("CMD1"));
        assert!(a == b.select(&names).unwrap(), "{f} differs");
    }
}

/// `x` delayed by `delay` samples, `y[k] = x(k - delay)`, by a Kaiser-windowed sinc of
/// 129 taps (zero beyond the record): a recorder that samples between the controller's
/// samples. (The test's own interpolator, not the one twr corrects with.)
fn delayed(x: &[f64], delay: f64) -> Vec<f64> {
    // y[k] = sum_j x[k - j] h(j - delay), the same taps at every sample.
    let taps = delayed_taps(delay);
    (0..x.len() as i64)
        .map(|k| {
            taps.iter()
                .filter_map(|&(j, h)| Some(*x.get(usize::try_from(k - j).ok()?)? * h))
                .sum()
        })
        .collect()
}

/// The taps `(j, h(j - delay))` of [`delayed`]: 129, Kaiser (beta 8) windowed sinc.
fn delayed_taps(delay: f64) -> Vec<(i64, f64)> {
    let half = 64i64;
    let bessel_i0 = |v: f64| {
        let (mut sum, mut term) = (1.0, 1.0);
        for k in 1..50 {
            term *= (v / (2.0 * k as f64)).powi(2);
            sum += term;
        }
        sum
    };
    let beta = 8.0;
    (-half..=half)
        .map(|j| {
            let t = j as f64 - delay;
            let sinc = if t == 0.0 {
                1.0
            } else {
                (std::f64::consts::PI * t).sin() / (std::f64::consts::PI * t)
            };
            let r = (t / (half as f64 + 1.0)).clamp(-1.0, 1.0);
            (
                j,
                sinc * bessel_i0(beta * (1.0 - r * r).sqrt()) / bessel_i0(beta),
            )
        })
        .collect()
}

#[test]
fn a_recorder_whose_sub_sample_timing_moves_is_warned_of_and_accepted() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let (cfg, files) = config(ALIGN);
    let dir = w.join("s");
    init_pair(&cfg, &files, w, &dir).unwrap();
    let fs = offline::read_state(&dir).unwrap().awaiting.unwrap().fs;
    // SI: a copy on the controller's clock, exact.
    let rec = record_long(&dir, w, 200, 200, volts);
    let out = offline::next(&dir, &rec, &NextOptions::default()).unwrap();
    let f0 = out.aligned.unwrap().fraction.unwrap();
    assert!(f0.abs() < 1e-6, "{f0}");
    assert!(out.aligned.unwrap().drift.unwrap().abs() < 1e-6);
    assert_eq!(out.timing_warning, None);
    // Update 1: the copy 0.02 samples later, within MAX_SUBSAMPLE_SHIFT: no warning.
    let rec = record_long(&dir, w, 300, 200, |d| volts(&delayed(d, 0.02)));
    let out = offline::next(&dir, &rec, &NextOptions::default()).unwrap();
    let f1 = out.aligned.unwrap().fraction.unwrap();
    assert!((f1 - 0.02).abs() < 2e-3, "{f1}");
    assert_eq!(out.timing_warning, None);
    // Update 2: 0.3 samples later, as a recorder on a clock of its own would: accepted,
    // with the shift and what it costs in phase at the top of the SI band.
    let rec = record_long(&dir, w, 250, 200, |d| volts(&delayed(d, 0.3)));
    let out = offline::next(&dir, &rec, &NextOptions::default()).unwrap();
    let f2 = out.aligned.unwrap().fraction.unwrap();
    assert!((f2 - 0.3).abs() < 2e-3, "{f2}");
    let warning = out.timing_warning.expect("warned");
    let degrees = 360.0 * f2 * cfg.si.band.1 / fs;
    assert!(
        warning.contains(&format!(
            "a shift of {} samples, {degrees:.1} degrees of phase at {} Hz",
            offline::lag_text(f2 - f0),
            cfg.si.band.1
        )) && warning.contains("record on the controller's sample clock")
            && warning.contains("+0.000 at identification"),
        "{warning}"
    );
    assert_eq!(out.accepted.to_string(), "update 2");
    const { assert!(offline::MAX_SUBSAMPLE_SHIFT > 0.02 && offline::MAX_SUBSAMPLE_SHIFT < 0.3) };
    // The delays are in offline.json.
    let st = offline::read_state(&dir).unwrap();
    let kept: Vec<f64> = st
        .accepted
        .iter()
        .map(|a| a.aligned.unwrap().fraction.unwrap())
        .collect();
    assert_eq!(kept, [f0, f1, f2]);
    // Update 3: a recorder clock 20 ppm fast, the copy 0.1 samples late at the start
    // and later by 2e-5 of a sample per sample (0.24 samples a half over this drive of
    // 23552): warned of as a drift, with its rate.
    let n = st.awaiting.as_ref().unwrap().samples;
    let rec = record_long(&dir, w, 250, 200, |d| volts(&drifted(d, 0.1, 2e-5)));
    let out = offline::next(&dir, &rec, &NextOptions::default()).unwrap();
    let drift = out.aligned.unwrap().drift.unwrap();
    // Each half's lag is that at its centre of energy; the drive's fade in and out pull
    // those towards the middle (measured: 0.2329 for 0.2355).
    let want = 2e-5 * (n / 2) as f64;
    assert!((drift - want).abs() < 0.03 * want, "{drift} vs {want}");
    let warning = out.timing_warning.expect("warned");
    assert!(
        warning.contains("samples more in the second half of the drive than in the first: its clock runs 20 ppm faster than the controller's"),
        "{warning}"
    );
}

/// `x` read at `k - d0 - rate k`: a recorder whose clock runs `rate` faster than the
/// controller's (its samples closer together, so its lag grows; the test's own
/// Kaiser-windowed sinc, its taps per fraction of a sample in steps of 1/4096).
fn drifted(x: &[f64], d0: f64, rate: f64) -> Vec<f64> {
    let mut taps: BTreeMap<i64, Vec<(i64, f64)>> = BTreeMap::new();
    (0..x.len())
        .map(|k| {
            let lag = d0 + rate * k as f64;
            let whole = lag.floor();
            let step = ((lag - whole) * 4096.0).round() as i64;
            let tap = taps
                .entry(step)
                .or_insert_with(|| delayed_taps(step as f64 / 4096.0));
            tap.iter()
                .filter_map(|&(j, h)| {
                    let m = usize::try_from(k as i64 - whole as i64 - j).ok()?;
                    Some(*x.get(m)? * h)
                })
                .sum()
        })
        .collect()
}

/// A recording by a recorder on a clock of its own: every channel of the response to
/// the awaiting drive and the copy of the command sampled `lag` samples late at the
/// drive's start and `rate` more per sample (a clock that much fast), with 200 samples
/// of hum before and after.
fn record_async(dir: &Path, work: &Path, lag: f64, rate: f64, k: usize) -> PathBuf {
    let r = twr_formats::read_signals(&respond(dir, work, "csv"), None).unwrap();
    let st = offline::read_state(dir).unwrap();
    let d = twr_formats::read_signals(&dir.join(&st.awaiting.unwrap().file), None).unwrap();
    // The lag at the drive's first sample, 200 samples into the recording.
    let late = |x: &[f64]| match rate {
        0.0 => delayed(x, lag),
        r => drifted(x, lag - 200.0 * r, r),
    };
    let mut data: Vec<Vec<f64>> = (0..r.n_channels())
        .map(|c| late(&hummed(r.channel(c), 200, 200, c)))
        .collect();
    data.push(late(&hummed(&volts(d.by_name("a1").unwrap()), 200, 200, 9)));
    let mut names = r.names().to_vec();
    names.push("CMD1".into());
    let mut units = r.units().to_vec();
    units.push("V".into());
    let s = Signals::new(r.fs(), names, units, data).unwrap();
    write(&work.join(format!("async_{k}.csv")), &s)
}

/// [`ALIGN`] with `resample = true`.
fn resample_align() -> String {
    ALIGN.replace("drive = \"a1\" }", "drive = \"a1\", resample = true }")
}

/// The same session recorded three ways: on the controller's clock (`sync`), and by a
/// recorder starting `lags[k]` samples late at play `k` with a clock `rate` fast, taken
/// as recorded (`as_recorded`) and with `align.resample` (`resampled`). `check` sees
/// every step's outcome; returns each session's errors after its last update.
fn recorded_three_ways(
    w: &Path,
    lags: [f64; 6],
    rate: f64,
    check: impl Fn(&str, usize, &offline::NextOutcome),
) -> [BTreeMap<String, f64>; 3] {
    ["sync", "as_recorded", "resampled"].map(|name| {
        let align = if name == "resampled" {
            resample_align()
        } else {
            ALIGN.to_string()
        };
        let (cfg, files) = config(&align);
        assert_eq!(files.align.as_ref().unwrap().resample, name == "resampled");
        let dir = w.join(name);
        init_pair(&cfg, &files, w, &dir).unwrap();
        let mut k = 0;
        while offline::read_state(&dir).unwrap().awaiting.is_some() {
            let (lag, r) = if name == "sync" {
                (0.0, 0.0)
            } else {
                (lags[k], rate)
            };
            let rec = record_async(&dir, w, lag, r, k);
            let out = offline::next(&dir, &rec, &NextOptions::default()).unwrap();
            check(name, k, &out);
            k += 1;
        }
        let h = summary(&dir).history;
        assert_eq!(h.len(), 5);
        h.last().unwrap().errors.clone()
    })
}

#[test]
fn an_asynchronous_recorder_is_brought_to_the_identifications_timing_with_resample() {
    let tmp = tempfile::tempdir().unwrap();
    // The same plays recorded on the controller's clock, and late by another fraction
    // of a sample each, taken as recorded and resampled.
    let lags = [0.2, -0.35, 0.45, -0.1, 0.3, -0.45];
    let last = recorded_three_ways(tmp.path(), lags, 0.0, |name, k, out| {
        let a = out.aligned.unwrap();
        let lag = if name == "sync" { 0.0 } else { lags[k] };
        assert!(
            (a.fraction.unwrap() - lag).abs() < 2e-3,
            "{name} {k}: {a:?}"
        );
        // Warned of where taken as recorded, not where resampled.
        assert_eq!(
            out.timing_warning.is_some(),
            name == "as_recorded" && k > 0,
            "{name} {k}"
        );
        if name == "resampled" {
            match k {
                0 => assert_eq!(a.shifted, None, "the identification is the reference"),
                _ => assert!(
                    (a.shifted.unwrap() - (lag - lags[0])).abs() < 3e-3,
                    "{:?} {lag}",
                    a.shifted
                ),
            }
        }
    });
    // After 5 updates (measured: Z 0.754 % on the controller's clock, 1.556 % as
    // recorded, 0.754 % resampled; P 0.417, 0.418, 0.418 %).
    let [sync, as_recorded, resampled] = &last;
    let near = |a: f64, b: f64, rel: f64| (a - b).abs() <= rel * b;
    assert!(as_recorded["Z"] > 1.5 * sync["Z"], "{last:?}");
    assert!(near(resampled["Z"], sync["Z"], 0.01), "{last:?}");
    assert!(near(resampled["P"], sync["P"], 0.01), "{last:?}");
}

#[test]
fn a_recorder_clock_of_another_rate_is_read_to_the_controllers_rate_with_resample() {
    let tmp = tempfile::tempdir().unwrap();
    // Six plays by a recorder clock 50 ppm fast (the lag grows by 1.2 samples over a
    // drive), each started at another point between two samples.
    let lags = [0.2, -0.35, 0.45, -0.1, 0.3, -0.45];
    let rate = 5e-5;
    let last = recorded_three_ways(tmp.path(), lags, rate, |name, k, out| {
        if name == "sync" {
            return;
        }
        let a = out.aligned.unwrap();
        let got = a.rate.unwrap();
        assert!((got - rate).abs() < 0.03 * rate, "{name} {k}: rate {got}");
        // Warned of the drift where taken as recorded; corrected where resampled.
        assert_eq!(
            a.corrected_rate.is_some(),
            name == "resampled",
            "{name} {k}"
        );
        let warned = out.timing_warning.clone().unwrap_or_default();
        assert_eq!(
            warned.contains("ppm faster"),
            name == "as_recorded",
            "{warned}"
        );
    });
    // After 5 updates (measured: Z 0.754 % on the controller's clock, 1.035 % as
    // recorded, 0.755 % resampled; P 0.417, 0.415, 0.415 %).
    let [sync, as_recorded, resampled] = &last;
    let near = |a: f64, b: f64, rel: f64| (a - b).abs() <= rel * b;
    assert!(as_recorded["Z"] > 1.3 * sync["Z"], "{last:?}");
    assert!(near(resampled["Z"], sync["Z"], 0.01), "{last:?}");
    assert!(near(resampled["P"], sync["P"], 0.02), "{last:?}");
}

#[test]
fn resample_refuses_short_margins_reads_across_a_cut_sample_and_judges_duplicates_as_recorded() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let (cfg, files) = config(&resample_align());
    let dir = w.join("s");
    init_pair(&cfg, &files, w, &dir).unwrap();
    // SI late by 0.49 samples.
    let si = record_async(&dir, w, 0.49, 0.0, 0);
    let out = offline::next(&dir, &si, &NextOptions::default()).unwrap();
    assert!((out.aligned.unwrap().fraction.unwrap() - 0.49).abs() < 2e-3);
    assert_eq!(
        out.aligned.unwrap().shifted,
        None,
        "the reference is read as recorded"
    );
    // Update 1, 0.3 samples late: with fewer than 64 samples before the drive it cannot
    // be read to another timing from recorded samples.
    let good = record_async(&dir, w, 0.3, 0.0, 1);
    let r = twr_formats::read_signals(&good, None).unwrap();
    let short = write(&w.join("short.csv"), &r.slice(170, r.len()));
    refused(
        &dir,
        &short,
        "has 30 before the drive and 200 after it: start the recorder earlier",
    );
    // 0.51 samples late: cut at the next sample, -0.49 beyond it, and read 0.98
    // samples earlier to the identification's timing (not warned of: resampled).
    let late = record_async(&dir, w, 0.51, 0.0, 2);
    let out = offline::next(&dir, &late, &NextOptions::default()).unwrap();
    let a = out.aligned.unwrap();
    assert!((a.fraction.unwrap() + 0.49).abs() < 2e-3, "{a:?}");
    assert!((a.shifted.unwrap() + 0.98).abs() < 4e-3, "{a:?}");
    assert_eq!(out.timing_warning, None);
    // That recording again with another lead, for update 2: read to another timing
    // for the engine, but judged as recorded, and refused as the duplicate it is.
    let s1 = twr_formats::read_signals(&late, None).unwrap();
    let lead: Vec<Vec<f64>> = s1
        .data()
        .iter()
        .map(|c| [vec![c[0]; 7], c.clone()].concat())
        .collect();
    let again = Signals::new(s1.fs(), s1.names().to_vec(), s1.units().to_vec(), lead).unwrap();
    refused(
        &dir,
        &write(&w.join("again.csv"), &again),
        "duplicate: the same data as the response accepted for update 1",
    );
}

#[test]
fn taken_as_recorded_a_lag_cut_at_the_other_neighbour_is_warned_of_as_a_sample_apart() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let (cfg, files) = config(ALIGN);
    let dir = w.join("s");
    init_pair(&cfg, &files, w, &dir).unwrap();
    let si = record_async(&dir, w, 0.49, 0.0, 0);
    offline::next(&dir, &si, &NextOptions::default()).unwrap();
    // 0.51 late: cut a sample later, -0.49 beyond it; the engine sees a response 0.98
    // samples earlier than the identification's.
    let late = record_async(&dir, w, 0.51, 0.0, 1);
    let out = offline::next(&dir, &late, &NextOptions::default()).unwrap();
    let warning = out.timing_warning.expect("warned");
    assert!(warning.contains("a shift of -0.98"), "{warning}");
}

#[test]
fn recordings_without_a_clean_copy_of_the_drive_are_refused_and_change_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let (cfg, files) = config(ALIGN);
    let dir = w.join("s");
    init_pair(&cfg, &files, w, &dir).unwrap();
    let good = record_long(&dir, w, 100, 100, volts);
    let r = twr_formats::read_signals(&good, None).unwrap();
    let n = r.len() - 200;
    assert_eq!(
        n,
        offline::read_state(&dir).unwrap().awaiting.unwrap().samples
    );

    // Stopped before the drive ended.
    let short = write(&w.join("short.csv"), &r.slice(100, 100 + n - 10));
    refused(&dir, &short, &format!("{} samples (", n - 10));
    refused(
        &dir,
        &short,
        "the recorder must start before the drive and stop after it",
    );
    // No copy of the command.
    let names: Vec<&str> = ["a1", "a2", "a1_true", "a2_true"].to_vec();
    let without = write(&w.join("without.csv"), &r.select(&names).unwrap());
    refused(
        &dir,
        &without,
        "no channel 'CMD1', the copy of drive 'a1' that [files].align cuts the recording at (the file has: a1, a2, a1_true, a2_true)",
    );
    // Inverted wiring.
    let inv = with_channel(&r, 4, |c| c.iter_mut().for_each(|v| *v = -*v));
    let inv = write(&w.join("inverted.csv"), &inv);
    refused(
        &dir,
        &inv,
        "it holds the drive inverted (correlation -1.000000 at sample 100 (",
    );
    // Another drive's command: a time-reversed copy.
    let other = with_channel(&r, 4, |c| c.reverse());
    let other = write(&w.join("other.csv"), &other);
    refused(&dir, &other, "channel 'CMD1' is no copy of drive 'a1' ([files].align): its best correlation with it is 0.");
    // A channel that is the response, not the command.
    let resp = with_channel(&r, 4, |c| *c = r.channel(1).to_vec());
    let resp = write(&w.join("resp_as_cmd.csv"), &resp);
    refused(&dir, &resp, "is no copy of drive 'a1'");
    // The drive played twice in one recording.
    let twice = {
        let d: Vec<Vec<f64>> = r
            .data()
            .iter()
            .map(|c| {
                let mut v = c[100..100 + n].to_vec();
                v.extend_from_slice(&c[..50]);
                v.extend_from_slice(&c[100..100 + n]);
                v
            })
            .collect();
        Signals::new(r.fs(), r.names().to_vec(), r.units().to_vec(), d).unwrap()
    };
    let twice = write(&w.join("twice.csv"), &twice);
    refused(
        &dir,
        &twice,
        "ambiguous cut: drive 'a1' fits channel 'CMD1' at sample ",
    );
    refused(&dir, &twice, "the recording holds the drive twice");
    // A recorder started 3 samples after the noise drive: no fit reaches a copy's,
    // and the message says where the best one was.
    let late = write(&w.join("late.csv"), &r.slice(103, r.len()));
    refused(
        &dir,
        &late,
        "at the recording's first sample: did the recorder start after the drive?",
    );
    // Clipping before the drive started is not the response's: a flat top at the
    // record's peak in the lead is taken, the same inside the cut is refused, named by
    // its sample in the file given (the cut starts at 100).
    let peak = r.channel(0).iter().fold(0.0f64, |m, v| m.max(v.abs())) * 1.5;
    let lead_top = with_channel(&r, 0, |c| c[20..30].fill(peak));
    let in_top = with_channel(&r, 0, |c| c[500..510].fill(peak));
    let in_top = write(&w.join("in_top.csv"), &in_top);
    refused(
        &dir,
        &in_top,
        "for 10 consecutive samples from sample 500 (0.488 s)",
    );
    let lead_top = write(&w.join("lead_top.csv"), &lead_top);
    let out = offline::next(&dir, &lead_top, &NextOptions::default()).unwrap();
    assert_eq!(out.aligned.unwrap().offset, 100);
    // An update's drive (the sine target's) fits a recording that started 3 samples
    // late almost as well as a copy, at its first sample: refused.
    let u1 = twr_formats::read_signals(&record_long(&dir, w, 100, 100, volts), None).unwrap();
    let late = write(&w.join("late_u1.csv"), &u1.slice(103, u1.len()));
    refused(&dir, &late, "best at the recording's first sample: the recorder probably started after the drive (correlation 0.99");
    let early = write(&w.join("early_u1.csv"), &u1.slice(0, u1.len() - 103));
    refused(
        &dir,
        &early,
        "the recorder probably stopped before the drive's end",
    );
}

#[test]
fn a_recording_longer_than_its_drive_without_align_is_refused_naming_align() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let (cfg, files) = config("[files]\ndrive_format = \"csv\"\n");
    let dir = w.join("s");
    init_pair(&cfg, &files, w, &dir).unwrap();
    let long = record_long(&dir, w, 10, 10, volts);
    refused(&dir, &long, "is cut to the drive with [files].align");
}

#[test]
fn init_refuses_an_align_naming_no_drive_channel_or_a_response_channel() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let (cfg, _) = config("");
    for (files, want) in [
        (
            "[files]\nalign = { channel = \"CMD\", drive = \"a3\" }\n",
            "files.align.drive = 'a3': not a drive channel of the session (they are: a1, a2)",
        ),
        (
            "[files]\nalign = { channel = \"a2_true\", drive = \"a1\" }\n",
            "files.align.channel = 'a2_true': a channel the session reads as a response",
        ),
        (
            "[files]\nalign = { channel = \" \", drive = \"a1\" }\n",
            "files.align.channel = ' '",
        ),
    ] {
        let (_, f) = config(files);
        let d = w.join("s");
        let e = init_pair(&cfg, &f, w, &d).unwrap_err();
        assert!(e.to_string().contains(want), "{e}");
        assert!(!d.exists());
    }
    let e =
        twr_session::config::config_from_str("[files]\nalign = { channel = \"C\" }\n", "t.toml")
            .unwrap_err();
    assert!(e.to_string().contains("drive"), "{e}");
}

#[test]
fn a_changed_configuration_that_reads_the_command_copy_as_a_response_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    let (cfg, files) = config(ALIGN);
    let dir = w.join("s");
    init_pair(&cfg, &files, w, &dir).unwrap();
    // A monitor on the copy's channel, accepted as a configuration change.
    let path = dir.join("config.toml");
    let mut t: toml::Table = toml::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let space = t
        .get_mut("space")
        .and_then(|v| v.as_table_mut())
        .expect("[space]");
    space.insert(
        "monitors".into(),
        toml::Value::Table(toml::toml! { cmd = ["CMD1", "a2_true"] }),
    );
    std::fs::write(&path, toml::to_string(&t).unwrap()).unwrap();
    let rec = record_long(&dir, w, 100, 100, volts);
    let before = snapshot(&dir);
    let opts = NextOptions {
        accept_config_change: true,
        ..NextOptions::default()
    };
    let e = offline::next(&dir, &rec, &opts).unwrap_err().to_string();
    assert!(
        e.contains("files.align.channel = 'CMD1': a channel the session reads as a response"),
        "{e}"
    );
    assert!(snapshot(&dir) == before);
}

#[test]
fn a_session_answered_with_universal_files_converges_like_the_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (cfg, files) = config("[files]\ndrive_format = \"csv\"\n");
    let reference = run_reference(&cfg, &tmp.path().join("run"));
    let dir = tmp.path().join("offline");
    init_pair(&cfg, &files, tmp.path(), &dir).unwrap();
    assert_eq!(drive_all(&dir, tmp.path(), "uff"), 6);
    assert!(dir.join("update_005/recorded.uff").is_file());
    let s = summary(&dir);
    assert_eq!(s.history.len(), reference.history.len());
    // 13 significant digits in the file: the errors agree to far below their size.
    for (a, b) in s.history.iter().zip(&reference.history) {
        assert!(
            (a.error - b.error).abs() < 1e-9 * b.error,
            "{} vs {}",
            a.error,
            b.error
        );
    }
}
