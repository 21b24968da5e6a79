//! "Did you mean" for a mistyped configuration key: serde names the unknown field and
//! every field it expected, in one long sentence; the closest expected name is what a
//! user who typed `supply_pressure` for `supply_pressure_pa` needs first.

/// `message` with the closest expected key put first, when it is a serde "unknown
/// field `X`, expected one of `a`, `b`, ..." message and one of them is close to `X`
/// (it starts with `X`, or is within a Jaro-Winkler similarity of 0.85); otherwise
/// `message` unchanged.
pub fn unknown_key_hint(message: &str) -> String {
    let Some((unknown, expected)) = parse_unknown_field(message) else {
        return message.to_string();
    };
    match closest(&unknown, &expected) {
        Some(best) => message.replacen(
            &format!("unknown field `{unknown}`"),
            &format!("unknown field `{unknown}` (did you mean `{best}`?)"),
            1,
        ),
        None => message.to_string(),
    }
}

/// A schema error (serde's, toml's) as one message: its text without the trailing
/// newline toml ends with, with the closest expected key put first
/// ([`unknown_key_hint`]).
pub fn schema_message(e: &impl std::fmt::Display) -> String {
    unknown_key_hint(e.to_string().trim_end())
}

/// The unknown field and the expected ones of a serde message.
fn parse_unknown_field(message: &str) -> Option<(String, Vec<String>)> {
    let rest = &message[message.find("unknown field `")? + "unknown field `".len()..];
    let unknown = &rest[..rest.find('`')?];
    let list = &rest[rest.find("expected one of ")? + "expected one of ".len()..];
    let line = list.lines().next().unwrap_or(list);
    let expected = line
        .split(", ")
        .filter_map(|c| c.trim().strip_prefix('`')?.split('`').next())
        .map(str::to_string)
        .collect::<Vec<_>>();
    (!expected.is_empty()).then(|| (unknown.to_string(), expected))
}

/// The expected name closest to `unknown`, if any is close: one that starts with it
/// (a unit suffix left out) first, else the most similar above 0.85.
fn closest<'a>(unknown: &str, expected: &'a [String]) -> Option<&'a str> {
    let lower = unknown.to_ascii_lowercase();
    if let Some(p) = expected
        .iter()
        .find(|e| e.starts_with(&lower) && lower.len() >= 3)
    {
        return Some(p);
    }
    expected
        .iter()
        .map(|e| (strsim::jaro_winkler(&lower, e), e))
        .filter(|(s, _)| *s >= 0.85)
        .max_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, e)| e.as_str())
}

#[cfg(test)]
mod tests {
    use super::*;

    const MSG: &str = "unknown field `supply_pressure`, expected one of `name`, \
                       `supply_pressure_pa`, `bulk_modulus_pa`, `stroke_m`";

    #[test]
    fn the_closest_key_is_named_first() {
        assert_eq!(
            unknown_key_hint(MSG),
            "unknown field `supply_pressure` (did you mean `supply_pressure_pa`?), expected \
             one of `name`, `supply_pressure_pa`, `bulk_modulus_pa`, `stroke_m`"
        );
        let typo = MSG.replace("`supply_pressure`", "`strok_m`");
        assert!(unknown_key_hint(&typo).contains("(did you mean `stroke_m`?)"));
        let upper = MSG.replace("`supply_pressure`", "`Stroke_m`");
        assert!(unknown_key_hint(&upper).contains("(did you mean `stroke_m`?)"));
    }

    #[test]
    fn nothing_close_or_another_message_is_left_as_it_is() {
        let far = MSG.replace("`supply_pressure`", "`colour`");
        assert_eq!(unknown_key_hint(&far), far);
        assert_eq!(
            unknown_key_hint("invalid type: integer"),
            "invalid type: integer"
        );
        // toml's multi-line form: the list ends the first line.
        let toml = format!("TOML parse error at line 2\n{MSG}\n");
        assert!(unknown_key_hint(&toml).contains("did you mean `supply_pressure_pa`"));
    }
}
