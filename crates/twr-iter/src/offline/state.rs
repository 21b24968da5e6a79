//! The state of the cycle (`offline.json`) and the loading of a session folder: its
//! configuration, target, engine and the response channels a step needs.

use super::*;

/// One play of the session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Play {
    /// Identification pass (0; 1 for a second pass: the paper's refinement, or the
    /// level-true SI's pass raised toward the first model's drive).
    Si {
        /// Pass.
        pass: usize,
    },
    /// Update `number` (1 = first drive).
    Update {
        /// Update number.
        number: usize,
    },
}

impl std::fmt::Display for Play {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Play::Si { pass: 0 } => f.write_str("identification"),
            Play::Si { pass } => write!(f, "identification pass {}", pass + 1),
            Play::Update { number } => write!(f, "update {number}"),
        }
    }
}

/// A drive file written and awaiting its response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PendingDrive {
    /// What it is.
    pub play: Play,
    /// The file to play, relative to the session folder.
    pub file: String,
    /// The same drive in SI units and engine channel names (CSV), relative.
    pub engine_file: String,
    /// FNV-1a 64 hash of the drive file's bytes (hex).
    pub hash: String,
    /// Sample rate, Hz.
    pub fs: f64,
    /// Samples per channel.
    pub samples: usize,
    /// Drive channels as named in the file.
    pub channels: Vec<String>,
    /// Engine channels the response must hold (before `response_channels` renaming).
    pub record: Vec<String>,
}

/// A response accepted by [`next`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Accepted {
    /// The play it answered.
    pub play: Play,
    /// The path given.
    pub source: String,
    /// Its copy in the folder (relative).
    pub stored: String,
    /// Hash of its bytes.
    pub hash: String,
    /// Hash of its data as the engine used them (SI, engine channels).
    pub data_hash: String,
    /// Hash of the drive file it answered.
    pub drive_hash: String,
    /// Where the recording was cut to the drive (`[files].align`; none: taken whole).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub aligned: Option<Alignment>,
}

/// `offline.json`: the state of the cycle (written last by every step).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OfflineState {
    /// Layout version.
    pub format_version: u32,
    /// Strategy name.
    pub strategy: String,
    /// File settings.
    pub files: FilesConfig,
    /// The drive awaiting a response (`None` once stopped).
    pub awaiting: Option<PendingDrive>,
    /// Why the iteration stopped.
    pub stop: Option<StopReason>,
    /// Monitor spaces used (`sensed`, `true`), fixed by the SI response's channels.
    pub monitors: Option<Vec<String>>,
    /// Every accepted response, in order.
    pub accepted: Vec<Accepted>,
    /// The session's `config.toml` as `init` wrote it (or as a change was last
    /// accepted) and the changes accepted (`config`, `config_changes`): a file edited
    /// since is refused, naming the key that changed, unless the change is accepted
    /// ([`NextOptions::accept_config_change`]). The mechanism of `twr run` sessions.
    #[serde(flatten)]
    pub record: ConfigRecord,
    /// The index: every file the session wrote (relative path) with the SHA-256 of its
    /// bytes ([`checksum`]), as of the last whole step; `next` and `status` refuse a
    /// file that differs (empty in sessions of an older twr: not checked).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub index: BTreeMap<String, String>,
    /// The checksum of this state itself (serialised with `seal` empty), so that the
    /// index is not edited with the files it lists; see [`index::seal`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seal: Option<String>,
}

impl OfflineState {
    /// `identification`, `refinement` (a second identification pass, the paper's or
    /// the level-true SI's), `iteration` or `stopped`.
    pub fn phase(&self) -> &'static str {
        match self.awaiting.as_ref().map(|p| p.play) {
            None => "stopped",
            Some(Play::Si { pass: 0 }) => "identification",
            Some(Play::Si { .. }) => "refinement",
            Some(Play::Update { .. }) => "iteration",
        }
    }
}

/// The engine of a session, with the monitors of `monitors` (names) only: those whose
/// channels the first (SI) response carried.
pub(super) fn engine_for(
    cfg: &RunConfig,
    target: &Signals,
    monitors: &[String],
) -> Result<Engine, IterError> {
    let r = cfg.resolve_space(None)?;
    let m: Vec<(String, Vec<String>)> = r
        .monitors
        .into_iter()
        .filter(|(n, _)| monitors.contains(n))
        .collect();
    let target = crate::config::target_in_space(target, &r.space, &cfg.target.channels)?;
    cfg.strategy
        .engine(cfg.engine_config(), &r.space, &target, &m)
}

