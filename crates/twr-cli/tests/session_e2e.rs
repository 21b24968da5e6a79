//! Offline iteration end to end, driven only through the `twr` binary: `twr session
//! init | next | status`, with the virtual rig playing each drive file in between
//! (`twr simulate`), against `twr run` on the same configuration. The rig's noise is
//! off (the presets' default), so both are deterministic; with noise on, `twr run`
//! seeds the rig's noise per play and `twr simulate` would need that play index.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use twr_core::Signals;

// The subcommand module compiles on its own (it uses only library crates): check its
// clap definitions here too.
#[allow(dead_code)]
#[path = "../src/cmd_session.rs"]
mod cmd_session;

#[test]
fn session_arguments_are_well_formed() {
    use clap::{CommandFactory, Parser};
    #[derive(Parser)]
    struct Cli {
        #[command(subcommand)]
        cmd: cmd_session::SessionCommand,
    }
    Cli::command().debug_assert();
    let c = Cli::try_parse_from(["t", "next", "dir", "--response", "r.rsp"]).unwrap();
    assert!(
        matches!(c.cmd, cmd_session::SessionCommand::Next(ref a) if a.response == Path::new("r.rsp"))
    );
}

fn twr(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_twr"))
        .args(args)
        .output()
        .expect("twr runs")
}

