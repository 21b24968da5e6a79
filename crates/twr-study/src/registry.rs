//! The studies by name: what `twr study merge` dispatches on (a case file names its
//! study). A new study is one line here.

use std::path::{Path, PathBuf};

use crate::calibration::CalibrationStudy;
use crate::cube::CubeStudy;
use crate::error::StudyError;
use crate::framework::{merge_as, read_case_file, RawCaseFile, Study};
use crate::hydraulics::HydraulicsStudy;
use crate::paper::PaperStudy;
use crate::robust::RobustStudy;

/// The names of the studies.
pub const STUDIES: [&str; 5] = [
    PaperStudy::NAME,
    RobustStudy::NAME,
    CalibrationStudy::NAME,
    HydraulicsStudy::NAME,
    CubeStudy::NAME,
];

/// A merge's result.
#[derive(Debug, Clone)]
pub struct MergeOutcome {
    /// The study's name.
    pub study: String,
    /// Number of cases merged.
    pub cases: usize,
    /// The study file's text: exactly what the whole study writes.
    pub json: String,
}

/// The case files of `inputs`: files as given, folders as their `*.json` files (sorted
/// by name).
pub fn expand_inputs(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, StudyError> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| io(p, e))?
                .map(|e| e.map(|e| e.path()).map_err(|e| io(p, e)))
                .collect::<Result<Vec<_>, _>>()?
                .into_iter()
                .filter(|f| f.is_file() && f.extension().is_some_and(|x| x == "json"))
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(StudyError::Refused(format!(
                    "{}: the folder holds no .json case files",
                    p.display()
                )));
            }
            out.extend(files);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

fn io(p: &Path, source: std::io::Error) -> StudyError {
    StudyError::Read {
        path: p.to_path_buf(),
        source,
    }
}

/// Merges the case files `inputs` (files, or folders of `*.json` case files) into the
/// study file of their study, byte for byte what the whole study writes; refuses files
/// of different studies, twr versions or settings, unknown, duplicated and missing
/// cases, naming them.
pub fn merge_files(inputs: &[PathBuf]) -> Result<MergeOutcome, StudyError> {
    let paths = expand_inputs(inputs)?;
    let files: Vec<(PathBuf, RawCaseFile)> = paths
        .into_iter()
        .map(|p| read_case_file(&p).map(|f| (p, f)))
        .collect::<Result<_, _>>()?;
    let Some((first_path, first)) = files.first() else {
        return Err(StudyError::Refused("no case files to merge".into()));
    };
    let name = first.study.clone();
    if let Some((p, f)) = files.iter().find(|(_, f)| f.study != name) {
        return Err(StudyError::Refused(format!(
            "mixed studies: {} is a case of study '{}', {} of study '{name}'",
            p.display(),
            f.study,
            first_path.display()
        )));
    }
    let cases = files.len();
    let json = match name.as_str() {
        PaperStudy::NAME => merge_as::<PaperStudy>(files)?.json,
        RobustStudy::NAME => merge_as::<RobustStudy>(files)?.json,
        CalibrationStudy::NAME => merge_as::<CalibrationStudy>(files)?.json,
        HydraulicsStudy::NAME => merge_as::<HydraulicsStudy>(files)?.json,
        CubeStudy::NAME => merge_as::<CubeStudy>(files)?.json,
        other => {
            return Err(StudyError::Refused(format!(
                "{}: unknown study '{other}' (known: {})",
                first_path.display(),
                STUDIES.join(", ")
            )))
        }
    };
    Ok(MergeOutcome {
        study: name,
        cases,
        json,
    })
}
