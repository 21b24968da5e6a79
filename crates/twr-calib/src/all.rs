//! All procedures in the paper's order (3.2 span, 3.3 valve dynamics, 3.4 LVDT,
//! 3.5 offset, 3.6 PID), each applied before the next runs.

use crate::lvdt::{self, LvdtOptions, LvdtReport};
use crate::offset::{self, OffsetOptions, OffsetReport};
use crate::pid::{self, PidOptions, PidReport};
use crate::span::{self, SpanOptions, SpanReport};
use crate::valve::{self, ValveOptions, ValveReport};
use crate::{CalibError, Table};
use serde::Serialize;
use twr_rig::ControllerSettings;

/// Options of every procedure.
#[derive(Debug, Clone, Default, Serialize)]
pub struct AllOptions {
    /// Span matching.
    pub span: SpanOptions,
    /// Valve dynamics matching.
    pub valve: ValveOptions,
    /// LVDT calibration.
    pub lvdt: LvdtOptions,
    /// Offset removal.
    pub offset: OffsetOptions,
    /// PID tuning.
    pub pid: PidOptions,
}

/// Reports of every procedure.
#[derive(Debug, Clone, Serialize)]
pub struct AllReport {
    /// Settings before.
    pub settings_before: ControllerSettings,
    /// Settings after.
    pub settings_after: ControllerSettings,
    /// 3.2.
    pub span: SpanReport,
    /// 3.3.
    pub valve: ValveReport,
    /// 3.4.
    pub lvdt: LvdtReport,
    /// 3.5.
    pub offset: OffsetReport,
    /// 3.6 (skipped when `tune_pid` is false).
    pub pid: Option<PidReport>,
}

/// Runs the procedures in the paper's order, applying each result.
pub fn calibrate_all(
    table: &mut dyn Table,
    o: &AllOptions,
    tune_pid: bool,
) -> Result<AllReport, CalibError> {
    let before = table.settings();
    let span = span::match_spans(table, &o.span, true)?;
    let valve = valve::match_dynamics(table, &o.valve, true)?;
    let lvdt = lvdt::calibrate(table, &o.lvdt, true)?;
    let offset = offset::remove_offset(table, &o.offset, true)?;
    let pid = if tune_pid {
        Some(pid::tune(table, &o.pid, true)?)
    } else {
        None
    };
    Ok(AllReport {
        settings_before: before,
        settings_after: table.settings(),
        span,
        valve,
        lvdt,
        offset,
        pid,
    })
}