fn ok(args: &[&str]) -> String {
    let o = twr(args);
    assert!(
        o.status.success(),
        "twr {} failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// A 10 s, 5 Hz, 1 mm sine on Z with 1 s raised-cosine fades, at 1024 Hz.
fn write_target(path: &Path) {
    let fs = 1024.0;
    let n = 10 * 1024;
    let fade = 1024;
    let z: Vec<f64> = (0..n)
        .map(|i| {
            let w = if i < fade {
                0.5 - 0.5 * (std::f64::consts::PI * i as f64 / fade as f64).cos()
            } else if i >= n - fade {
                0.5 - 0.5 * (std::f64::consts::PI * (n - 1 - i) as f64 / fade as f64).cos()
            } else {
                1.0
            };
            w * 1.0 * (2.0 * std::f64::consts::PI * 5.0 * i as f64 / fs).sin()
        })
        .collect();
    let t = Signals::new(fs, vec!["Z".into()], vec!["mm".into()], vec![z]).unwrap();
    twr_formats::write_signals(path, &t).unwrap();
}

const CONFIG: &str = r#"
strategy = "two-stage"
seed = 5
[rig]
preset = "F"
[target]
file = "target.csv"
[si]
averages = 10
[iteration.two_stage]
z_updates = 3
p_updates = 2
"#;

fn snapshot(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(d: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else {
                out.insert(p.clone(), std::fs::read(&p).unwrap());
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, &mut out);
    out
}

fn awaiting(dir: &Path) -> Option<String> {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("offline.json")).unwrap()).unwrap();
    v["awaiting"]["file"].as_str().map(str::to_string)
}

fn refused(dir: &Path, resp: &Path, want: &str) {
    let before = snapshot(dir);
    let o = twr(&["session", "next", s(dir), "--response", s(resp)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "accepted {}", resp.display());
    assert!(
        err.contains("refused") && err.contains(want),
        "expected '{want}' in: {err}"
    );
    assert!(
        snapshot(dir) == before,
        "a refused response changed the folder: {err}"
    );
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn a_session_through_files_gives_the_result_of_twr_run() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    write_target(&w.join("target.csv"));
    let cfg = w.join("twr.toml");
    std::fs::write(&cfg, CONFIG).unwrap();
    let run_dir = w.join("run");
    ok(&["run", s(&cfg), "--out", s(&run_dir)]);

    let dir = w.join("offline");
    let out = ok(&["session", "init", s(&cfg), s(&dir), "--format", "csv"]);
    assert!(
        out.contains("si/drive.csv") && out.contains("record: channels a1, a2"),
        "{out}"
    );

    let mut k = 0;
    while let Some(file) = awaiting(&dir) {
        let resp = w.join(format!("resp_{k}.csv"));
        ok(&[
            "simulate",
            "--rig",
            "F",
            "--drive",
            s(&dir.join(&file)),
            "--out",
            s(&resp),
        ]);
        if k == 0 {
            // A recorder that names its channels otherwise is refused.
            let r = twr_formats::read_signals(&resp, None).unwrap();
            let mut names = r.names().to_vec();
            names[1] = "LVDT_R".into();
            let bad = w.join("names.csv");
            twr_formats::write_signals(&bad, &r.renamed(names).unwrap()).unwrap();
            refused(&dir, &bad, "no channel 'a2'");
        }
        if k == 2 {
            // Update 1's response again, for update 2.
            refused(&dir, &w.join("resp_1.csv"), "duplicate");
        }
        let o = ok(&["session", "next", s(&dir), "--response", s(&resp)]);
        assert!(o.contains("accepted"), "{o}");
        k += 1;
        assert!(k < 20, "the session does not stop");
    }
    assert_eq!(k, 1 + 5);
    let (a, b) = (
        json(&run_dir.join("summary.json")),
        json(&dir.join("summary.json")),
    );
    assert_eq!(a["history"], b["history"]);
    assert_eq!(a["best"], b["best"]);
    assert_eq!(a["stop"], b["stop"]);
    for n in 1..=5 {
        let f = format!("update_{n:03}/drive.csv");
        assert!(
            std::fs::read(run_dir.join(&f)).unwrap() == std::fs::read(dir.join(&f)).unwrap(),
            "{f} differs"
        );
    }
    let e = b["history"][4]["errors"]["Z"].as_f64().unwrap();
    let e1 = b["history"][0]["errors"]["Z"].as_f64().unwrap();
    assert!(e < e1, "Z error {e1} -> {e}");

    let st = ok(&["session", "status", s(&dir)]);
    assert!(st.contains("phase: stopped"), "{st}");
    assert!(st.contains("drive margins (update_005/drive.csv)"), "{st}");
    assert!(st.contains("displacement"), "{st}");
    let js: serde_json::Value =
        serde_json::from_str(&ok(&["session", "status", s(&dir), "--json"])).unwrap();
    assert_eq!(js["history"].as_array().unwrap().len(), 5);

    // Each `session next` refreshed the session's own report.
    let own = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert!(own.contains("<svg"), "{} bytes", own.len());

    // The report reads offline sessions like those of `twr run`.
    let html = w.join("offline.html");
    ok(&["report", s(&dir), "--out", s(&html)]);
    let text = std::fs::read_to_string(&html).unwrap();
    assert!(
        text.len() > 10_000 && text.contains("<svg"),
        "{} bytes",
        text.len()
    );
}

#[test]
fn an_rpc_session_plays_drv_files_in_millimetres() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    write_target(&w.join("target.csv"));
    let cfg = w.join("twr.toml");
    let text = CONFIG.replace(
        "z_updates = 3\np_updates = 2",
        "z_updates = 2\np_updates = 1",
    ) + "[files]\ndrive_format = \"drv\"\ndrive_units = \"mm\"\n";
    std::fs::write(&cfg, text).unwrap();
    let dir = w.join("offline");
    let out = ok(&["session", "init", s(&cfg), s(&dir)]);
    assert!(
        out.contains("si/drive.drv") && out.contains("in mm"),
        "{out}"
    );
    let st = ok(&["session", "status", s(&dir)]);
    assert!(st.contains("phase: identification"), "{st}");
    let mut k = 0;
    while let Some(file) = awaiting(&dir) {
        let resp = w.join(format!("resp_{k}.rsp"));
        ok(&[
            "simulate",
            "--rig",
            "F",
            "--drive",
            s(&dir.join(&file)),
            "--out",
            s(&resp),
        ]);
        ok(&["session", "next", s(&dir), "--response", s(&resp)]);
        k += 1;
        assert!(k < 20);
    }
    assert_eq!(k, 1 + 3);
    let b = json(&dir.join("summary.json"));
    let h = b["history"].as_array().unwrap();
    let z: Vec<f64> = h
        .iter()
        .map(|r| r["errors"]["Z"].as_f64().unwrap())
        .collect();
    assert!(z[1] < z[0], "{z:?}");
}

#[test]
fn session_undo_takes_back_the_last_response() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    write_target(&w.join("target.csv"));
    let cfg = w.join("twr.toml");
    std::fs::write(&cfg, CONFIG).unwrap();
    let dir = w.join("offline");
    ok(&["-q", "session", "init", s(&cfg), s(&dir), "--format", "csv"]);
    let o = twr(&["session", "undo", s(&dir)]);
    assert_eq!(o.status.code(), Some(3));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("nothing to take back"), "{err}");

    let play = |k: usize| {
        let resp = w.join(format!("resp_{k}.csv"));
        let file = awaiting(&dir).unwrap();
        ok(&[
            "simulate",
            "--rig",
            "F",
            "--drive",
            s(&dir.join(&file)),
            "--out",
            s(&resp),
            "--force",
        ]);
        resp
    };
    let si = play(0);
    ok(&["-q", "session", "next", s(&dir), "--response", s(&si)]);
    let u1 = play(1);
    let before = snapshot(&dir);
    ok(&["-q", "session", "next", s(&dir), "--response", s(&u1)]);
    let st = ok(&["session", "status", s(&dir)]);
    assert!(
        st.contains("the response to update 1 can be taken back: twr session undo"),
        "{st}"
    );
    let out = ok(&["session", "undo", s(&dir)]);
    assert!(
        out.contains("took back the response accepted for update 1")
            && out.contains("1 response(s) remain accepted")
            && out.contains("update_001/drive.csv"),
        "{out}"
    );
    // The folder is as before the step, its report rewritten from it.
    let mut now = snapshot(&dir);
    let mut was = before;
    now.remove(&dir.join("report.html"));
    was.remove(&dir.join("report.html"));
    assert!(now == was, "undo left another folder");
    let js: serde_json::Value =
        serde_json::from_str(&ok(&["session", "status", s(&dir), "--json"])).unwrap();
    assert_eq!(js["phase"], "iteration");
    assert_eq!(js["undoable"]["kind"], "si");
    // The same response is taken again (it is no longer a duplicate).
    let o = ok(&["session", "next", s(&dir), "--response", s(&u1)]);
    assert!(o.contains("update 1"), "{o}");
}

