//! Tests of the configuration: spaces from the rig and from `[space]`, targets onto
//! DOFs, keys a strategy does not use, the `[files]` section.

use std::collections::BTreeMap;
use twr_core::{Channel, Kinematics, RigDescription, Signals};
use twr_engine::ControlSpace;

use crate::config::{config_from_str, target_in_space, RunConfig};

fn pair_rig() -> RigDescription {
    let ch = |n: &str| Channel::new(n, "m");
    RigDescription {
        name: "test pair".into(),
        drives: vec![ch("d1"), ch("d2")],
        observed: vec![
            ch("s1"),
            ch("s2"),
            ch("t1"),
            ch("t2"),
            Channel::new("p", "Pa"),
        ],
        kinematics: Kinematics::Pair {
            drives: ["d1".into(), "d2".into()],
            views: vec![
                ("sensed".into(), ["s1".into(), "s2".into()]),
                ("true".into(), ["t1".into(), "t2".into()]),
            ],
        },
    }
}

#[test]
fn the_space_defaults_from_the_rig_and_is_written_out() {
    let cfg = RunConfig::default();
    let r = cfg.resolve_space(Some(&pair_rig())).unwrap();
    assert_eq!(r.space.drives, ["d1", "d2"]);
    assert_eq!(r.space.observed, ["s1", "s2"]);
    assert_eq!(r.monitors.len(), 2);
    let cfg = RunConfig {
        observe: Some("true".into()),
        ..RunConfig::default()
    };
    let ex = cfg.explicit(Some(&pair_rig())).unwrap();
    let text = toml::to_string(&ex).unwrap();
    let back = RunConfig::from_toml_str(&text, "x").unwrap();
    let r = back.resolve_space(None).unwrap();
    assert_eq!(r.space.observed, ["t1", "t2"]);
    assert_eq!(r.monitors.len(), 2, "{text}");
    let bad = RunConfig {
        observe: Some("camera".into()),
        ..RunConfig::default()
    };
    let e = bad
        .resolve_space(Some(&pair_rig()))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("observe = \"camera\"") && e.contains("sensed, true"),
        "{e}"
    );
}

#[test]
fn matrix_spaces_are_checked_with_their_keys() {
    let text = r#"
        strategy = "nonmodal"
        [space]
        kind = "matrix"
        drives = ["d1", "d2"]
        responses = ["y1", "y2", "y3"]
        dofs = ["A", "B"]
        t = [[1.0, 0.0, 0.0], [0.0, 1.0]]
        drive_map = [[1.0, 0.0], [0.0, 1.0]]
    "#;
    let cfg = RunConfig::from_toml_str(text, "cfg.toml").unwrap();
    let e = cfg.resolve_space(None).unwrap_err().to_string();
    assert!(e.contains("space.t must be 2 x 3"), "{e}");
    let cfg = RunConfig::from_toml_str(
        "[space]\nkind = \"pair\"\ndrives = [\"a\"]\nresponses = [\"x\", \"y\"]\n",
        "c",
    )
    .unwrap();
    let e = cfg.resolve_space(None).unwrap_err().to_string();
    assert!(e.contains("space.drives") && e.contains("needs 2"), "{e}");
    let cfg = RunConfig::from_toml_str(
        "[space]\nkind = \"identity\"\ndrives = [\"a\", \"a\"]\nresponses = [\"x\", \"y\"]\n",
        "c",
    )
    .unwrap();
    let e = cfg.resolve_space(None).unwrap_err().to_string();
    assert!(e.contains("'a' is named twice"), "{e}");
}

#[test]
fn targets_map_onto_dofs_with_units_checked() {
    let space = ControlSpace::pair(["d1", "d2"], ["s1", "s2"], &["Z", "P"]);
    let raw = Signals::new(
        100.0,
        vec!["vert".into()],
        vec!["m".into()],
        vec![vec![1.0, 2.0]],
    )
    .unwrap();
    let map: BTreeMap<String, String> = [("Z".to_string(), "vert".to_string())].into();
    let t = target_in_space(&raw, &space, &map).unwrap();
    assert_eq!(t.channel(0), &[1.0, 2.0]);
    assert_eq!(t.channel(1), &[0.0, 0.0]);
    let e = target_in_space(&raw, &space, &BTreeMap::new())
        .unwrap_err()
        .to_string();
    assert!(e.contains("'vert'"), "{e}");
    let bad: BTreeMap<String, String> = [("Z".to_string(), "nope".to_string())].into();
    let e = target_in_space(&raw, &space, &bad).unwrap_err().to_string();
    assert!(e.contains("target.channels.Z = \"nope\""), "{e}");
    let newton = Signals::new(100.0, vec!["Z".into()], vec!["N".into()], vec![vec![1.0]]).unwrap();
    let e = target_in_space(&newton, &space, &BTreeMap::new())
        .unwrap_err()
        .to_string();
    assert!(e.contains("'N'") && e.contains("'m'"), "{e}");
}

/// `iteration.updates` under two-stage (the default strategy) and `two_stage` under
/// a single-stage strategy are named as unused; a key the strategy uses is not.
#[test]
fn keys_the_strategy_does_not_use_are_named() {
    let unused = |text: &str| {
        RunConfig::from_toml_str(text, "t.toml")
            .unwrap()
            .unused_keys(text)
    };
    let u = unused("[iteration]\nupdates = 20\n");
    assert_eq!(u.len(), 1);
    assert!(u[0].starts_with("iteration.updates is not used"), "{u:?}");
    let u = unused("strategy = \"modal\"\n[iteration.two_stage]\nz_updates = 3\n");
    assert!(u.len() == 1 && u[0].contains("not by modal"), "{u:?}");
    assert!(unused("strategy = \"modal\"\n[iteration]\nupdates = 20\n").is_empty());
    assert!(unused("[iteration.two_stage]\nz_updates = 3\n").is_empty());
    let u = unused("[iteration]\ndamage_slopes = [4.0]\n");
    assert!(
        u.len() == 1 && u[0].contains("only with iteration.damage_band"),
        "{u:?}"
    );
    assert!(unused("[iteration]\ndamage_band = [0.8, 1.25]\ndamage_slopes = [4.0]\n").is_empty());
}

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
