//! Offline iteration end to end, driven only through the `twr` binary: `twr session
//! init | next | status`, with the virtual rig playing each drive file in between
//! (`twr simulate`), against `twr run` on the same configuration. The rig's noise is
//! off (the presets' default), so both are deterministic; with noise on, `twr run`
//! seeds the rig's noise per play and `twr simulate` would need that play index.

mod common;

use common::fixtures::{fade, sine, write_record, Config};
use common::folders::{assert_refusal, files, refused as refused_in};
use common::session::{awaiting, simulate, simulate_with};
use common::{json, ok, s, twr};
use std::path::{Path, PathBuf};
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

/// A 10 s, 5 Hz, 1 mm sine on Z with 1 s raised-cosine fades, at 1024 Hz.
fn write_target(path: &Path) {
    let n = 10 * 1024;
    let z = sine(n, 1024.0, 5.0, 1.0, 0.0);
    let z = z
        .iter()
        .enumerate()
        .map(|(i, v)| fade(i, n, 1024) * v)
        .collect();
    write_record(path, 1024.0, &["Z"], &["mm"], vec![z]);
}

/// The two-stage run on rig F of the target file (3 updates on Z, 2 on P), from the
/// usual small run.
fn config() -> Config {
    Config::base()
        .set("", "strategy = \"two-stage\"")
        .set("", "seed = 5")
        .set("rig", "preset = \"F\"")
        .target_file("target.csv")
        .set("si", "averages = 10")
        .unset("iteration", "updates")
        .set("iteration.two_stage", "z_updates = 3")
        .set("iteration.two_stage", "p_updates = 2")
}

/// `twr session next DIR --response RESP` is refused (exit 3), saying so and `want`,
/// and leaves the session folder as it was.
fn refused(dir: &Path, resp: &Path, want: &str) {
    let args = ["session", "next", s(dir), "--response", s(resp)];
    refused_in(dir, &args, 3, &["refused", want]);
}

/// `twr simulate --rig F` of the drive the session `dir` awaits, into `out`; returns the
/// drive's path.
fn play(dir: &Path, out: &Path) -> PathBuf {
    let drive = dir.join(awaiting(dir).unwrap());
    simulate("F", &drive, out);
    drive
}

/// A temporary workspace holding the target `target.csv`.
fn workspace() -> tempfile::TempDir {
    let tmp = tempfile::tempdir().unwrap();
    write_target(&tmp.path().join("target.csv"));
    tmp
}

/// [`config`] with the `[files]` line `line`.
fn with_files(line: &str) -> String {
    config().set("files", line).text()
}

/// Writes `text` to `w/NAME.toml` and starts a session of it in `w/NAME` with CSV
/// drive files (`twr -q session init ... --format csv`).
fn csv_session(w: &Path, name: &str, text: &str) -> PathBuf {
    let cfg = w.join(format!("{name}.toml"));
    std::fs::write(&cfg, text).unwrap();
    let dir = w.join(name);
    ok(&["-q", "session", "init", s(&cfg), s(&dir), "--format", "csv"]);
    dir
}

#[test]
fn a_session_through_files_gives_the_result_of_twr_run() {
    let tmp = workspace();
    let w = tmp.path();
    let cfg = w.join("twr.toml");
    config().write(&cfg);
    let run_dir = w.join("run");
    ok(&["run", s(&cfg), "--out", s(&run_dir)]);

    let dir = w.join("offline");
    let out = ok(&["session", "init", s(&cfg), s(&dir), "--format", "csv"]);
    assert!(
        out.contains("si/drive.csv") && out.contains("record: channels a1, a2"),
        "{out}"
    );

    let mut k = 0;
    while awaiting(&dir).is_some() {
        let resp = w.join(format!("resp_{k}.csv"));
        play(&dir, &resp);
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
    let tmp = workspace();
    let w = tmp.path();
    let cfg = w.join("twr.toml");
    let text = config()
        .set("iteration.two_stage", "z_updates = 2")
        .set("iteration.two_stage", "p_updates = 1")
        .set("files", "drive_format = \"drv\"")
        .set("files", "drive_units = \"mm\"")
        .text();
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
    while awaiting(&dir).is_some() {
        let resp = w.join(format!("resp_{k}.rsp"));
        play(&dir, &resp);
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
    let tmp = workspace();
    let w = tmp.path();
    let dir = csv_session(w, "offline", &config().text());
    let o = twr(&["session", "undo", s(&dir)]);
    assert_refusal(&o, 3, &["nothing to take back"]);

    let play = |k: usize| {
        let resp = w.join(format!("resp_{k}.csv"));
        let drive = dir.join(awaiting(&dir).unwrap());
        simulate_with("F", &drive, &resp, &["--force"]);
        resp
    };
    let si = play(0);
    ok(&["-q", "session", "next", s(&dir), "--response", s(&si)]);
    let u1 = play(1);
    let before = files(&dir);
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
    let mut now = files(&dir);
    let mut was = before;
    now.remove(Path::new("report.html"));
    was.remove(Path::new("report.html"));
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
    let longer = Signals::new(r.fs(), names, units, data).unwrap();
    twr_formats::write_signals(out, &longer).unwrap();
}

#[test]
fn session_next_cuts_a_longer_recording_at_its_copy_of_the_command() {
    let tmp = workspace();
    let w = tmp.path();
    let text = with_files("align = { channel = \"CMD\", drive = \"a1\" }");
    let dir = csv_session(w, "offline", &text);
    let resp = w.join("resp.csv");
    let file = play(&dir, &resp);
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
    let tmp = workspace();
    let w = tmp.path();
    // The same session taken as recorded and with resample: the same drives, so the
    // same recordings answer both.
    let dirs: Vec<PathBuf> = [("as_recorded", ""), ("resampled", ", resample = true")]
        .iter()
        .map(|(name, extra)| {
            let align = format!("align = {{ channel = \"CMD\", drive = \"a1\"{extra} }}");
            csv_session(w, name, &with_files(&align))
        })
        .collect();
    let respond = |k: usize, late: f64| -> PathBuf {
        let resp = w.join(format!("resp{k}.csv"));
        let file = play(&dirs[0], &resp);
        let long = w.join(format!("long{k}.csv"));
        recorded_longer(&resp, &file, 300, &long);
        // Every channel sampled `late` samples late (a recorder on a clock of its own).
        let r = twr_formats::read_signals(&long, None).unwrap();
        let data: Vec<Vec<f64>> = r
            .data()
            .iter()
            .map(|c| twr_core::align::fractional_shift(c, 0, c.len(), -late))
            .collect();
        let late = Signals::new(r.fs(), r.names().to_vec(), r.units().to_vec(), data).unwrap();
        twr_formats::write_signals(&long, &late).unwrap();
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
