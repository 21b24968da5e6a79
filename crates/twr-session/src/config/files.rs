//! The `[files]` section of a configuration: how an offline session's drive files are
//! written and its response files read.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use crate::error::{config, SessionError};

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
/// [`twr_engine::checks::align::MIN_ALIGN_CORRELATION`]).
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
    pub fn validate(&self) -> Result<(), SessionError> {
        if !["drv", "rsp", "tim", "csv"].contains(&self.drive_format.as_str()) {
            return Err(config(
                "files",
                format!(
                    "files.drive_format = '{}': allowed are drv, rsp, tim, csv",
                    self.drive_format
                ),
            ));
        }
        let u = self.drive_units.trim();
        let ok = u == "m" || twr_formats::units::si_factor(u).is_some_and(|(_, si)| si == "m");
        if !ok {
            return Err(config(
                "files",
                format!("files.drive_units = '{u}': need a length unit (m, mm, cm, um, in)"),
            ));
        }
        if self.clip_run < 2 {
            return Err(config(
                "files",
                format!("files.clip_run = {}: must be at least 2", self.clip_run),
            ));
        }
        for (c, v) in &self.full_scale {
            if !(v.is_finite() && *v > 0.0) {
                return Err(config(
                    "files",
                    format!("files.full_scale.{c} = {v}: must be a positive number (SI units)"),
                ));
            }
        }
        if let Some(a) = &self.align {
            for (key, v) in [("channel", &a.channel), ("drive", &a.drive)] {
                if v.trim().is_empty() {
                    return Err(config(
                        "files",
                        format!("files.align.{key} = '{v}': name a channel"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Checks `[files].align` against the session's channels: `drive` must be one of
    /// the drive channels, and `channel` none of the channels the engine reads (a copy
    /// of the command is not a response).
    pub fn validate_align(
        &self,
        drive_channels: &[String],
        needed: &[String],
    ) -> Result<(), SessionError> {
        let Some(a) = &self.align else {
            return Ok(());
        };
        if !drive_channels.contains(&a.drive) {
            return Err(config(
                "files",
                format!(
                    "files.align.drive = '{}': not a drive channel of the session (they are: {})",
                    a.drive,
                    drive_channels.join(", ")
                ),
            ));
        }
        if needed.contains(&a.channel) {
            return Err(config("files", format!(
                "files.align.channel = '{}': a channel the session reads as a response; name the recorder channel that holds the copy of drive '{}'",
                a.channel, a.drive
            )));
        }
        Ok(())
    }

    /// The factor of the drive unit to SI (1 for metres).
    pub fn units_factor(&self) -> f64 {
        twr_formats::units::si_factor(self.drive_units.trim()).map_or(1.0, |(f, _)| f)
    }

    /// True when the drive file equals the engine's drive as CSV (SI, same names).
    pub fn plain_csv(&self) -> bool {
        self.drive_format == "csv"
            && self.drive_units.trim() == "m"
            && self.drive_channels.iter().all(|(a, b)| a == b)
    }

    /// Relative path of the file to play for drive `stem` (e.g. `update_003/drive`).
    pub fn play_path(&self, stem: &str) -> String {
        if self.drive_format != "csv" {
            format!("{stem}.{}", self.drive_format)
        } else if self.plain_csv() {
            format!("{stem}.csv")
        } else {
            format!("{stem}_play.csv")
        }
    }
}
