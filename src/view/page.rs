//! The page writer: the template with the scene JSON, the viewer script and three.js filled in.
use base64::Engine as _;

use super::Scene;

/// The file name of the page in a results folder.
pub const PAGE_NAME: &str = "motion.html";

const TEMPLATE: &str = include_str!("../../viewer/src/page.html");
const VIEWER: &str = include_str!("../../viewer/src/viewer.js");
const THREE_CORE: &str = include_str!("../../viewer/vendor/three.core.min.js");
const THREE_MODULE: &str = include_str!("../../viewer/vendor/three.module.min.js");
const ORBIT_CONTROLS: &str = include_str!("../../viewer/vendor/OrbitControls.js");
/// How `three.module.min.js` names its core; a `data:` module has no base URL to resolve it
/// against, so the page imports the core by a bare name of its import map instead.
const CORE_RELATIVE: &str = "\"./three.core.min.js\"";
const CORE_BARE: &str = "\"three/core\"";

/// A JavaScript module as a `data:` URL.
fn data_url(source: &str) -> String {
    format!(
        "data:text/javascript;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(source)
    )
}

/// The import map of the page: three.js, its core and OrbitControls, all inline.
fn import_map() -> String {
    let module = THREE_MODULE.replace(CORE_RELATIVE, CORE_BARE);
    serde_json::json!({
        "imports": {
            "three": data_url(&module),
            "three/core": data_url(THREE_CORE),
            "three/addons/controls/OrbitControls.js": data_url(ORBIT_CONTROLS),
        }
    })
    .to_string()
}

/// Text safe inside `<script>`: `</` is written `<\/` (the same string in JSON and JavaScript
/// strings), so no `</script>` in the data ends the element.
fn script_safe(text: &str) -> String {
    text.replace("</", "<\\/")
}

/// HTML-escapes a title.
fn escape_html(text: &str) -> String {
    text.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The page of `scene`: one HTML file holding the scene, the viewer and three.js.
///
/// # Errors
/// When the scene cannot be serialized (a non-finite number is written as `null` by serde_json,
/// so this does not happen for finite results).
pub fn write_page(scene: &Scene) -> anyhow::Result<String> {
    let title = format!("stride: {} on {}", scene.scenario, scene.robot);
    let json = script_safe(&serde_json::to_string(scene)?);
    let parts = [
        ("{{TITLE}}", escape_html(&title)),
        ("{{IMPORT_MAP}}", script_safe(&import_map())),
        ("{{SCENE}}", json),
        ("{{VIEWER}}", script_safe(VIEWER)),
    ];
    // One pass over the template: a placeholder inside filled-in text is left alone.
    let mut out =
        String::with_capacity(parts.iter().map(|(_, s)| s.len()).sum::<usize>() + TEMPLATE.len());
    let mut rest = TEMPLATE;
    loop {
        let next = parts
            .iter()
            .filter_map(|(key, value)| rest.find(key).map(|at| (at, *key, value)))
            .min_by_key(|(at, _, _)| *at);
        match next {
            Some((at, key, value)) => {
                out.push_str(&rest[..at]);
                out.push_str(value);
                rest = &rest[at + key.len()..];
            }
            None => {
                out.push_str(rest);
                break;
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_module_imports_its_core_by_the_relative_name_replaced() {
        // If a three.js update renames its core, the page would fail to load: caught here.
        assert_eq!(THREE_MODULE.matches(CORE_RELATIVE).count(), 2);
        assert!(!import_map().contains("three.core.min.js\""));
    }

    #[test]
    fn script_text_cannot_close_its_element() {
        let s = script_safe(r#"{"name":"</script><b>"}"#);
        assert!(!s.contains("</"));
        let v: serde_json::Value = serde_json::from_str(&s).unwrap();
        assert_eq!(v["name"], "</script><b>");
    }
}