/// `resp` as a recorder of its own writes it: `lead` samples before the drive and 200
/// after, each channel at its first and last value, plus the drive's `a1` as `CMD` in mm.
fn recorded_longer(resp: &Path, drive: &Path, lead: usize, out: &Path) {
    let r = twr_formats::read_signals(resp, None).unwrap();
    let d = twr_formats::read_signals(drive, None).unwrap();
    let pad = |x: &[f64]| {
        let mut v = vec![x[0]; lead];
        v.extend_from_slice(x);
        v.extend(std::iter::repeat_n(x[x.len() - 1], 200));
        v
    };
    let mut data: Vec<Vec<f64>> = r.data().iter().map(|c| pad(c)).collect();
    let cmd: Vec<f64> = d.by_name("a1").unwrap().iter().map(|v| v * 1e3).collect();
    data.push(pad(&cmd));
    let mut names = r.names().to_vec();
    names.push("CMD".into());
    let mut units = r.units().to_vec();
    units.push("mm".into());
    let s = Signals::new(r.fs(), names, units, data).unwrap();
    twr_formats::write_signals(out, &s).unwrap();
}

#[test]
fn session_next_cuts_a_longer_recording_at_its_copy_of_the_command() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    write_target(&w.join("target.csv"));
    let cfg = w.join("twr.toml");
    std::fs::write(
        &cfg,
        format!("{CONFIG}[files]\nalign = {{ channel = \"CMD\", drive = \"a1\" }}\n"),
    )
    .unwrap();
    let dir = w.join("offline");
    ok(&["-q", "session", "init", s(&cfg), s(&dir), "--format", "csv"]);
    let file = dir.join(awaiting(&dir).unwrap());
    let resp = w.join("resp.csv");
    ok(&[
        "simulate",
        "--rig",
        "F",
        "--drive",
        s(&file),
        "--out",
        s(&resp),
    ]);
    // The response of the drive's own length lacks the copy.
    refused(&dir, &resp, "no channel 'CMD', the copy of drive 'a1'");
    let long = w.join("long.csv");
    recorded_longer(&resp, &file, 1500, &long);
    let out = ok(&["session", "next", s(&dir), "--response", s(&long)]);
    let n = twr_formats::read_signals(&file, None).unwrap().len();
    assert!(
        out.contains(&format!(
            "cut at sample 1500 (1.465 s) of its {} samples, where its copy of the command correlates 1.000000 with the drive (and lags it by +0.000 samples beyond the cut)",
            n + 1700
        )),
        "{out}"
    );
    let st = json(&dir.join("offline.json"));
    assert_eq!(st["accepted"][0]["aligned"]["offset"], 1500);
    let fraction = st["accepted"][0]["aligned"]["fraction"].as_f64().unwrap();
    assert!(fraction.abs() < 1e-6, "an exact copy: {fraction}");
    let status = ok(&["session", "status", s(&dir)]);
    assert!(
        status.contains(
            "recordings cut to their drives: identification at sample 1500 +0.000 (1.465 s)"
        ),
        "{status}"
    );
    assert!(awaiting(&dir).unwrap().starts_with("update_001"));
}

