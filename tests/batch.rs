//! `stride batch` and `stride generate`: a batch resumes without solving finished cases again, the
//! shards of `--shard K/N` partition the set, and a failed case is reported without stopping the
//! others. Scenarios come from the walk family (2-6 steps), a second or so per solve in debug.
use crate::command::{json, scratch, stride, text};
use std::collections::BTreeSet;
use std::path::Path;

use robotics::locomotion::LocomotionSettings;
use robotics::locomotion::batch::solve_scenario;
use robotics::locomotion::family::FamilySpec;
use robotics::occupancy::ShippedMixtures;

/// The case folders of a batch output that hold a finished record.
fn finished(out: &Path) -> BTreeSet<String> {
    std::fs::read_dir(out)
        .map(|r| {
            r.filter_map(|e| e.ok())
                .filter(|e| e.path().join("record.json").is_file())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn batch_reports_a_failed_case_solves_the_others_and_resumes_without_resolving() {
    let dir = scratch("resume");
    let g = stride(
        &dir,
        &["generate", "walk:3", "--seed", "5", "--out", "lib.jsonl"],
    );
    assert!(g.status.success(), "{}", text(&g));
    // A fourth line that is not a scenario: it fails alone.
    let mut lib = std::fs::read_to_string(dir.join("lib.jsonl")).unwrap();
    assert_eq!(lib.lines().count(), 3);
    lib.push_str("{\"name\": \"broken\"}\n");
    std::fs::write(dir.join("lib.jsonl"), &lib).unwrap();
    let args = ["batch", "lib.jsonl", "--out", "out", "--jobs", "2"];
    let first = stride(&dir, &args);
    let t = text(&first);
    assert_eq!(first.status.code(), Some(1), "one case fails: {t}");
    let out = dir.join("out");
    assert_eq!(finished(&out).len(), 4, "{t}");
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["summary"]["statuses"]["Converged"], 3, "{t}");
    assert_eq!(summary["summary"]["statuses"]["Error"], 1, "{t}");
    let failed = summary["summary"]["failed"].as_array().unwrap();
    assert_eq!(failed.len(), 1);
    assert_eq!(failed[0][0], "00004-invalid");
    assert!(
        t.contains("00004-invalid"),
        "the table names the failed case: {t}"
    );
    for id in finished(&out) {
        if id != "00004-invalid" {
            assert!(out.join(&id).join("trajectory.csv").is_file(), "{id}");
        }
    }
    // Run again: nothing is solved, no record is rewritten.
    let stamp = |id: &str| {
        std::fs::metadata(out.join(id).join("record.json"))
            .and_then(|m| m.modified())
            .unwrap()
    };
    let ids: Vec<String> = finished(&out).into_iter().collect();
    let before: Vec<_> = ids.iter().map(|i| stamp(i)).collect();
    let second = stride(&dir, &args);
    let t2 = text(&second);
    assert!(t2.contains("4 finished earlier, 0 to solve"), "{t2}");
    let after: Vec<_> = ids.iter().map(|i| stamp(i)).collect();
    assert_eq!(before, after, "a finished case was solved again");
    // An interrupted case (no record) is solved again, and only it.
    std::fs::remove_file(out.join(&ids[0]).join("record.json")).unwrap();
    let third = stride(&dir, &args);
    let t3 = text(&third);
    assert!(t3.contains("3 finished earlier, 1 to solve"), "{t3}");
    assert!(out.join(&ids[0]).join("record.json").is_file());
    // --retry-failed takes the failed case again.
    let fourth = stride(&dir, &[&args[..], &["--retry-failed"]].concat());
    assert!(
        text(&fourth).contains("3 finished earlier, 1 to solve"),
        "{}",
        text(&fourth)
    );
}

#[test]
fn batch_shards_partition_the_set_and_solve_as_a_direct_solve_does() {
    let dir = scratch("shards");
    let mut seen = BTreeSet::new();
    for k in 1..=2 {
        let shard = format!("{k}/2");
        let o = stride(
            &dir,
            &[
                "batch",
                "--generate",
                "walk:4",
                "--seed",
                "2",
                "--shard",
                &shard,
                "--out",
                "out",
                "--jobs",
                "1",
            ],
        );
        assert!(o.status.success(), "{}", text(&o));
        let s = json(&dir.join(format!("out/summary.shard-{k}-of-2.json")));
        let ids: BTreeSet<String> = s["cases"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["id"].as_str().unwrap().to_string())
            .collect();
        assert_eq!(ids.len(), 2, "shard {shard}: {ids:?}");
        assert!(seen.is_disjoint(&ids), "shards overlap: {seen:?} {ids:?}");
        seen.extend(ids);
    }
    let all: BTreeSet<String> = (0..4).map(|i| format!("walk-{i:04}")).collect();
    assert_eq!(seen, all);
    assert_eq!(finished(&dir.join("out")), all);
    // The batch solved each case as the library's direct solve does (same family, seed and
    // defaults): objective to 1e-9 relative (the same arithmetic; only the thread split may differ).
    let lib = "walk:4".parse::<FamilySpec>().unwrap().generate(2).unwrap();
    let settings = LocomotionSettings::default();
    let (_, sol) = solve_scenario(&lib[3], &settings, ShippedMixtures::Stance).unwrap();
    let rec = json(&dir.join("out/walk-0003/record.json"));
    let obj = rec["objective"].as_f64().unwrap();
    assert!(
        (obj - sol.sqp.objective).abs() <= 1e-9 * (1.0 + obj.abs()),
        "{obj} vs {}",
        sol.sqp.objective
    );
    assert_eq!(rec["iterations"], sol.sqp.iterations);
}

#[test]
fn batch_rejects_a_bad_shard_and_a_bad_family_naming_them() {
    let dir = scratch("bad");
    let o = stride(
        &dir,
        &[
            "batch",
            "--generate",
            "walk:2",
            "--shard",
            "3/2",
            "--out",
            "o",
        ],
    );
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("shard") && text(&o).contains("3/2"));
    let o = stride(&dir, &["generate", "hop:2", "--out", "x.jsonl"]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("family") && text(&o).contains("hop:2"));
}
