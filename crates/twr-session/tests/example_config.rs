//! The example configuration shipped in `examples/` parses and says what it claims.

use twr_session::RunConfig;

#[test]
fn the_shipped_example_configuration_parses() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples/run.toml");
    let cfg = RunConfig::load(std::path::Path::new(path)).unwrap();
    assert_eq!(cfg.strategy.to_string(), "two-stage");
    assert_eq!(cfg.rig.preset.as_deref(), Some("F"));
    assert_eq!(cfg.target.builtin.as_deref(), Some("road"));
    assert_eq!(cfg.iteration.updates, 8);
}
