//! Session folders: layout, configuration errors, and resume equivalence.

#[path = "../../twr-engine/tests/common/mod.rs"]
mod common;

use common::{copy_dir, pair_description, LinearRig};
use twr_core::{Rig, Signals};
use twr_engine::run::{FnPlayer, Player};
use twr_engine::{PlayId, Strategy};
use twr_session::run as session;
use twr_session::SessionError;
use twr_session::{RunConfig, SessionOptions, Summary};

/// A noisy linear rig whose noise depends only on the play (as the virtual rig's does).
fn player() -> FnPlayer<impl FnMut(PlayId, &Signals) -> Result<Signals, SessionError>> {
    FnPlayer(|id: PlayId, d: &Signals| {
        let mut r = LinearRig::coupled();
        r.noise_rms = 2e-6;
        r.eps = [0.01, -0.01];
        r.plays = id.index() as usize;
        Ok(r.play(d)?)
    })
}

fn config(strategy: Strategy) -> RunConfig {
    let text = format!(
        r#"
strategy = "{}"
seed = 3
[target]
builtin = "sine"
[si]
averages = 12
[iteration]
updates = 5
"#,
        strategy.name()
    );
    RunConfig::from_toml_str(&text, "test.toml").unwrap()
}

fn files(dir: &std::path::Path) -> Vec<String> {
    let mut v: Vec<String> = walk(dir)
        .into_iter()
        .map(|p| p.strip_prefix(dir).unwrap().display().to_string())
        .collect();
    v.sort();
    v
}

fn walk(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}

/// `run_session` of `cfg` on the pair, into `dir` (configuration paths from `base`),
/// interrupted after `stop_after` updates if given.
fn run_on_pair(
    cfg: &RunConfig,
    base: &std::path::Path,
    dir: &std::path::Path,
    stop_after: Option<usize>,
) -> (twr_engine::Outcome, Summary) {
    let opts = SessionOptions {
        stop_after,
        ..Default::default()
    };
    session::run_session(
        cfg,
        base,
        dir,
        Some(&pair_description()),
        &mut player(),
        &opts,
    )
    .unwrap()
}

#[test]
fn a_session_writes_its_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config(Strategy::Modal);
    let (out, summary) = run_on_pair(&cfg, tmp.path(), tmp.path(), None);
    assert_eq!(summary.status, "stopped");
    assert_eq!(summary.updates, 5);
    assert_eq!(out.state.progress.history.len(), 5);
    let f = files(tmp.path());
    for want in [
        "config.toml",
        "target.csv",
        "frf.json",
        "summary.json",
        "si/drive.csv",
        "si/response.csv",
        "si/report.json",
        "update_001/drive.csv",
        "update_001/drive_dofs.csv",
        "update_001/state.json",
        "update_001/response.csv",
        "update_001/metrics.json",
        "update_005/metrics.json",
        // The residual tracked for the drive (robust default), from the second update.
        "update_002/tracked.csv",
        "update_005/tracked.csv",
    ] {
        assert!(f.contains(&want.to_string()), "{want} missing from {f:?}");
    }
    assert!(!f.contains(&"update_001/tracked.csv".to_string()), "{f:?}");
    assert!(!f.iter().any(|n| n.contains(".tmp")), "{f:?}");
    // The configuration as used parses back to the same configuration, its defaulted
    // choices written out (here the control space the rig described).
    let back = RunConfig::load(&tmp.path().join("config.toml")).unwrap();
    assert_eq!(back, cfg.explicit(Some(&pair_description())).unwrap());
    let space = back.space.as_ref().expect("the space is written out");
    assert_eq!(
        space.responses.as_deref(),
        Some(&["a1".to_string(), "a2".to_string()][..])
    );
    let m: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("update_005/metrics.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(m["number"], 5);
    assert!(m["errors"]["Z"].as_f64().unwrap() < 0.05);
}

