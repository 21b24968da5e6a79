//! The drive files written for the rig: names, units, RPC III or CSV encoding.

use twr_core::Signals;
use twr_formats::rpc3::{self, DataType, Rpc3WriteOptions};

use super::commit::StepFiles;
use crate::config::{FilesConfig, RpcData};
use crate::error::{config, SessionError};
use crate::integrity::checksum;
use crate::schema::{PendingDrive, Play};
use crate::store::csv_bytes;

/// The file to play from an engine drive (SI, engine names): renamed, in the drive
/// units, encoded as configured.
pub(super) fn play_bytes(
    files: &FilesConfig,
    drive: &Signals,
) -> Result<(Vec<u8>, Vec<String>), SessionError> {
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
            .map_err(|e| config("files", format!("drive file: {e}")))?;
        rpc3::encode_rpc3(&file).map_err(|e| config("files", format!("drive file: {e}")))?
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
) -> Result<PendingDrive, SessionError> {
    let engine_file = format!("{stem}.csv");
    out.add(engine_file.clone(), csv_bytes(drive));
    let file = files.play_path(stem);
    let (bytes, channels) = play_bytes(files, drive)?;
    let hash = checksum(&bytes);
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
