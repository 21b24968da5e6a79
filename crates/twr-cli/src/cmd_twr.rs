//! `twr run` and `twr demo`: the TWR engine (twr-engine) on the virtual rig (twr-rig),
//! with sessions in folders (twr-session).

use std::path::{Path, PathBuf};
use std::time::{Instant, SystemTime};

use anyhow::{bail, Context, Result};
use clap::Args;
use twr_core::kinematics::DOF6;
use twr_core::Signals;
use twr_engine::run::{FnPlayer, Player};
use twr_engine::{EngineError, PlayId};
use twr_rig::{Overrides, Physics, RigModel, DEFAULT_PRESET, PHYSICS_NAMES};
use twr_session::config::{refuse_unless_accepted, RigSpec};
use twr_session::error::refused;
use twr_session::layout::{CONFIG_FILE, RUN_INFO_FILE, RUN_RECORD, TARGET_FILE};
use twr_session::run::{self as session, Checks, NewSession, SessionOptions};
use twr_session::schema::{RunInfo, Summary};
use twr_session::{Refusal, RunConfig};

use crate::common::{pct, quiet, say, write_json};
use crate::interrupt;
use crate::progress::SessionProgress;

use twr_engine::control::PAIR_DOFS;
use twr_rig::describe::TRUE_VIEW;

/// Arguments of `twr run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The run configuration (TOML; see the twr-session `config` documentation). Not
    /// with --resume, which continues with the session's own config.toml.
    #[arg(conflicts_with = "resume")]
    pub config: Option<PathBuf>,
    /// Session folder to write (default: `<config name>-session` beside the config).
    #[arg(long, conflicts_with = "resume")]
    pub out: Option<PathBuf>,
    /// Continue the session in this folder from its last complete update.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Stop (resumably) after this update.
    #[arg(long, value_name = "N")]
    pub stop_after: Option<usize>,
    /// Write into the session folder even if it already holds files.
    #[arg(long, conflicts_with = "resume")]
    pub force: bool,
    /// With --resume: continue with a config.toml edited since the session started
    /// (the change is recorded in session.json); without it an edited configuration
    /// is refused, naming the key that changed.
    #[arg(long)]
    pub accept_config_change: bool,
}

/// Arguments of `twr demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Session folder to write.
    #[arg(long, default_value = "twr-demo")]
    pub out: PathBuf,
    /// Seed of the SI noise and of the rig's noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Switch the rig's sensor and hydraulic noise on (MODEL.md levels).
    #[arg(long)]
    pub noise: bool,
    /// The virtual rig: a preset (B..F, cube6, cube6-C, ..., cube6-qc) or a rig file.
    #[arg(long, default_value = DEFAULT_PRESET)]
    pub rig: String,
    /// Physics of the 2-DOF table: `linear` (the paper's) or `lab` (orifice flow,
    /// rated-flow saturation, noise, 450 kg payload).
    #[arg(long, value_name = "linear|lab")]
    pub physics: Option<Physics>,
    /// Write into the session folder even if it already holds files.
    #[arg(long)]
    pub force: bool,
}

/// A player on a virtual rig: the rig's noise of play `id` is drawn from stream
/// `id.index()`, so a resumed session meets the same noise as an uninterrupted one.
fn virtual_player(model: &RigModel, seed: u64) -> Result<Box<dyn Player<Error = EngineError>>> {
    let mut rig = model.build(seed).context("building the virtual rig")?;
    Ok(Box::new(FnPlayer(
        move |id: PlayId, d: &Signals| -> Result<Signals, EngineError> {
            rig.set_play(id.index());
            Ok(rig.play(d)?)
        },
    )))
}