#[test]
fn unknown_keys_and_bad_values_are_named() {
    let e = RunConfig::from_toml_str("strategy = \"modal\"\n[iteration]\nc3 = 1\n", "x.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("x.toml") && e.contains("c3"), "{e}");
    let e = RunConfig::from_toml_str("strategy = \"sideways\"\n", "x.toml")
        .unwrap_err()
        .to_string();
    assert!(e.contains("sideways") && e.contains("two-stage"), "{e}");
    let cfg = RunConfig::from_toml_str("[target]\nbuiltin = \"gravel\"\n", "x.toml").unwrap();
    let e = cfg
        .load_target(std::path::Path::new("."))
        .unwrap_err()
        .to_string();
    assert!(e.contains("gravel") && e.contains("sine, road"), "{e}");
}

#[test]
fn resume_gives_the_same_result_as_an_uninterrupted_run() {
    for strategy in [Strategy::TwoStage, Strategy::Nonmodal] {
        let a = tempfile::tempdir().unwrap();
        let b = tempfile::tempdir().unwrap();
        let cfg = config(strategy);
        let (_, full) = run_on_pair(&cfg, a.path(), a.path(), None);
        // Interrupted after 3 updates, then resumed (twice: once to 4, once to the end).
        let (_, part) = run_on_pair(&cfg, b.path(), b.path(), Some(3));
        assert_eq!(part.status, "running");
        assert_eq!(part.updates, 3);
        let (_, mid) = session::resume_session(
            b.path(),
            &mut player(),
            &SessionOptions {
                stop_after: Some(4),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(mid.updates, 4);
        let (_, resumed) =
            session::resume_session(b.path(), &mut player(), &SessionOptions::default()).unwrap();
        assert_eq!(resumed.status, "stopped");
        assert_eq!(resumed.history, full.history, "{strategy}");
        assert_eq!(resumed.best, full.best);
        let last = full.updates;
        let d = |dir: &std::path::Path| {
            std::fs::read_to_string(twr_session::layout::update_dir(dir, last).join("drive.csv"))
                .unwrap()
        };
        assert_eq!(d(a.path()), d(b.path()));
        // Resuming a finished session changes nothing.
        let (_, again) =
            session::resume_session(b.path(), &mut player(), &SessionOptions::default()).unwrap();
        assert_eq!(again.history, full.history);
    }
}

#[test]
fn resume_replays_a_proposed_drive_whose_response_was_lost() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let cfg = config(Strategy::ModalZ);
    let (_, full) = run_on_pair(&cfg, a.path(), a.path(), None);
    let (_, _) = run_on_pair(&cfg, b.path(), b.path(), Some(2));
    // A crash after update 3 was proposed and written but before its response: the
    // rig fails on that play. (Deleting the files instead would now be refused: the
    // run's index lists them.)
    let mut inner = player();
    let mut crashing = FnPlayer(|id: PlayId, d: &Signals| {
        if id == PlayId::Update(3) {
            return Err(twr_session::error::config("", "the rig stopped"));
        }
        inner.play(id, d)
    });
    let e =
        session::resume_session(b.path(), &mut crashing, &SessionOptions::default()).unwrap_err();
    assert!(e.to_string().contains("the rig stopped"), "{e}");
    let u3 = twr_session::layout::update_dir(b.path(), 3);
    assert!(u3.join("drive.csv").is_file() && !u3.join("response.csv").exists());
    let (_, resumed) =
        session::resume_session(b.path(), &mut player(), &SessionOptions::default()).unwrap();
    assert_eq!(resumed.history, full.history);
}

/// Copies folder `from` into `to` (created), recursively.
/// A user's session of `updates` updates of `strategy` into `dir`, with `force`.
fn user_run(
    dir: &std::path::Path,
    strategy: Strategy,
    updates: usize,
    force: bool,
) -> Result<Summary, SessionError> {
    let mut cfg = config(strategy);
    cfg.iteration.updates = updates;
    let job = session::NewSession {
        cfg: &cfg,
        base: dir,
        dir,
        rig: Some(&pair_description()),
        opts: &SessionOptions::default(),
        checks: session::Checks::User { force },
    };
    job.run(&mut player(), &mut twr_engine::run::Quiet)
        .map(|(_, s)| s)
}

#[test]
fn force_replaces_an_earlier_session_and_keeps_other_files() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    user_run(&dir, Strategy::Nonmodal, 5, false).unwrap();
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    std::fs::create_dir(dir.join("update_plots")).unwrap();
    std::fs::create_dir(dir.join("update_2024")).unwrap();
    std::fs::write(dir.join("update_2024").join("notes.txt"), "mine").unwrap();
    // Without --force the folder is refused, and nothing in it changes.
    let before = files(&dir);
    let e = user_run(&dir, Strategy::ModalZ, 2, false).unwrap_err();
    assert!(e.to_string().contains("already holds files"), "{e}");
    assert_eq!(files(&dir), before);
    // With it, the earlier session's updates 3-5 go: a resume must not take them for
    // the new session's (it used to continue from update 5 of the nonmodal run).
    let new = user_run(&dir, Strategy::ModalZ, 2, true).unwrap();
    assert_eq!(new.updates, 2);
    assert!(!twr_session::layout::update_dir(&dir, 3).exists());
    assert_eq!(
        std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
        "mine"
    );
    assert!(dir.join("update_plots").is_dir());
    assert!(dir.join("update_2024").join("notes.txt").is_file());
    let (_, resumed) =
        session::resume_session(&dir, &mut player(), &SessionOptions::default()).unwrap();
    assert_eq!(resumed.history, new.history);
    assert_eq!(resumed.strategy, "modal-z");
}

#[test]
fn a_file_is_refused_as_a_session_folder() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("s");
    std::fs::write(&file, "mine").unwrap();
    for force in [false, true] {
        let e = user_run(&file, Strategy::ModalZ, 2, force).unwrap_err();
        assert!(matches!(e, SessionError::Refused { .. }), "{e:?}");
        assert!(e.to_string().contains("is a file, not a folder"), "{e}");
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
}

#[test]
fn resume_takes_only_the_updates_the_index_lists() {
    let tmp = tempfile::tempdir().unwrap();
    let long = tmp.path().join("long");
    let short = tmp.path().join("short");
    user_run(&long, Strategy::Nonmodal, 5, false).unwrap();
    let done = user_run(&short, Strategy::Nonmodal, 2, false).unwrap();
    // Another session's update folders copied in by hand are not this session's.
    for n in 3..=5 {
        copy_dir(
            &twr_session::layout::update_dir(&long, n),
            &twr_session::layout::update_dir(&short, n),
        );
    }
    let (_, resumed) =
        session::resume_session(&short, &mut player(), &SessionOptions::default()).unwrap();
    assert_eq!(resumed.history, done.history);
    assert_eq!(resumed.updates, 2);
}

/// The paper's refinement with the zero-target DOF left without noise of its own
/// (`refine_zero_target_level = 0`: its near-singular S_xx, condition about 4000 here)
/// is a configuration twr reproduces on purpose: it runs, and the SI report warns of
/// the conditioning.
#[test]
fn the_papers_unexcited_refinement_runs_and_warns_of_the_conditioning() {
    let text = r#"
strategy = "modal"
robust = "plain"
seed = 3
[target]
builtin = "sine"
[si]
averages = 12
refine = true
refine_zero_target_level = 0.0
[iteration]
updates = 2
"#;
    let cfg = RunConfig::from_toml_str(text, "test.toml").unwrap();
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    let (_, summary) = run_on_pair(&cfg, &dir, tmp.path(), None);
    assert_eq!(summary.updates, 2);
    assert!(
        summary.si.warnings.iter().any(|w| w.contains("condition")),
        "{:?}",
        summary.si.warnings
    );
}

#[test]
fn force_over_an_offline_session_removes_its_undo_records() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("s");
    let (cfg, files) = twr_session::config::config_from_str(
        "seed = 3\n[target]\nbuiltin = \"sine\"\n[si]\naverages = 12\n[files]\ndrive_format = \"csv\"\n",
        "t.toml",
    )
    .unwrap();
    twr_session::offline::init(&cfg, &files, tmp.path(), &dir, Some(&pair_description())).unwrap();
    let st = twr_session::offline::read_state(&dir).unwrap();
    let drive = twr_formats::read_signals(&dir.join(st.awaiting.unwrap().file), None).unwrap();
    let resp = tmp.path().join("r.csv");
    twr_formats::write_signals(&resp, &LinearRig::coupled().play(&drive).unwrap()).unwrap();
    twr_session::offline::next(&dir, &resp, &Default::default()).unwrap();
    assert!(dir.join(twr_session::layout::UNDO_DIR).is_dir());
    user_run(&dir, Strategy::Modal, 2, true).unwrap();
    assert!(!dir.join(twr_session::layout::UNDO_DIR).exists());
    assert!(!dir.join(twr_session::layout::STATE_FILE).exists());
}