/// The response channels a step needs (the space's, then the monitors'), each with the
/// SI unit it must carry.
pub(super) fn needed_channels(
    cfg: &RunConfig,
    monitors: &[String],
) -> Result<Vec<(String, String)>, IterError> {
    let r = cfg.resolve_space(None)?;
    let mut v: Vec<(String, String)> = Vec::new();
    let mut add = |c: &String, u: &str| {
        if !v.iter().any(|(x, _)| x == c) {
            v.push((c.clone(), u.to_string()));
        }
    };
    for (k, c) in r.space.observed.iter().enumerate() {
        add(c, r.space.observed_unit(k));
    }
    for (n, ch) in &r.monitors {
        if monitors.contains(n) {
            for (k, c) in ch.iter().enumerate() {
                add(c, r.space.observed_unit(k));
            }
        }
    }
    Ok(v)
}

/// Every monitor of the configuration.
pub(super) fn all_monitors(cfg: &RunConfig) -> Result<Vec<(String, Vec<String>)>, IterError> {
    Ok(cfg.resolve_space(None)?.monitors)
}

/// [`FilesConfig::validate_align`] against the configuration's drive channels
/// (`drives`) and every channel it may read (observed and monitored): at `init`, and
/// again when a changed configuration is accepted.
pub(super) fn check_align(
    files: &FilesConfig,
    cfg: &RunConfig,
    drives: &[String],
) -> Result<(), IterError> {
    let monitors: Vec<String> = all_monitors(cfg)?.into_iter().map(|(n, _)| n).collect();
    let read: Vec<String> = needed_channels(cfg, &monitors)?
        .into_iter()
        .map(|(c, _)| c)
        .collect();
    files.validate_align(drives, &read)
}

pub(super) struct Loaded {
    pub(super) cfg: RunConfig,
    pub(super) target: Signals,
    pub(super) state: OfflineState,
    /// The text of `config.toml`.
    pub(super) config_text: String,
    /// How `config.toml` differs from the text the session recorded, if it does.
    pub(super) change: Option<String>,
}

/// Refuses a `config.toml` edited since the session recorded it, unless `accept`.
pub(super) fn check_config(dir: &Path, l: &Loaded, accept: bool) -> Result<(), IterError> {
    recorded::refuse_unless_accepted(
        &dir.join("config.toml"),
        l.change.as_deref(),
        accept,
        STATE_FILE,
    )
}

/// Reads a session folder; with `verify`, first holds its files to the index (before
/// any is parsed, so that a file edited or removed is named as such).
pub(super) fn load(dir: &Path, verify: bool) -> Result<Loaded, IterError> {
    let sp = dir.join(STATE_FILE);
    if !sp.is_file() {
        return Err(io_err(
            dir,
            format!("not an offline session folder (no {STATE_FILE}); start one with `twr session init`"),
        ));
    }
    let state: OfflineState = read_json(&sp)?;
    if state.format_version != FORMAT_VERSION {
        return Err(io_err(
            &sp,
            format!(
                "format_version {} (this twr reads {FORMAT_VERSION})",
                state.format_version
            ),
        ));
    }
    if verify {
        index::verify_seal(&sp, &state)?;
        index::verify(dir, &state)?;
    }
    let cp = dir.join("config.toml");
    let config_text = std::fs::read_to_string(&cp).map_err(|e| io_err(&cp, e))?;
    let cfg = RunConfig::from_toml_str(&config_text, &cp.display().to_string())?;
    let target = read_sig(&dir.join("target.csv"))?;
    let change = state.record.change(&cp, &config_text, None)?;
    Ok(Loaded {
        cfg,
        target,
        state,
        config_text,
        change,
    })
}

pub(super) fn summary_bytes(
    strategy: &str,
    report: &SiReport,
    p: &Progress,
) -> Result<Vec<u8>, IterError> {
    let s = Summary::new(strategy, report, p);
    json_bytes(&s, "summary.json")
}

/// Reads the cycle state of a session folder (no recovery).
pub fn read_state(dir: &Path) -> Result<OfflineState, IterError> {
    read_json(&dir.join(STATE_FILE))
}
