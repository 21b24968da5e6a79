//! The `[files]` section of a configuration, and the drive files written for the rig
//! (names, units, RPC III or CSV encoding).

use super::*;

/// Storage of RPC III drive files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RpcData {
    /// `SHORT_INTEGER` (16-bit counts; what every controller reads).
    #[default]
    Short,
    /// `FLOATING_POINT` (32-bit).
    Float,
}

/// The `[files]` section of a configuration for offline sessions (every key optional).
///
/// ```toml
/// [files]
/// drive_format = "drv"          # drv | rsp | tim | csv
/// rpc_data = "short"            # short | float
/// drive_units = "mm"            # unit of the drive files (a length unit; default m)
/// drive_channels = { a1 = "ACT_FRONT", a2 = "ACT_REAR" }     # engine -> file
/// response_channels = { LVDT_F = "a1", LVDT_R = "a2" }       # recorder -> engine
/// full_scale = { a1 = 0.0127, a2 = 0.0127 }                  # recorder full scale, m
/// clip_run = 5
/// align = { channel = "CMD_FRONT", drive = "a1" }             # see AlignConfig (resample)
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilesConfig {
    /// Extension (kind) of the drive files: `drv`, `rsp`, `tim` (RPC III) or `csv`.
    pub drive_format: String,
    /// Storage of RPC III drive files.
    pub rpc_data: RpcData,
    /// Unit the drive files are written in (a length unit twr knows: m, mm, cm, in, um).
    pub drive_units: String,
    /// Names of the drive channels in the drive files (engine name -> file name).
    pub drive_channels: BTreeMap<String, String>,
    /// Recorder channel names (file name -> engine name, e.g. `a1`).
    pub response_channels: BTreeMap<String, String>,
    /// Recorder full scale per engine channel, SI units: a sample at or beyond it is
    /// clipping.
    pub full_scale: BTreeMap<String, f64>,
    /// This many consecutive samples exactly at a channel's largest |value| are a
    /// clipped (flat) top.
    pub clip_run: usize,
    /// Responses recorded by a recorder of its own, started before the drive and
    /// stopped after it: where the drive starts in each recording is found from a
    /// recorded copy of one drive channel, and the recording cut to the drive's length.
    /// Without it a response must have exactly the drive's length.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub align: Option<AlignConfig>,
}

/// `[files].align`: a recorder channel that holds a copy of one drive channel (the
/// command as the controller played it, in any unit and with any offset), from which
/// the start of the drive in a longer recording is found (see
/// [`MIN_ALIGN_CORRELATION`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignConfig {
    /// The recorder channel holding the copy (its name after `response_channels`).
    pub channel: String,
    /// The drive channel it copies (engine name, e.g. `a1`).
    pub drive: String,
    /// Bring each response to the sub-sample timing of the first one cut (identified
    /// with it) and to the controller's rate: for a recorder on a clock of its own,
    /// whose copy lags the drive by another fraction of a sample at every play and
    /// drifts within it. Needs 64 recorded samples before and after the drive. Off:
    /// the responses are taken as recorded and a moved or drifting timing is warned of.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub resample: bool,
}

impl Default for FilesConfig {
    fn default() -> Self {
        Self {
            drive_format: "drv".into(),
            rpc_data: RpcData::Short,
            drive_units: "m".into(),
            drive_channels: BTreeMap::new(),
            response_channels: BTreeMap::new(),
            full_scale: BTreeMap::new(),
            clip_run: 5,
            align: None,
        }
    }
}

impl FilesConfig {
    /// Checks the settings.
    pub fn validate(&self) -> Result<(), IterError> {
        if !["drv", "rsp", "tim", "csv"].contains(&self.drive_format.as_str()) {
            return Err(IterError::Config(format!(
                "files.drive_format = '{}': allowed are drv, rsp, tim, csv",
                self.drive_format
            )));
        }
        let u = self.drive_units.trim();
        let ok = u == "m" || twr_formats::units::si_factor(u).is_some_and(|(_, si)| si == "m");
        if !ok {
            return Err(IterError::Config(format!(
                "files.drive_units = '{u}': need a length unit (m, mm, cm, um, in)"
            )));
        }
        if self.clip_run < 2 {
            return Err(IterError::Config(format!(
                "files.clip_run = {}: must be at least 2",
                self.clip_run
            )));
        }
        for (c, v) in &self.full_scale {
            if !(v.is_finite() && *v > 0.0) {
                return Err(IterError::Config(format!(
                    "files.full_scale.{c} = {v}: must be a positive number (SI units)"
                )));
            }
        }
        if let Some(a) = &self.align {
            for (key, v) in [("channel", &a.channel), ("drive", &a.drive)] {
                if v.trim().is_empty() {
                    return Err(IterError::Config(format!(
                        "files.align.{key} = '{v}': name a channel"
                    )));
                }
            }
        }
        Ok(())
    }

    /// Checks `[files].align` against the session's channels: `drive` must be one of
    /// the drive channels, and `channel` none of the channels the engine reads (a copy
    /// of the command is not a response).
    pub(super) fn validate_align(
        &self,
        drive_channels: &[String],
        needed: &[String],
    ) -> Result<(), IterError> {
        let Some(a) = &self.align else {
            return Ok(());
        };
        if !drive_channels.contains(&a.drive) {
            return Err(IterError::Config(format!(
                "files.align.drive = '{}': not a drive channel of the session (they are: {})",
                a.drive,
                drive_channels.join(", ")
            )));
        }
        if needed.contains(&a.channel) {
            return Err(IterError::Config(format!(
                "files.align.channel = '{}': a channel the session reads as a response; name the recorder channel that holds the copy of drive '{}'",
                a.channel, a.drive
            )));
        }
        Ok(())
    }

