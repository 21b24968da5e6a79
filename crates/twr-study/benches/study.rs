//! The whole paper study (48 cases, parallel over the cores), and one case of it alone
//! (what one array task of a cluster run does).

use twr_study::paper::{PaperSettings, PaperStudy};
use twr_study::{run_whole, CaseId, Study};

fn main() {
    divan::main();
}

/// The paper's study: 6 conditions x 4 strategies x 2 targets.
#[divan::bench(sample_count = 1, sample_size = 1)]
fn paper_study() {
    let s = PaperStudy::new(PaperSettings::default()).unwrap();
    let w = run_whole(&s, &|_| {}).unwrap();
    assert_eq!(w.output.cases.len(), 48);
}

/// One case: road, F, two-stage (SI + 13 updates of a 60 s road).
#[divan::bench(sample_count = 3, sample_size = 1)]
fn paper_one_case() {
    let s = PaperStudy::new(PaperSettings::default()).unwrap();
    let id = CaseId::from_parts(&["road", "F", "two-stage"]).unwrap();
    let r = s.run_case(&id).unwrap();
    assert_eq!(r.iterations.len(), 13);
}
