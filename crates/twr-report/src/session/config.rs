//! The settings the report takes from the session's `config.toml`, read as the engine's
//! own [`RunConfig`] (run and offline sessions write the same type).

use std::path::Path;
use twr_session::schema::RunConfig;

/// Settings the report takes from the configuration.
pub(super) struct CfgView {
    pub(super) band: (f64, f64),
    pub(super) block: usize,
    /// `iteration.pad_s`: quiet lead-in and lead-out the engine adds to the target, s.
    pub(super) pad_s: Option<(f64, f64)>,
    pub(super) limits: Vec<(&'static str, Option<f64>)>,
    pub(super) facts: Vec<(String, String)>,
}

/// `text` (the file at `path`) as a [`RunConfig`]; a file that is not one (edited, or
/// written by another version) is a warning naming it, and the report goes on with the
/// engine's defaults.
pub(super) fn parse_config(
    path: &Path,
    text: &str,
    warnings: &mut Vec<String>,
) -> Option<RunConfig> {
    match toml::from_str::<RunConfig>(text) {
        Ok(c) => Some(c),
        Err(e) => {
            let msg = e.message().trim().to_string();
            warnings.push(format!(
                "{}: not a configuration this version of twr reads ({msg}); the engine's \
                 defaults are assumed for the band, the block and the drive limits",
                path.display()
            ));
            None
        }
    }
}

/// What the report shows and uses of the configuration (`None`: the engine's defaults,
/// with a warning that they are assumed).
pub(super) fn config_view(cfg: Option<&RunConfig>, warnings: &mut Vec<String>) -> CfgView {
    let default;
    let (c, facts) = match cfg {
        Some(c) => (
            c,
            vec![
                ("Seed".to_string(), c.seed.to_string()),
                ("Strategy".to_string(), c.strategy.to_string()),
                ("Robust iteration".to_string(), c.robust.describe()),
                ("Rig".to_string(), c.rig.to_string()),
                ("Target".to_string(), c.target.to_string()),
            ],
        ),
        None => {
            default = RunConfig::default();
            warnings.push(format!(
                "no usable config.toml: the band {}-{} Hz and the default drive limits are assumed",
                default.si.band.0, default.si.band.1
            ));
            (&default, Vec::new())
        }
    };
    CfgView {
        band: c.si.band,
        block: c.si.block.max(16),
        // Without a configuration the lead-in is unknown: responses are compared from
        // their first sample (with a warning where they are longer than the target).
        pad_s: cfg.map(|c| c.iteration.pad_s),
        limits: vec![
            ("displacement", c.limits.displacement),
            ("velocity", c.limits.velocity),
            ("acceleration", c.limits.acceleration),
        ],
        facts,
    }
}