    fn units_factor(&self) -> f64 {
        twr_formats::units::si_factor(self.drive_units.trim()).map_or(1.0, |(f, _)| f)
    }

    /// True when the drive file equals the engine's drive as CSV (SI, same names).
    fn plain_csv(&self) -> bool {
        self.drive_format == "csv"
            && self.drive_units.trim() == "m"
            && self.drive_channels.iter().all(|(a, b)| a == b)
    }

    /// Relative path of the file to play for drive `stem` (e.g. `update_003/drive`).
    fn play_path(&self, stem: &str) -> String {
        if self.drive_format != "csv" {
            format!("{stem}.{}", self.drive_format)
        } else if self.plain_csv() {
            format!("{stem}.csv")
        } else {
            format!("{stem}_play.csv")
        }
    }
}

/// A configuration for offline sessions: a `twr run` configuration with an optional
/// `[files]` section.
pub fn load_config(path: &Path) -> Result<(RunConfig, FilesConfig), IterError> {
    let text = std::fs::read_to_string(path).map_err(|e| io_err(path, e))?;
    config_from_str(&text, &path.display().to_string())
}

/// Parses a configuration with an optional `[files]` section; `source` names it in errors.
pub fn config_from_str(text: &str, source: &str) -> Result<(RunConfig, FilesConfig), IterError> {
    let mut table: toml::Table =
        toml::from_str(text).map_err(|e| IterError::Config(format!("{source}: {e}")))?;
    crate::config::check_pairs(&table, source)?;
    let files = match table.remove("files") {
        Some(v) => v
            .try_into::<FilesConfig>()
            .map_err(|e| crate::config::schema_error(&format!("{source}: [files]"), &e))?,
        None => FilesConfig::default(),
    };
    let cfg: RunConfig = toml::Value::Table(table)
        .try_into()
        .map_err(|e| crate::config::schema_error(source, &e))?;
    Ok((cfg, files))
}

/// The file to play from an engine drive (SI, engine names): renamed, in the drive
/// units, encoded as configured.
pub(super) fn play_bytes(
    files: &FilesConfig,
    drive: &Signals,
) -> Result<(Vec<u8>, Vec<String>), IterError> {
    let names: Vec<String> = drive
        .names()
        .iter()
        .map(|n| files.drive_channels.get(n).cloned().unwrap_or(n.clone()))
        .collect();
    let f = files.units_factor();
    let unit = files.drive_units.trim().to_string();
    let data: Vec<Vec<f64>> = drive
        .data()
        .iter()
        .map(|c| c.iter().map(|v| v / f).collect())
        .collect();
    let s = Signals::new(drive.fs(), names.clone(), vec![unit; names.len()], data)?;
    let bytes = if files.drive_format == "csv" {
        csv_bytes(&s)
    } else {
        let opts = Rpc3WriteOptions {
            data_type: match files.rpc_data {
                RpcData::Short => DataType::ShortInteger,
                RpcData::Float => DataType::FloatingPoint,
            },
            time_type: "DRIVE".into(),
            ..Rpc3WriteOptions::default()
        };
        let file = rpc3::Rpc3File::from_signals(&s, &opts)
            .map_err(|e| IterError::Config(format!("drive file: {e}")))?;
        rpc3::encode_rpc3(&file).map_err(|e| IterError::Config(format!("drive file: {e}")))?
    };
    Ok((bytes, names))
}

/// Writes a drive (engine SI signals) as `stem` + the file to play; returns the pending
/// record.
pub(super) fn stage_drive(
    out: &mut StepFiles,
    files: &FilesConfig,
    play: Play,
    stem: &str,
    drive: &Signals,
    record: Vec<String>,
) -> Result<PendingDrive, IterError> {
    let engine_file = format!("{stem}.csv");
    out.add(engine_file.clone(), csv_bytes(drive));
    let file = files.play_path(stem);
    let (bytes, channels) = play_bytes(files, drive)?;
    let hash = fingerprint(&bytes);
    out.add(file.clone(), bytes);
    Ok(PendingDrive {
        play,
        file,
        engine_file,
        hash,
        fs: drive.fs(),
        samples: drive.len(),
        channels,
        record,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn files_section_is_split_from_the_run_configuration() {
        let (cfg, f) = config_from_str(
            "strategy = \"modal\"\n[files]\ndrive_format = \"csv\"\ndrive_units = \"mm\"\n",
            "t.toml",
        )
        .unwrap();
        assert_eq!(cfg.strategy.name(), "modal");
        assert_eq!(f.drive_format, "csv");
        assert_eq!(f.play_path("update_001/drive"), "update_001/drive_play.csv");
        let e = config_from_str("[files]\ndrive_format = \"xls\"\n", "t.toml")
            .unwrap()
            .1
            .validate()
            .unwrap_err();
        assert!(e.to_string().contains("'xls'"), "{e}");
        let e = config_from_str("[files]\ncolour = 1\n", "t.toml").unwrap_err();
        assert!(e.to_string().contains("colour"), "{e}");
    }
}