/// The virtual rig of a run configuration's `[rig]` (paths relative to `base`): a
/// preset of any kind or a rig file, with the `physics` and `noise` overrides.
fn rig_model(spec: &RigSpec, base: &Path) -> Result<RigModel> {
    let physics = spec
        .physics
        .as_deref()
        .map(|ph| {
            ph.parse::<Physics>().map_err(|_| {
                anyhow::anyhow!(
                    "[rig] physics = \"{ph}\": allowed are {}",
                    PHYSICS_NAMES.join(", ")
                )
            })
        })
        .transpose()?;
    let overrides = Overrides {
        noise: spec.noise,
        physics,
    };
    Ok(RigModel::load(
        &spec.source(base, DEFAULT_PRESET)?,
        &overrides,
    )?)
}

/// The rank of a DOF among the columns of the per-update table: the rigid-body
/// translations, then an actuator pair's DOFs, then the rotations (`X Y Z P Roll Pitch
/// Yaw`); any other DOF after them.
fn dof_rank(dof: &str) -> usize {
    let (translations, rotations) = DOF6.split_at(3);
    translations
        .iter()
        .chain(&PAIR_DOFS)
        .chain(rotations)
        .position(|d| *d == dof)
        .unwrap_or(usize::MAX)
}

/// Prints the per-update table of a session.
fn print_history(s: &Summary) {
    // Columns: every DOF's error as TWR observes it (the engine's own), then the same
    // DOFs in the true-position monitor where the rig has one (an external reference).
    let mut dofs: Vec<String> = s
        .history
        .first()
        .map(|r| r.errors.keys().cloned().collect())
        .unwrap_or_default();
    dofs.sort_by_key(|d| (dof_rank(d), d.clone()));
    // The true-position columns fit for a few DOFs; the report has them all.
    let has_true = dofs.len() <= 3 && s.history.iter().any(|r| r.monitors.contains_key(TRUE_VIEW));
    let mut head = format!("{:>6}  {:>12}", "update", "updated");
    for d in &dofs {
        head.push_str(&format!("  {:>10}", format!("{d} err %")));
    }
    if has_true {
        for d in &dofs {
            head.push_str(&format!("  {:>12}", format!("{d} true err %")));
        }
    }
    println!("{head}");
    for r in &s.history {
        let mut line = format!("{:>6}  {:>12}", r.number, r.updated.join("+"));
        for d in &dofs {
            line.push_str(&format!(
                "  {:>10}",
                pct(r.errors.get(d).copied().unwrap_or(f64::NAN))
            ));
        }
        if has_true {
            for d in &dofs {
                let v = r
                    .monitors
                    .get(TRUE_VIEW)
                    .and_then(|m| m.get(d))
                    .copied()
                    .unwrap_or(f64::NAN);
                line.push_str(&format!("  {:>12}", pct(v)));
            }
        }
        println!("{line}");
    }
    let stop = s
        .stop
        .as_ref()
        .map_or("none".to_string(), ToString::to_string);
    let best = s.best.map_or("none".to_string(), |b| b.to_string());
    println!("status: {}  stop: {stop}  best update: {best}", s.status);
    for w in &s.si.warnings {
        println!("SI warning: {w}");
    }
}

/// `twr run CONFIG.toml [--out DIR]`, `twr run --resume DIR`.
pub fn run(args: RunArgs) -> Result<()> {
    let started = Instant::now();
    let opts = SessionOptions {
        stop_after: args.stop_after,
        accept_config_change: args.accept_config_change,
    };
    interrupt::catch();
    let (summary, dir) = if let Some(dir) = &args.resume {
        (resume(dir, &opts, started)?, dir.clone())
    } else {
        let Some(path) = &args.config else {
            bail!("give a configuration file, or --resume DIR");
        };
        start(path, &args, &opts, started)?
    };
    if !quiet() {
        print_history(&summary);
    }
    say_if_interrupted(&summary, &dir);
    Ok(())
}

