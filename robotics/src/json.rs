//! Strict reading of the JSON files users write or pass back (scenarios, `problem.json`, occupancy
//! models): every type rejects unknown fields (`#[serde(deny_unknown_fields)]`), and an error says
//! where (the path `sequence.phases[2].contacts[0].mu`, line and column), what, and for a misspelt
//! field the closest known name. JSON Schemas of the formats come from the same types ([`schema`]).

/// The known name closest to `name` by edit distance, if it is close enough to be a likely typo
/// (at most a third of the name's length plus one edits).
pub fn closest<'a>(name: &str, known: &[&'a str]) -> Option<&'a str> {
    known
        .iter()
        .map(|k| (strsim::levenshtein(name, k), *k))
        .filter(|(d, _)| *d <= name.chars().count() / 3 + 1)
        .min()
        .map(|(_, k)| k)
}

/// The names in backquotes of serde's `unknown field `x`, expected one of `a`, `b`` message: the
/// unknown one first, then the known ones.
fn quoted(message: &str) -> Vec<&str> {
    message.split('`').skip(1).step_by(2).collect()
}

/// Parses `text` as a `T`, strictly: an error message names the path of the offending value, its line
/// and column, and suggests the closest known field for an unknown one.
///
/// # Errors
/// The message, ready to print.
pub fn from_str<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, String> {
    let mut de = serde_json::Deserializer::from_str(text);
    let result: Result<T, _> = serde_path_to_error::deserialize(&mut de);
    match result {
        Ok(v) => {
            de.end().map_err(|e| e.to_string())?;
            Ok(v)
        }
        Err(e) => {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let message = inner.to_string();
            let mut out = if path.is_empty() || path == "." {
                message.clone()
            } else {
                format!("at `{path}`: {message}")
            };
            if message.starts_with("unknown field") {
                let names = quoted(&message);
                if let Some((unknown, known)) = names.split_first()
                    && let Some(c) = closest(unknown, known)
                {
                    out.push_str(&format!(" (did you mean `{c}`?)"));
                }
            }
            Err(out)
        }
    }
}

/// The JSON Schema (draft 2020-12) of a type, pretty-printed, as checked into `docs/schema/`.
pub fn schema<T: schemars::JsonSchema>() -> String {
    let s = schemars::schema_for!(T);
    let mut text = serde_json::to_string_pretty(&s).unwrap_or_default();
    text.push('\n');
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closest_names_a_typo_and_nothing_else() {
        let known = ["intervals_per_second", "substeps", "name"];
        assert_eq!(
            closest("intervals_per_secnd", &known),
            Some("intervals_per_second")
        );
        assert_eq!(closest("substep", &known), Some("substeps"));
        assert_eq!(closest("completely_else", &known), None);
    }
}
