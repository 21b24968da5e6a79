//! The HTML page of a report: one self-contained file (inline SVG, inline CSS, no
//! script, no network), readable on screen and printable (a print stylesheet keeps each
//! figure on one page).

use maud::{html, Markup, PreEscaped, DOCTYPE};

use crate::error::ReportError;
use crate::model::{Figure, ReportData, Table};
use crate::plot::figure_svg;

const CSS: &str = r#"
:root { --ink: #1b1f24; --muted: #5b6470; --rule: #d5dae0; --accent: #1f56b8; }
* { box-sizing: border-box; }
body { font-family: "DejaVu Sans", "Helvetica Neue", Arial, sans-serif; color: var(--ink);
  margin: 0 auto; max-width: 1260px; padding: 18px 24px 48px; line-height: 1.4; font-size: 14px; }
h1 { font-size: 24px; margin: 4px 0 10px; }
h2 { font-size: 19px; margin: 30px 0 8px; padding-bottom: 4px; border-bottom: 2px solid var(--accent); }
h3 { font-size: 15px; margin: 16px 0 4px; }
header { border-bottom: 1px solid var(--rule); padding-bottom: 10px; }
dl.facts { display: grid; grid-template-columns: max-content 1fr max-content 1fr; gap: 3px 16px; margin: 8px 0; }
dl.facts dt { color: var(--muted); }
dl.facts dd { margin: 0; font-variant-numeric: tabular-nums; word-break: break-word; }
.warnings { background: #fff4e0; border: 1px solid #e8b04a; padding: 8px 14px; margin: 12px 0; }
.warnings li { margin: 2px 0; }
nav ol { columns: 3; margin: 6px 0; padding-left: 20px; }
nav a { color: var(--accent); text-decoration: none; }
figure { margin: 12px 0 22px; break-inside: avoid; page-break-inside: avoid; }
figure svg { width: 100%; height: auto; display: block; border: 1px solid var(--rule); }
figcaption { color: var(--muted); font-size: 13px; margin-top: 4px; }
table { border-collapse: collapse; margin: 8px 0 14px; font-size: 13px; font-variant-numeric: tabular-nums; }
caption { text-align: left; font-weight: bold; padding: 4px 0; }
th, td { border-bottom: 1px solid var(--rule); padding: 3px 10px; }
th { background: #f1f3f6; text-align: right; }
th:first-child, td:first-child { text-align: left; }
td { text-align: right; }
pre { background: #f6f8fa; border: 1px solid var(--rule); padding: 10px; font-size: 12px; overflow-x: auto; white-space: pre-wrap; }
p.text { max-width: 95ch; }
/* Wide tables (a column per channel) scroll sideways with their first column kept. */
.table-wrap { overflow-x: auto; max-width: 100%; }
.table-wrap th:first-child, .table-wrap td:first-child { position: sticky; left: 0; background: #fff; }
.table-wrap th:first-child { background: #f1f3f6; }
details.figure { border: 1px solid var(--rule); margin: 6px 0; padding: 4px 10px; }
details.figure > summary { cursor: pointer; font-weight: bold; padding: 3px 0; }
details.figure[open] > summary { margin-bottom: 6px; }
@media print {
  body { max-width: none; padding: 0; font-size: 11px; }
  nav { display: none; }
  h2 { break-before: auto; break-after: avoid; }
  figure svg { border: none; }
  details.figure { border: none; padding: 0; }
  a { color: inherit; }
}
@page { size: A4; margin: 12mm; }
"#;

fn table(t: &Table) -> Markup {
    html! {
        div class="table-wrap" { table {
            @if !t.caption.is_empty() { caption { (t.caption) } }
            thead { tr { @for h in &t.header { th { (h) } } } }
            tbody {
                @for row in &t.rows {
                    tr { @for c in row { td { (c) } } }
                }
            }
        } }
    }
}

fn figure(f: &Figure) -> Result<Markup, ReportError> {
    let svg = figure_svg(f)?;
    let grid = f.grid.as_ref().map(|_| "grid");
    let body = html! {
        figure id=(format!("fig-{}", f.id)) class=(format!("figure kind-{:?}", f.kind))
            data-panels=(f.panels.len()) data-columns=(f.columns) data-layout=[grid] {
            @if !f.collapsed { h3 { (f.title) } }
            (PreEscaped(svg))
            @if !f.caption.is_empty() { figcaption { (f.caption) } }
        }
    };
    // A folded figure (one of many per-channel figures) opens on a click, no script.
    Ok(if f.collapsed {
        html! { details class="figure" { summary { (f.title) } (body) } }
    } else {
        body
    })
}

/// The HTML text of `report`.
pub fn render(report: &ReportData) -> Result<String, ReportError> {
    let mut sections = Vec::new();
    for (i, s) in report.sections.iter().enumerate() {
        let mut figs = Vec::new();
        for f in &s.figures {
            figs.push(figure(f)?);
        }
        sections.push(html! {
            section id=(format!("sec-{i}")) {
                h2 { (s.title) }
                @for p in &s.text { p class="text" { (p) } }
                @for t in &s.tables { (table(t)) }
                @for f in &figs { (f) }
            }
        });
    }
    let page = html! {
        (DOCTYPE)
        html lang="en" {
            head {
                meta charset="utf-8";
                meta name="viewport" content="width=device-width, initial-scale=1";
                meta name="generator" content=(format!("twr-report {}", env!("CARGO_PKG_VERSION")));
                title { (report.title) }
                style { (PreEscaped(CSS)) }
            }
            body {
                header {
                    h1 { (report.title) }
                    dl class="facts" {
                        @for (k, v) in &report.facts { dt { (k) } dd { (v) } }
                    }
                }
                @if !report.warnings.is_empty() {
                    div class="warnings" {
                        strong { "Warnings" }
                        ul { @for w in &report.warnings { li { (w) } } }
                    }
                }
                nav {
                    strong { "Contents" }
                    ol {
                        @for (i, s) in report.sections.iter().enumerate() {
                            li { a href=(format!("#sec-{i}")) { (s.title) } }
                        }
                        @if !report.appendix.is_empty() { li { a href="#appendix" { "Appendix" } } }
                    }
                }
                @for s in &sections { (s) }
                @if !report.appendix.is_empty() {
                    section id="appendix" {
                        h2 { "Appendix" }
                        @for (t, text) in &report.appendix {
                            h3 { (t) }
                            pre { (text) }
                        }
                    }
                }
            }
        }
    };
    Ok(page.into_string())
}