#[test]
fn session_next_says_how_it_read_a_late_recording_or_warns_of_it() {
    let tmp = tempfile::tempdir().unwrap();
    let w = tmp.path();
    write_target(&w.join("target.csv"));
    // The same session taken as recorded and with resample: the same drives, so the
    // same recordings answer both.
    let mut dirs = Vec::new();
    for (name, extra) in [("as_recorded", ""), ("resampled", ", resample = true")] {
        let cfg = w.join(format!("{name}.toml"));
        std::fs::write(
            &cfg,
            format!("{CONFIG}[files]\nalign = {{ channel = \"CMD\", drive = \"a1\"{extra} }}\n"),
        )
        .unwrap();
        let dir = w.join(name);
        ok(&["-q", "session", "init", s(&cfg), s(&dir), "--format", "csv"]);
        dirs.push(dir);
    }
    let respond = |k: usize, late: f64| -> PathBuf {
        let file = dirs[0].join(awaiting(&dirs[0]).unwrap());
        let resp = w.join(format!("resp{k}.csv"));
        ok(&[
            "simulate",
            "--rig",
            "F",
            "--drive",
            s(&file),
            "--out",
            s(&resp),
        ]);
        let long = w.join(format!("long{k}.csv"));
        recorded_longer(&resp, &file, 300, &long);
        // Every channel sampled `late` samples late (a recorder on a clock of its own).
        let r = twr_formats::read_signals(&long, None).unwrap();
        let data: Vec<Vec<f64>> = r
            .data()
            .iter()
            .map(|c| twr_core::align::fractional_shift(c, 0, c.len(), -late))
            .collect();
        let s = Signals::new(r.fs(), r.names().to_vec(), r.units().to_vec(), data).unwrap();
        twr_formats::write_signals(&long, &s).unwrap();
        long
    };
    let si = respond(0, 0.0);
    for dir in &dirs {
        ok(&["-q", "session", "next", s(dir), "--response", s(&si)]);
    }
    let update = respond(1, 0.3);
    let out = ok(&["session", "next", s(&dirs[0]), "--response", s(&update)]);
    assert!(
        out.contains("(and lags it by +0.300 samples beyond the cut)")
            && out.contains("warning: the recorder's copy of the command lags the drive by +0.300 samples beyond the cut, +0.000 at identification: a shift of +0.300 samples"),
        "{out}"
    );
    let out = ok(&["session", "next", s(&dirs[1]), "--response", s(&update)]);
    assert!(
        out.contains("(and lags it by +0.300 samples beyond the cut; read +0.300 samples later, to the first response's timing ([files].align.resample))")
            && !out.contains("warning"),
        "{out}"
    );
    let st = json(&dirs[1].join("offline.json"));
    let shifted = st["accepted"][1]["aligned"]["shifted"].as_f64().unwrap();
    assert!((shifted - 0.3).abs() < 2e-3, "{shifted}");
}
