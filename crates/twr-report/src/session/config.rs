//! The settings the report takes from the session's `config.toml`.

/// `v[path[0]][path[1]]...`.
pub(super) fn get<'a>(v: &'a toml::Value, path: &[&str]) -> Option<&'a toml::Value> {
    let mut cur = v;
    for k in path {
        cur = cur.get(k)?;
    }
    Some(cur)
}

pub(super) fn toml_f64(v: &toml::Value) -> Option<f64> {
    v.as_float().or_else(|| v.as_integer().map(|i| i as f64))
}

/// Settings the report takes from the configuration.
pub(super) struct CfgView {
    pub(super) band: (f64, f64),
    pub(super) block: usize,
    /// `iteration.pad_s`: quiet lead-in and lead-out the engine adds to the target, s.
    pub(super) pad_s: Option<(f64, f64)>,
    pub(super) limits: Vec<(&'static str, Option<f64>)>,
    pub(super) facts: Vec<(String, String)>,
}

pub(super) fn config_view(cfg: Option<&toml::Value>, warnings: &mut Vec<String>) -> CfgView {
    let mut facts = Vec::new();
    let mut band = (0.5, 100.0);
    let mut block = 2048;
    // The engine's default drive limits (twr-iter `DriveLimits::default`).
    let mut limits = vec![
        ("displacement", Some(12.7e-3)),
        ("velocity", None),
        ("acceleration", None),
    ];
    let Some(cfg) = cfg else {
        warnings.push(format!(
            "no config.toml: the band {}-{} Hz and the default 12.7 mm drive limit are assumed",
            band.0, band.1
        ));
        return CfgView {
            band,
            block,
            pad_s: None,
            limits,
            facts,
        };
    };
    let prefixes: [&[&str]; 3] = [&[], &["engine"], &["twr"]];
    let find = |keys: &[&str]| -> Option<&toml::Value> {
        prefixes.iter().find_map(|p| {
            let full: Vec<&str> = p.iter().chain(keys.iter()).copied().collect();
            get(cfg, &full)
        })
    };
    if let Some(b) = find(&["si", "band"]).and_then(|v| v.as_array()) {
        if let (Some(lo), Some(hi)) = (b.first().and_then(toml_f64), b.get(1).and_then(toml_f64)) {
            band = (lo, hi);
        }
    }
    if let Some(b) = find(&["si", "block"]).and_then(|v| v.as_integer()) {
        block = b.max(16) as usize;
    }
    for (q, lim) in limits.iter_mut() {
        if let Some(v) = find(&["limits", q]) {
            *lim = toml_f64(v);
        }
    }
    for (label, keys) in [
        ("Seed", &["seed"][..]),
        ("Strategy", &["strategy"][..]),
        ("Rig", &["rig"][..]),
        ("Condition", &["condition"][..]),
        ("Target", &["target"][..]),
    ] {
        if let Some(v) = find(keys) {
            let s = match v {
                toml::Value::String(s) => s.clone(),
                toml::Value::Table(t) => t
                    .iter()
                    .filter(|(_, v)| !v.is_table() && !v.is_array())
                    .map(|(k, v)| format!("{k} = {v}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                other => other.to_string(),
            };
            if !s.is_empty() {
                facts.push((label.to_string(), s));
            }
        }
    }
    let pad_s = find(&["iteration", "pad_s"])
        .and_then(|v| v.as_array())
        .and_then(|a| Some((a.first().and_then(toml_f64)?, a.get(1).and_then(toml_f64)?)));
    CfgView {
        band,
        block,
        pad_s,
        limits,
        facts,
    }
}
