//! Prints the measured properties of the two named anyrig rigs and of the case list of
//! `twr study anyrig` (the numbers in the README):
//! `cargo run -p twr-rig --profile test --example anyrig_table [STUDY_SEED]`.

use twr_rig::anyrig::{
    anyrig_cases, band_lines, cond_summary, AnyRigCase, AnyRigSpec, COND_LINE_HZ,
};

fn named(label: &str, spec: &AnyRigSpec) {
    let modal = spec.modal().expect("a valid spec");
    let rig = spec.rig(label).expect("a valid rig");
    let freqs: Vec<String> = modal.freqs_hz.iter().map(|f| format!("{f:.2}")).collect();
    println!(
        "{label}: seed {}, {} modes at {} Hz",
        spec.seed,
        modal.modes(),
        freqs.join(", ")
    );
    for (band, df) in [
        ([2.0, 60.0], 0.5),
        ([2.0, 60.0], 0.125),
        ([2.0, 80.0], COND_LINE_HZ),
    ] {
        let s = cond_summary(&rig.frf_cond(&band_lines(band, df)));
        println!(
            "  cond in {}-{} Hz every {df} Hz ({} lines): min {:.2}, median {:.1}, max {:.0}",
            band[0], band[1], s.lines, s.min, s.median, s.max
        );
    }
}

fn main() {
    let seed: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse().expect("a study seed"))
        .unwrap_or(1);
    named("4x8", &AnyRigSpec::four_by_eight());
    named("12x24", &AnyRigSpec::twelve_by_twentyfour());
    println!("case list of study seed {seed}:");
    println!(
        "| id | K | modes, Hz | floor | target | participation cond | cond median | cond max |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for case in anyrig_cases(seed) {
        let s = case.cond_summary().expect("a valid case");
        let sp = &case.spec;
        let orthonormal = AnyRigCase {
            spec: AnyRigSpec {
                participation_cond: 1.0,
                ..sp.clone()
            },
            ..case.clone()
        };
        let floor = orthonormal.cond_summary().expect("a valid case").max;
        println!(
            "| {} | {} | {:.1}-{:.1} | {floor:.0} | {} | {:.2} | {:.1} | {:.0} |",
            case.id,
            sp.modes,
            sp.band_hz[0],
            sp.band_hz[1],
            case.cond_target.map_or("-".into(), |t| format!("{t:.0}")),
            sp.participation_cond,
            s.median,
            s.max
        );
    }
}