/// `twr run --resume DIR`: the session's own configuration, checked as a new run's
/// would be, continued from its last complete update.
fn resume(dir: &Path, opts: &SessionOptions, started: Instant) -> Result<Summary> {
    let config = dir.join(CONFIG_FILE);
    if !config.is_file() {
        bail!(
            "{}: not a session folder (no {CONFIG_FILE}); start a session with `twr run CONFIG`",
            dir.display()
        );
    }
    // An edit since the session started is refused (exit 3, naming the key) before
    // its values are checked; the library checks again under the session's lock.
    refuse_unless_accepted(
        &config,
        session::config_change(dir)?.as_deref(),
        opts.accept_config_change,
        RUN_RECORD,
    )?;
    let cfg = RunConfig::load(&config)?;
    // A hand-edited config.toml is held to the ranges a new run's is.
    let fs = twr_formats::sample_rate(&dir.join(TARGET_FILE), None)
        .with_context(|| format!("{}: the session's target", dir.display()))?;
    cfg.validate_ranges(fs)
        .with_context(|| format!("{}", config.display()))?;
    // `twr run` stored absolute paths in the session's config.toml.
    let model = rig_model(&cfg.rig, dir)?;
    let mut player = virtual_player(&model, cfg.seed)?;
    let mut progress = SessionProgress::new();
    let (_, s) = session::resume_session_observed(dir, player.as_mut(), opts, &mut progress)?;
    progress.finish();
    say!("resumed session {}", dir.display());
    write_run_info(dir, "twr run --resume", started);
    write_report(dir);
    Ok(s)
}

/// `twr run CONFIG.toml [--out DIR]`: the configuration checked (naming its file),
/// its paths made absolute, then a new session in `--out` (default beside it).
fn start(
    path: &Path,
    args: &RunArgs,
    opts: &SessionOptions,
    started: Instant,
) -> Result<(Summary, PathBuf)> {
    let mut cfg = RunConfig::load(path)?;
    for w in cfg.unused_keys_of_file(path) {
        tracing::warn!("{w}");
    }
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    // Which rig and target, before their paths are resolved: both given is the
    // error to name, not a missing file of one of them.
    cfg.rig.source(&base, DEFAULT_PRESET)?;
    cfg.target_file(&base)?;
    absolute_inputs(&mut cfg, &base)?;
    // The ranges first, so that a refused value names the file it is in (the
    // session checks them again, without the file's name).
    cfg.validate_ranges(cfg.target_fs(&base)?)
        .with_context(|| format!("{}", path.display()))?;
    let out = args.out.clone().unwrap_or_else(|| {
        let stem = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "twr".into());
        base.join(format!("{stem}-session"))
    });
    let inputs: Vec<&Path> = [
        Some(path),
        cfg.target.file.as_deref(),
        cfg.rig.file.as_deref(),
    ]
    .into_iter()
    .flatten()
    .collect();
    refuse_inputs_in(&out, &inputs)?;
    let model = rig_model(&cfg.rig, &base)?;
    let description = model.describe();
    let mut player = virtual_player(&model, cfg.seed)?;
    let mut progress = SessionProgress::new();
    let job = NewSession {
        cfg: &cfg,
        base: &base,
        dir: &out,
        rig: Some(&description),
        opts,
        checks: Checks::User { force: args.force },
    };
    let (_, s) = job.run(player.as_mut(), &mut progress)?;
    progress.finish();
    say!("session written to {}", out.display());
    write_run_info(&out, "twr run", started);
    write_report(&out);
    Ok((s, out))
}

/// Makes the rig and target file paths of `cfg` (relative to `base`) absolute, so
/// that the session's config.toml finds them on `--resume`.
fn absolute_inputs(cfg: &mut RunConfig, base: &Path) -> Result<()> {
    for f in [&mut cfg.rig.file, &mut cfg.target.file]
        .into_iter()
        .flatten()
    {
        let p = base.join(&*f);
        *f = p
            .canonicalize()
            .with_context(|| format!("{}: no such file", p.display()))?;
    }
    Ok(())
}

