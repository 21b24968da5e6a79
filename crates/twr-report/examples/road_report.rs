//! Runs a whole session on the virtual rig (the paper's 2-stage TWR on preset F, the
//! built-in 60 s road target) with the engine's session writer, and writes its report:
//!
//!     cargo run -p twr-report --example road_report --profile test -- OUT_DIR [STRATEGY]
//!
//! OUT_DIR/session/ is the session folder, OUT_DIR/report.html the report and
//! OUT_DIR/png/ its figures. A way to look at a realistic report without the CLI.

use std::path::{Path, PathBuf};
use twr_core::Signals;
use twr_engine::run::FnPlayer;
use twr_engine::PlayId;
use twr_rig::{RigParams, VirtualRig};
use twr_session::run::{run_session, SessionOptions as RunOptions};
use twr_session::RunConfig;
use twr_session::SessionError;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = PathBuf::from(args.next().ok_or("usage: road_report OUT_DIR [STRATEGY]")?);
    let strategy = args.next().unwrap_or_else(|| "two-stage".into());
    let cfg = RunConfig::from_toml_str(
        &format!("strategy = \"{strategy}\"\nseed = 1\n[rig]\npreset = \"F\"\n[target]\nbuiltin = \"road\"\n"),
        "road_report",
    )?;
    let mut rig = VirtualRig::new(RigParams::preset("F")?, cfg.seed)?;
    let mut player = FnPlayer(
        move |id: PlayId, d: &Signals| -> Result<Signals, SessionError> {
            rig.set_plays(id.index());
            Ok(twr_core::Rig::play(&mut rig, d)?)
        },
    );
    let dir = out.join("session");
    run_session(
        &cfg,
        Path::new("."),
        &dir,
        Some(&twr_rig::table_description("F")),
        &mut player,
        &RunOptions::default(),
    )?;
    let rep = twr_report::load_session(&dir, &twr_report::SessionOptions::default())?;
    twr_report::write_html(&rep, &out.join("report.html"))?;
    twr_report::write_pngs(&rep, &out.join("png"))?;
    println!("{}", out.join("report.html").display());
    Ok(())
}
