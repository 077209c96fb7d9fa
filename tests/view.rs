//! The motion page (`motion.html`) without a browser: what `stride solve --whole-body` and
//! `stride view` write holds the scene as valid JSON with the right frames, loads nothing from
//! outside, and agrees with the other result files. The page in a real browser: `viewer/test/e2e.mjs`.
use crate::command::{scratch, stride, text};
use std::path::Path;

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The text between `start` and the next `end` after it.
fn between<'a>(page: &'a str, start: &str, end: &str) -> &'a str {
    let a = page
        .find(start)
        .unwrap_or_else(|| panic!("no `{start}` in the page"))
        + start.len();
    let b = a + page[a..].find(end).expect("the element ends");
    &page[a..b]
}

/// The scene JSON of a page (the viewer's `stride-scene` element).
fn scene(page: &str) -> serde_json::Value {
    let json = between(
        page,
        r#"<script type="application/json" id="stride-scene">"#,
        "</script>",
    );
    serde_json::from_str(json).expect("the scene is valid JSON")
}

fn v3(v: &serde_json::Value) -> [f64; 3] {
    [0, 1, 2].map(|i| v[i].as_f64().expect("a number"))
}

#[test]
fn motion_page_of_a_whole_body_walk() {
    let dir = scratch("walk");
    let d = dir.to_str().unwrap();
    let out = stride(
        Path::new("."),
        &[
            "solve",
            "walk",
            "--robot",
            "talos",
            "--control",
            "forces",
            "--whole-body",
            "--no-compare",
            "--quiet",
            "--out",
            d,
        ],
    );
    assert!(out.status.success(), "{}", text(&out));
    let page = read(&dir.join("motion.html"));
    let s = scene(&page);
    assert_eq!(s["format"], stride::view::SCENE_FORMAT);
    assert_eq!(s["control"], "forces");
    // The walk is followed (stride solve exited 0): the page says so.
    assert_eq!(s["whole_body_verdict"], "every task followed");

    // Nothing from outside: every src/href is a data: URL and the import map holds only data: URLs.
    for attr in ["src=\"", "href=\""] {
        for (at, _) in page.match_indices(attr) {
            let url = &page[at + attr.len()..];
            assert!(
                url.starts_with("data:"),
                "external {attr}: {}",
                &url[..60.min(url.len())]
            );
        }
    }
    let map: serde_json::Value =
        serde_json::from_str(between(&page, r#"<script type="importmap">"#, "</script>"))
            .expect("the import map is valid JSON");
    let imports = map["imports"].as_object().expect("imports");
    assert_eq!(imports.len(), 3);
    for (name, url) in imports {
        assert!(
            url.as_str()
                .unwrap()
                .starts_with("data:text/javascript;base64,"),
            "{name}"
        );
    }

    // The frames: whole-body samples (first and last included) at most 25 per second, none of the
    // gaps wider than needed (1/25 s plus one sample).
    let wb: serde_json::Value = serde_json::from_str(&read(&dir.join("wholebody.json"))).unwrap();
    let times: Vec<f64> = wb["times"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_f64().unwrap())
        .collect();
    let dt = wb["dt"].as_f64().unwrap();
    let body = &s["body"];
    let frames: Vec<f64> = body["times"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| t.as_f64().unwrap())
        .collect();
    assert!(frames.len() > 10, "{} frames", frames.len());
    // The scene rounds times to 1e-4 s.
    let close = |a: f64, b: f64| (a - b).abs() <= 5.1e-5;
    assert!(close(frames[0], times[0]) && close(*frames.last().unwrap(), *times.last().unwrap()));
    for f in &frames {
        assert!(
            times.iter().any(|t| close(*t, *f)),
            "frame {f} is not a sample"
        );
    }
    for w in frames.windows(2).take(frames.len().saturating_sub(2)) {
        let gap = w[1] - w[0];
        assert!(
            gap >= 1.0 / 25.0 - 1e-4 && gap <= 1.0 / 25.0 + dt + 1e-4,
            "gap {gap}"
        );
    }
    assert_eq!(body["joint_count"], wb["joints"].as_array().unwrap().len());
    let n_bodies = body["bodies"].as_array().unwrap().len();
    assert!(n_bodies > 10, "{n_bodies} bodies with shapes");
    for p in body["poses"].as_array().unwrap() {
        assert_eq!(p.as_array().unwrap().len(), 7 * n_bodies);
    }

    // The plan agrees with trajectory.csv (node rows; the scene rounds to 1e-4).
    let csv = read(&dir.join("trajectory.csv"));
    let rows: Vec<Vec<f64>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|x| x.parse().unwrap()).collect())
        .collect();
    let plan = &s["plan"];
    assert_eq!(plan["times"].as_array().unwrap().len(), rows.len());
    for (k, r) in rows.iter().enumerate() {
        let c = v3(&plan["com"][k]);
        for j in 0..3 {
            assert!(
                (c[j] - r[3 + j]).abs() <= 5.1e-5,
                "node {k}: c {c:?} vs csv {r:?}"
            );
        }
        // The point forces add up to the total force (each rounded to 1e-4 N, up to 8 points).
        let f = v3(&plan["force"][k]);
        let mut sum = [0.0; 3];
        for p in plan["point_forces"][k].as_array().unwrap() {
            for j in 0..3 {
                sum[j] += p[3 + j].as_f64().unwrap();
            }
        }
        for j in 0..3 {
            assert!((sum[j] - f[j]).abs() <= 1e-3, "node {k}: {sum:?} vs {f:?}");
        }
    }

    // The feet's paths start on their first contact patches (the whole-body stance error is far
    // below a millimetre; 1 cm leaves room for the patch centre's rounding).
    for swing in s["swings"].as_array().unwrap() {
        let e = swing["effector"].as_str().unwrap();
        let Some(patch) = s["surfaces"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["effector"] == e && p["phases"][0] == 0)
        else {
            continue;
        };
        let vs = patch["vertices"].as_array().unwrap();
        let mut centre = [0.0; 3];
        for v in vs {
            let v = v3(v);
            for j in 0..3 {
                centre[j] += v[j] / vs.len() as f64;
            }
        }
        let start = v3(&swing["points"][0]);
        let gap = (0..3)
            .map(|j| (start[j] - centre[j]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(gap < 0.01, "{e}: starts {gap} m from its patch");
    }

    // `stride view` writes the same page again from the folder.
    let again = dir.join("again.html");
    let out = stride(
        Path::new("."),
        &["view", d, "--out", again.to_str().unwrap()],
    );
    assert!(out.status.success(), "{}", text(&out));
    assert!(read(&again) == page, "stride view wrote another page");

    // An older folder without wholebody.json: contacts, CoM and forces, and a note saying so.
    let plain = scratch("plain");
    for f in ["problem.json", "solution.json"] {
        std::fs::copy(dir.join(f), plain.join(f)).unwrap();
    }
    let out = stride(Path::new("."), &["view", plain.to_str().unwrap()]);
    assert!(out.status.success(), "{}", text(&out));
    let p = scene(&read(&plain.join("motion.html")));
    assert!(p["body"].is_null());
    assert!(
        p["notes"][0]
            .as_str()
            .unwrap()
            .contains("no whole-body motion")
    );
    assert_eq!(p["plan"], s["plan"]);

    // The motion of one robot with the model of another: a clear error naming the file and field.
    let out = stride(
        Path::new("."),
        &[
            "view",
            d,
            "--robot",
            "hrp2",
            "--out",
            again.to_str().unwrap(),
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
    assert!(
        err.contains("wholebody.json") && err.contains("field `robot`"),
        "{err}"
    );

    // A folder without results.
    let empty = scratch("empty");
    let out = stride(Path::new("."), &["view", empty.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
    assert!(String::from_utf8_lossy(&out.stderr).contains("solution.json"));
    for d in [dir, plain, empty] {
        let _ = std::fs::remove_dir_all(d);
    }
}