/// Refuses an `--out` whose `config.toml` or `target.csv` is one of the run's own
/// `inputs`: the session writes its own files of these names there, and `--force`
/// would replace the user's configuration or target with them.
fn refuse_inputs_in(out: &Path, inputs: &[&Path]) -> Result<()> {
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    };
    for name in [CONFIG_FILE, TARGET_FILE] {
        let written = out.join(name);
        if let Some(input) = inputs.iter().find(|i| same(&written, i)) {
            return Err(refused(
                Refusal::Occupied,
                format!(
                    "--out {}: the session would write its own {name} over this run's input {}; choose another --out",
                    out.display(),
                    input.display()
                ),
            )
            .into());
        }
    }
    Ok(())
}

/// After a session that Ctrl-C stopped early: says how to go on (on stderr, even with
/// `-q`: the run did not do what was asked) and has `main` exit with 130.
fn say_if_interrupted(s: &Summary, dir: &Path) {
    if interrupt::interrupted() && s.status == Summary::RUNNING {
        interrupt::mark_stopped_early();
        eprintln!(
            "interrupted (Ctrl-C) after update {}: the session is complete to there; continue with `twr run --resume {}`",
            s.updates,
            dir.display()
        );
    }
}

/// `twr demo`: `two-stage` on preset F with the built-in road target.
pub fn demo(args: DemoArgs) -> Result<()> {
    let started = Instant::now();
    let mut cfg = RunConfig {
        seed: args.seed,
        ..RunConfig::default()
    };
    // --noise switches noise on; without it a bundle's own noise (lab) stays.
    cfg.rig.noise = args.noise.then_some(true);
    cfg.rig.physics = args.physics.map(|p| p.to_string());
    if Path::new(&args.rig).is_file() {
        cfg.rig.file = Some(PathBuf::from(&args.rig));
    } else {
        cfg.rig.preset = Some(args.rig.clone());
    }
    // Before the first line is printed (the session checks again under its lock).
    session::check_run_folder(&args.out, args.force)?;
    let model = rig_model(&cfg.rig, Path::new("."))?;
    let description = model.describe();
    let mut player = virtual_player(&model, cfg.seed)?;
    say!(
        "twr demo: strategy {}, rig {} ({} drives, physics {}), road target (ISO 8608 class A, 1.6 mm rms, 60 s)",
        cfg.strategy,
        model.name(),
        description.drives.len(),
        args.physics.unwrap_or_default()
    );
    let mut progress = SessionProgress::new();
    interrupt::catch();
    let job = NewSession {
        cfg: &cfg,
        base: Path::new("."),
        dir: &args.out,
        rig: Some(&description),
        opts: &SessionOptions::default(),
        checks: Checks::User { force: args.force },
    };
    let (_, s) = job.run(player.as_mut(), &mut progress)?;
    progress.finish();
    if !quiet() {
        print_history(&s);
    }
    say!("session written to {}", args.out.display());
    write_run_info(&args.out, "twr demo", started);
    write_report(&args.out);
    say_if_interrupted(&s, &args.out);
    Ok(())
}

/// Records which twr wrote the session and how long the command took (`run.json`, kept
/// apart from `summary.json`, which must not depend on the wall clock).
fn write_run_info(dir: &Path, command: &str, started: Instant) {
    let info = RunInfo::new(
        env!("CARGO_PKG_VERSION"),
        command,
        started.elapsed().as_secs_f64(),
        SystemTime::now(),
    );
    if let Err(e) = write_json(&dir.join(RUN_INFO_FILE), &info) {
        eprintln!("warning: {e:#}");
    }
}

/// Writes the session's HTML report; a report failure is reported but does not fail
/// the run whose results are already on disk.
fn write_report(dir: &Path) {
    match twr_report::write_session_report(dir, &twr_report::SessionOptions::default(), None) {
        Ok(p) => say!("report written to {}", p.display()),
        Err(e) => eprintln!(
            "warning: the report of {} could not be written: {e}",
            dir.display()
        ),
    }
}
