//! Robustness (issue 18): robot files as they come, bounded sizes, strict and documented formats,
//! user files never clobbered, translation-invariant cones, one rotation tolerance.
use std::path::PathBuf;
use std::process::{Command, Stdio};

use stride::ocp::{
    Cone, Dynamics, Function, OcpError, Phase, Problem, ProblemLimits, Scalar, Transcription,
};
use stride::robotics::collision::{CollisionModel, CollisionSettings};
use stride::robotics::contact::{Contact, ContactPhase, ContactSequence, Placement};
use stride::robotics::cwc::{ApproxSettings, LorentzApproximation, WrenchRays, validation};
use stride::robotics::kinematics::center_of_mass;
use stride::robotics::locomotion::mpc::{Mpc, MpcSettings};
use stride::robotics::locomotion::{
    LocomotionSettings, LocomotionSolution, ResolvedProblem, RobotSpec, Scenario, solve,
};
use stride::robotics::model::spatial::{ROTATION_TOLERANCE, rotation_deviation};
use stride::robotics::model::{
    ModelError, PackageResolver, RobotData, RobotModel, RootJoint, Srdf,
};
use stride::robotics::occupancy::{
    LearnLimits, RigidTransform, SamplingSettings, SelectionSettings,
};

fn data(path: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(path)
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("stride-robustness-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn load(text: &str) -> Result<RobotModel, ModelError> {
    RobotModel::from_urdf_str(
        text,
        "test.urdf",
        None,
        &PackageResolver::default(),
        RootJoint::FreeFlyer,
    )
}

/// Two links, `b` moved by a revolute joint; `extra` goes inside link `b`, `joint_extra` inside the
/// joint.
fn two_links(extra: &str, joint_extra: &str) -> String {
    format!(
        r#"<robot name="t">
  <link name="a"><inertial><mass value="2"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial></link>
  <link name="b">{extra}</link>
  <joint name="j" type="revolute">
    <parent link="a"/><child link="b"/>
    <origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>{joint_extra}
  </joint>
</robot>"#
    )
}

const INERTIAL_B: &str = r#"<inertial><origin xyz="0 0 0.1" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>"#;

#[test]
fn urdf_with_missing_meshes_loads_with_one_warning_and_its_com_height() {
    // tests/data/missing_meshes/biped.urdf: 5 collision meshes absent (package:// and ../ paths),
    // 3 boxes. The kinematic model loads; one warning names the 5 links; collision checks keep the
    // boxes. Closed form of the CoM height above the soles at the neutral posture (legs straight):
    // (10 * 0.1 + 20 * 0.3 - 2 * 5 * 0.2 - 2 * 3 * 0.6 - 2 * 1 * 0.83) / 48 + 0.85 m.
    let path = data("missing_meshes/biped.urdf");
    let mut m =
        RobotModel::from_urdf_file(&path, &PackageResolver::default(), RootJoint::FreeFlyer)
            .expect("loads without its meshes");
    assert_eq!(m.warnings.len(), 1, "{:?}", m.warnings);
    let w = &m.warnings[0].message;
    for link in ["pelvis", "l_thigh", "l_shin", "r_thigh", "r_shin"] {
        assert!(w.contains(link), "{w}");
    }
    assert!(w.starts_with("5 collision mesh(es) not found"), "{w}");
    assert_eq!(m.geometries.len(), 3, "the boxes stay");
    let c = CollisionModel::new(&m, &CollisionSettings::default()).expect("primitive shapes");
    assert_eq!(c.objects.len(), 3);
    assert!((m.total_mass() - 48.0).abs() < 1e-12);
    let spec = RobotSpec::from_model(&m, &RobotSpec::talos()).expect("soles l_sole, r_sole");
    let expected = (1.0 + 6.0 - 2.0 - 3.6 - 1.66) / 48.0 + 0.85;
    assert!(
        (spec.com_height - expected).abs() < 1e-12,
        "{}",
        spec.com_height
    );
    // The same through a frame of one's own choosing (what --left-foot/--right-foot do).
    m.add_frame(
        "left_foot",
        "l_foot_link",
        stride::robotics::model::Placement::identity(),
    )
    .expect("frame");
    assert!(m.frame_id("left_foot").is_ok());
}

#[test]
fn collada_mesh_hull_has_the_block_extents_in_metres_z_up() {
    // tests/data/collada/meshes/block.dae: a 10 x 20 x 30 block in centimetres (unit meter = 0.01),
    // Y_UP. Read as assimp does: scaled to metres, and (x, y, z) -> (x, -z, y), so its bounding box is
    // x in [0, 0.1], y in [-0.3, 0], z in [0, 0.2] (f32 hull: 1e-6 m).
    let path = data("collada/robot.urdf");
    let m = RobotModel::from_urdf_file(&path, &PackageResolver::default(), RootJoint::Fixed)
        .expect("loads");
    assert!(m.warnings.is_empty(), "{:?}", m.warnings);
    let c = CollisionModel::new(&m, &CollisionSettings::default()).expect("Collada hull");
    let arm = c
        .objects
        .iter()
        .find(|o| o.link == "arm")
        .expect("the arm's mesh");
    let aabb = arm.shape.compute_local_aabb();
    let (lo, hi) = (aabb.mins, aabb.maxs);
    let want_lo = [0.0, -0.3, 0.0];
    let want_hi = [0.1, 0.0, 0.2];
    for k in 0..3 {
        assert!((f64::from(lo[k]) - want_lo[k]).abs() < 1e-6, "{lo:?}");
        assert!((f64::from(hi[k]) - want_hi[k]).abs() < 1e-6, "{hi:?}");
    }
}

#[test]
fn urdf_numbers_are_checked_with_line_element_and_attribute() {
    // NaN, infinities, overflowing literals, words and wrong counts: each an error naming the line,
    // the element (with its link) and the attribute, before urdf-rs sees the file.
    for (bad, attribute, what) in [
        (
            r#"<origin xyz="nan 0 0" rpy="0 0 0"/>"#,
            "xyz",
            "not finite",
        ),
        (
            r#"<origin xyz="0 0 0" rpy="0 inf 0"/>"#,
            "rpy",
            "not finite",
        ),
        (
            r#"<origin xyz="1e400 0 0" rpy="0 0 0"/>"#,
            "xyz",
            "not finite",
        ),
        (
            r#"<origin xyz="0 zero 0" rpy="0 0 0"/>"#,
            "xyz",
            "not a number",
        ),
        (r#"<origin xyz="0 0" rpy="0 0 0"/>"#, "xyz", "expected 3"),
        (
            r#"<origin xyz="1e308 0 0" rpy="0 0 0"/>"#,
            "xyz",
            "larger than 1e6",
        ),
    ] {
        let inertial = format!(
            "<inertial>{bad}<mass value=\"1\"/><inertia ixx=\"0.01\" ixy=\"0\" ixz=\"0\" iyy=\"0.01\" iyz=\"0\" izz=\"0.01\"/></inertial>"
        );
        match load(&two_links(&inertial, "")) {
            Err(ModelError::InvalidAttribute {
                line,
                element,
                attribute: a,
                problem,
                ..
            }) => {
                assert_eq!(line, 3, "{bad}");
                assert_eq!(element, "link name=\"b\"/inertial/origin");
                assert_eq!(a, attribute);
                assert!(problem.contains(what), "{problem}");
            }
            other => panic!("{bad}: expected InvalidAttribute, got {other:?}"),
        }
    }
    let e = load(&two_links(INERTIAL_B, "").replace("velocity=\"1\"", "velocity=\"-inf\""))
        .expect_err("infinite velocity");
    assert!(
        e.to_string()
            .contains("test.urdf:7: <joint name=\"j\"/limit> attribute `velocity`"),
        "{e}"
    );
}

#[test]
fn inertias_masses_mimic_joints_and_cycles() {
    let inertia = |i: &str| format!(r#"<inertial><mass value="1"/><inertia {i}/></inertial>"#);
    // Not positive semi-definite (eigenvalues 0.02, 0, -0.01 ... a negative one): an error.
    let e = load(&two_links(
        &inertia(r#"ixx="0.01" ixy="0.02" ixz="0" iyy="0.01" iyz="0" izz="0.01""#),
        "",
    ))
    .expect_err("indefinite");
    assert!(e.to_string().contains("not positive semi-definite"), "{e}");
    assert!(
        matches!(e, ModelError::InvalidAttribute { ref element, .. } if element.contains("link name=\"b\""))
    );
    // A negative mass: an error.
    let e = load(&two_links(INERTIAL_B, "").replace("<mass value=\"1\"/>", "<mass value=\"-1\"/>"))
        .expect_err("negative mass");
    assert!(e.to_string().contains("mass must be >= 0"), "{e}");
    // PSD but no physical body (0.1 > 0.01 + 0.01): a warning.
    let m = load(&two_links(
        &inertia(r#"ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.1""#),
        "",
    ))
    .expect("loads");
    assert!(
        m.warnings
            .iter()
            .any(|w| w.message.contains("triangle inequality"))
    );
    // A mimic joint moves independently: a warning names it and its master.
    let m = load(&two_links(
        INERTIAL_B,
        r#"<mimic joint="a_master" multiplier="2" offset="0"/>"#,
    ))
    .expect("loads");
    assert!(
        m.warnings
            .iter()
            .any(|w| w.message.contains("joint `j` mimics `a_master`")),
        "{:?}",
        m.warnings
    );
    assert_eq!(m.nv, 7, "the mimic joint is a coordinate");
    // Two 50 kg links in a cycle of joints: not connected to the root, an error naming them.
    let cycle = two_links(INERTIAL_B, "").replace(
        "</robot>",
        r#"<link name="c"><inertial><mass value="50"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
<link name="d"><inertial><mass value="50"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
<joint name="cd" type="revolute"><parent link="c"/><child link="d"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
<joint name="dc" type="revolute"><parent link="d"/><child link="c"/><axis xyz="1 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"#,
    );
    match load(&cycle) {
        Err(ModelError::BadTree { problem, .. }) => {
            assert!(
                problem.contains("\"c\", \"d\"") && problem.contains("100 kg"),
                "{problem}"
            )
        }
        other => panic!("expected BadTree, got {other:?}"),
    }
}

#[test]
fn deep_xml_is_refused_before_the_urdf_parser() {
    // 30 000 nested elements overflowed urdf-rs's stack; the depth is checked on roxmltree's tree.
    let depth = 30_000;
    let text = format!(
        "<robot name=\"deep\">{}{}</robot>",
        "<a>".repeat(depth),
        "</a>".repeat(depth)
    );
    match load(&text) {
        Err(ModelError::Xml { message, .. }) => {
            assert!(message.contains("nested more than 64"), "{message}")
        }
        other => panic!("expected Xml, got {other:?}"),
    }
}

#[test]
fn mesh_paths_resolve_inside_their_roots_only() {
    let dir = temp_dir("roots");
    let pkg = dir.join("pkg/meshes");
    std::fs::create_dir_all(&pkg).expect("dir");
    std::fs::write(pkg.join("m.stl"), b"x").expect("file");
    std::fs::write(dir.join("secret.stl"), b"x").expect("file");
    let r = PackageResolver::new([dir.clone()]);
    assert_eq!(
        r.resolve("package://pkg/meshes/m.stl", None),
        Ok(dir.join("pkg/meshes/m.stl"))
    );
    // `..` that stays in the package is fine; leaving it is refused, as are absolute tails.
    assert!(
        r.resolve("package://pkg/meshes/../meshes/m.stl", None)
            .is_ok()
    );
    for uri in [
        "package://pkg/../secret.stl",
        "package://pkg/../../../../../etc/passwd",
    ] {
        assert!(
            matches!(
                r.resolve(uri, None),
                Err(stride::robotics::model::MeshLookup::Escapes { .. })
            ),
            "{uri}"
        );
    }
    // A doubled slash stays inside the package.
    match r.resolve("package://pkg//etc/passwd", None) {
        Err(stride::robotics::model::MeshLookup::Missing { tried }) => {
            assert!(tried.iter().all(|p| p.starts_with(&dir)), "{tried:?}")
        }
        other => panic!("expected Missing inside the root, got {other:?}"),
    }
    // file:// and absolute paths: inside a root or the URDF's folder only.
    let inside = format!("file://{}", pkg.join("m.stl").display());
    assert!(r.resolve(&inside, None).is_ok());
    for uri in ["file:///etc/passwd", "/etc/passwd"] {
        assert!(
            matches!(
                r.resolve(uri, Some(&pkg)),
                Err(stride::robotics::model::MeshLookup::Escapes { .. })
            ),
            "{uri}"
        );
    }
    // A URDF naming an escaping mesh still loads, with a warning saying so.
    let urdf = two_links(
        &format!(
            "{INERTIAL_B}<collision><geometry><mesh filename=\"package://pkg/../../etc/passwd\"/></geometry></collision>"
        ),
        "",
    );
    let m = RobotModel::from_urdf_str(&urdf, "t.urdf", Some(&dir), &r, RootJoint::Fixed)
        .expect("loads");
    assert!(m.geometries.is_empty());
    assert!(
        m.warnings[0].message.contains("leaves its package"),
        "{:?}",
        m.warnings
    );
}

#[test]
fn srdf_entries_for_unknown_joints_are_skipped_with_one_warning() {
    let mut m = load(&two_links(INERTIAL_B, "")).expect("loads");
    let srdf = r#"<robot name="t">
  <group_state name="half_sitting" group="all">
    <joint name="j" value="0.3"/><joint name="elbow" value="1"/><joint name="wrist" value="2"/>
  </group_state>
  <group_state name="other" group="all"><joint name="elbow" value="0"/></group_state>
</robot>"#;
    m.apply_srdf(&Srdf::from_str(srdf, "t.srdf").expect("parses"))
        .expect("applies");
    assert_eq!(m.warnings.len(), 1);
    let w = &m.warnings[0].message;
    assert!(
        w.starts_with("3 group_state joint(s) not in the URDF")
            && w.contains("half_sitting/elbow, half_sitting/wrist, other/elbow"),
        "{w}"
    );
    let q = m.reference_configuration("half_sitting").expect("kept");
    assert_eq!(q[7], 0.3, "the known joint is set");
}

/// The default settings without the occupancy term (the examples' robots need no mixtures then).
fn no_occupancy() -> LocomotionSettings {
    LocomotionSettings {
        occupancy: false,
        ..LocomotionSettings::default()
    }
}

fn two_steps() -> String {
    let t =
        std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/scenario.md"))
            .expect("docs");
    doc_examples(&t).remove(0)
}

/// The ```json blocks of a markdown page.
fn doc_examples(text: &str) -> Vec<String> {
    text.split("```json\n")
        .skip(1)
        .map(|b| b.split("```").next().unwrap_or("").to_string())
        .collect()
}

#[test]
fn scenario_reference_examples_load_and_unknown_fields_name_the_closest() {
    let t =
        std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("docs/scenario.md"))
            .expect("docs");
    let examples = doc_examples(&t);
    assert_eq!(examples.len(), 2, "two complete examples");
    for e in &examples {
        let s = Scenario::from_json(e).expect("the documented example loads");
        ResolvedProblem::new(&s, &no_occupancy(), None).expect("resolves");
    }
    // A typo at the top level and one deep inside: path, line and the closest known name.
    let typo = examples[0].replace("\"intervals_per_second\"", "\"intervals_per_secnd\"");
    let e = Scenario::from_json(&typo).expect_err("typo").to_string();
    assert!(e.contains("unknown field `intervals_per_secnd`"), "{e}");
    assert!(e.contains("did you mean `intervals_per_second`?"), "{e}");
    assert!(e.contains("line "), "{e}");
    let typo = examples[0].replacen("\"mu\": 0.7", "\"muu\": 0.7", 1);
    let e = Scenario::from_json(&typo).expect_err("typo").to_string();
    assert!(e.contains("at `sequence.phases[0].contacts[0]"), "{e}");
    assert!(e.contains("did you mean `mu`?"), "{e}");
    let typo = examples[0].replacen(
        "\"type\": \"rectangle\", \"vertices\"",
        "\"type\": \"rectangle\", \"vertexes\"",
        1,
    );
    assert!(
        Scenario::from_json(&typo).is_err(),
        "unknown field of a tagged surface"
    );
}

#[test]
fn schemas_are_up_to_date_and_accept_the_bundled_scenarios() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let checked_in = |name: &str| {
        std::fs::read_to_string(root.join("docs/schema").join(name)).expect("checked-in schema")
    };
    let scenario_schema = stride::robotics::json::schema::<Scenario>();
    assert_eq!(
        scenario_schema,
        checked_in("scenario.schema.json"),
        "regenerate with `stride schema scenario > docs/schema/scenario.schema.json`"
    );
    assert_eq!(
        stride::robotics::json::schema::<ResolvedProblem>(),
        checked_in("problem.schema.json"),
        "regenerate with `stride schema problem > docs/schema/problem.schema.json`"
    );
    assert_eq!(
        stride::robotics::json::schema::<LocomotionSolution>(),
        checked_in("solution.schema.json"),
        "regenerate with `stride schema solution > docs/schema/solution.schema.json`"
    );
    // The bundled scenarios and the documented examples validate against the schema (an
    // independent validator); a misspelt field does not.
    let schema: serde_json::Value = serde_json::from_str(&scenario_schema).expect("json");
    let validator = jsonschema::validator_for(&schema).expect("a valid schema");
    for name in stride::robotics::locomotion::BUILTIN_SCENARIOS {
        let s = Scenario::builtin(name, None).expect("bundled");
        let v = serde_json::to_value(&s).expect("json");
        if let Err(e) = validator.validate(&v) {
            panic!("{name}: {e}");
        }
        // And it reads back through the strict reader as the same scenario.
        let back = Scenario::from_json(&serde_json::to_string(&s).expect("json")).expect("reads");
        assert_eq!(back, s);
    }
    let ex: serde_json::Value = serde_json::from_str(&two_steps()).expect("json");
    assert!(validator.is_valid(&ex));
    let mut typo = ex.clone();
    typo["intervals_per_secnd"] = serde_json::json!(10);
    assert!(!validator.is_valid(&typo));
}

#[test]
fn problem_and_solution_json_round_trip_exactly_and_resolve_the_same() {
    // The solve of the documented two-step example, written, read back strictly, written again:
    // identical text; the re-read problem solves to the same iterate bit for bit (same arithmetic).
    let s = Scenario::from_json(&two_steps()).expect("scenario");
    let problem = ResolvedProblem::new(&s, &no_occupancy(), None).expect("resolves");
    assert!(problem.guess.is_some(), "problem.json holds its guess");
    assert!(problem.settings.sqp.time_limit.is_infinite());
    let text = serde_json::to_string_pretty(&problem).expect("json");
    assert!(text.contains("\"time_limit\": null"));
    let back = ResolvedProblem::from_json(&text).expect("reads back");
    assert_eq!(back, problem);
    assert_eq!(serde_json::to_string_pretty(&back).expect("json"), text);
    let sol = solve(&problem, None).expect("solves");
    assert!(sol.converged(), "{}", sol.sqp.message);
    let stext = serde_json::to_string_pretty(&sol).expect("json");
    let sback: LocomotionSolution = stride::robotics::json::from_str(&stext).expect("reads back");
    assert_eq!(serde_json::to_string_pretty(&sback).expect("json"), stext);
    let again = solve(&back, None).expect("solves");
    assert_eq!(again.sqp.z, sol.sqp.z);
    // The row blocks cover the multipliers exactly once, in order.
    let mut next = 0;
    for b in &sol.rows {
        assert_eq!(b.first_row, next);
        next += b.rows;
    }
    assert_eq!(next, sol.sqp.multipliers.len());
}

/// A one-state problem for the OCP-level limits.
struct Drift;
impl Dynamics for Drift {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, _x: &[D], u: &[D], _p: &[D], dx: &mut [D]) {
        dx[0] = u[0];
    }
}
struct Effort;
impl Function for Effort {
    fn dim(&self) -> usize {
        1
    }
    fn eval<D: Scalar>(&self, _x: &[D], u: &[D], _p: &[D], r: &mut [D]) {
        r[0] = u[0];
    }
}

#[test]
fn sizes_derived_from_the_input_are_bounded_before_allocation() {
    // OCP layer: substeps, intervals, variables at build; rows and entries at transcription.
    let phase = |n: usize, substeps: usize| {
        Phase::new("p", Drift, n)
            .substeps(substeps)
            .running_least_squares("e", Effort, &[1.0])
    };
    let too_large = |r: Result<Problem, OcpError>, name: &str| match r {
        Err(OcpError::TooLarge { limit_name, .. }) => assert_eq!(limit_name, name),
        other => panic!("expected TooLarge {name}, got {other:?}"),
    };
    too_large(
        Problem::builder().phase(phase(10, usize::MAX)).build(),
        "max_substeps",
    );
    too_large(
        Problem::builder().phase(phase(usize::MAX, 4)).build(),
        "max_intervals",
    );
    too_large(
        Problem::builder()
            .phase(phase(1000, 1000))
            .limits(ProblemLimits {
                max_rk4_steps: 100_000,
                ..ProblemLimits::default()
            })
            .build(),
        "max_rk4_steps",
    );
    let p = Problem::builder()
        .phase(phase(100, 1).path_constraint("c", Effort, Cone::Nonnegative(1)))
        .limits(ProblemLimits {
            max_entries: 500,
            ..ProblemLimits::default()
        })
        .build()
        .expect("the problem itself is small");
    match Transcription::try_new(&p) {
        Err(OcpError::TooLarge { limit_name, .. }) => assert_eq!(limit_name, "max_entries"),
        other => panic!("expected TooLarge, got {:?}", other.map(|t| t.n())),
    }
    // Locomotion: the error names the scenario field.
    let base = Scenario::from_json(&two_steps()).expect("scenario");
    let settings = no_occupancy();
    for (edit, field) in [
        (
            Box::new(|s: &mut Scenario| s.substeps = usize::MAX) as Box<dyn Fn(&mut Scenario)>,
            "substeps",
        ),
        (
            Box::new(|s: &mut Scenario| s.intervals_per_second = 1e12),
            "sequence.phases[0].duration x intervals_per_second",
        ),
        (
            Box::new(|s: &mut Scenario| {
                for p in &mut s.sequence.phases {
                    p.duration = 4e4;
                }
            }),
            "total duration x intervals_per_second",
        ),
    ] {
        let mut s = base.clone();
        edit(&mut s);
        let e = ResolvedProblem::new(&s, &settings, None).expect_err(field);
        assert!(
            e.to_string().contains(&format!("setting `{field}`"))
                && e.to_string().contains("--limit"),
            "{e}"
        );
    }
    // MPC window and control steps.
    for (mpc, field) in [
        (
            MpcSettings {
                horizon: 1e9,
                ..MpcSettings::default()
            },
            "horizon",
        ),
        (
            MpcSettings {
                steps: Some(usize::MAX),
                ..MpcSettings::default()
            },
            "steps",
        ),
    ] {
        let e = Mpc::new(&base, &mpc, None).expect_err(field).to_string();
        assert!(e.contains(&format!("setting `{field}`")), "{e}");
    }
    // Learning: samples, components.
    let limits = LearnLimits::default();
    let big = SamplingSettings {
        samples: usize::MAX,
        ..SamplingSettings::default()
    };
    let e = limits
        .check(&big, &SelectionSettings::default())
        .expect_err("samples");
    assert!(
        e.to_string().contains("samples = 18446744073709551615"),
        "{e}"
    );
}

#[test]
fn the_cone_approximation_is_translation_invariant() {
    // Every contact of the handrail configuration moved 70 m away (and 30 m sideways, 5 m up): the
    // approximation succeeds, the cone in its own frame is the same to rounding (1e-9 relative: the
    // same arithmetic on coordinates differing by the translation's rounding), and a translated wrench
    // (same force, torque about the world origin shifted by t x f) has the same margin.
    let cfg = validation::builtin("handrail").expect("config");
    let phase = cfg.sequence.phases[cfg.phase].clone();
    let t = [70.0, -30.0, 5.0];
    let moved = ContactPhase {
        contacts: phase
            .contacts
            .iter()
            .map(|c| {
                let mut p = c.placement;
                for k in 0..3 {
                    p.translation[k] += t[k];
                }
                Contact {
                    placement: p,
                    ..c.clone()
                }
            })
            .collect(),
        ..phase.clone()
    };
    let approx = |ph: &ContactPhase| {
        let rays = WrenchRays::from_phase(ph, 4).expect("rays");
        LorentzApproximation::compute(&rays, &ApproxSettings::default()).expect("converges")
    };
    let (a, b) = (approx(&phase), approx(&moved));
    for j in 0..6 {
        assert!(
            (a.outer.d[j] - b.outer.d[j]).abs() < 1e-9,
            "{:?} {:?}",
            a.outer.d,
            b.outer.d
        );
    }
    for k in 0..3 {
        assert!((b.outer.origin[k] - a.outer.origin[k] - t[k]).abs() < 1e-9);
    }
    let inner = (a.inner(0.3).expect("alpha"), b.inner(0.3).expect("alpha"));
    for y in [
        [0.0, 0.0, 1.0, 0.1, -0.2, 0.0],
        [0.2, -0.1, 1.1, 0.0, 0.3, 0.05],
        [0.5, 0.5, 0.2, 1.0, -1.0, 0.5],
    ] {
        let f = [y[0], y[1], y[2]];
        let tf = [
            t[1] * f[2] - t[2] * f[1],
            t[2] * f[0] - t[0] * f[2],
            t[0] * f[1] - t[1] * f[0],
        ];
        let ym = [y[0], y[1], y[2], y[3] + tf[0], y[4] + tf[1], y[5] + tf[2]];
        let (ma, mb) = (inner.0.margin(&y), inner.1.margin(&ym));
        assert!((ma - mb).abs() < 1e-7 * (1.0 + ma.abs()), "{ma} vs {mb}");
    }
    // And the sequence validates and resolves into an OCP 70 m away.
    assert!(ContactSequence::new(vec![moved]).is_ok());
}

#[test]
fn degenerate_rays_are_an_error_in_bounded_time() {
    // Found by the scenario fuzz: a ray without a direction made a NaN column, on which nalgebra's
    // SVD iterated forever. Degenerate rays must come back (within 60 s, a guard far above the
    // milliseconds it takes, so that a regression fails instead of hanging the suite) with an error.
    let cfg = validation::builtin("handrail").expect("config");
    let phase = cfg.sequence.phases[cfg.phase].clone();
    let rays = WrenchRays::from_phase(&phase, 4).expect("rays");
    let mut zero = rays.clone();
    zero.rays[3] = [0.0; 6];
    let mut huge = rays.clone();
    for r in &mut huge.rays {
        for v in r.iter_mut() {
            *v *= 1e300;
        }
    }
    let within_a_minute = |rays: WrenchRays| {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(LorentzApproximation::compute(
                &rays,
                &ApproxSettings::default(),
            ));
        });
        rx.recv_timeout(std::time::Duration::from_secs(60))
            .expect("an answer within 60 s")
    };
    let e = within_a_minute(zero).expect_err("a zero ray has no direction");
    assert!(e.to_string().contains("zero ray"), "{e}");
    // Rays are directions: scaled by 1e300 (their squares overflow) they give the same cone.
    let a = within_a_minute(rays).expect("converges");
    let b = within_a_minute(huge).expect("converges on huge rays");
    for j in 0..6 {
        assert!((a.outer.d[j] - b.outer.d[j]).abs() < 1e-12, "{j}");
    }
}

#[test]
fn one_rotation_tolerance_for_every_check() {
    // A rotation 5e-7 off orthonormal passes both the contact and the occupancy checks; 5e-6 off
    // fails both (the tolerance is 1e-6 on max(|R'R - I|, |det R - 1|)).
    for (eps, ok) in [(5e-7, true), (5e-6, false)] {
        let r = [
            [1.0 + eps / 2.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ];
        assert_eq!(rotation_deviation(&r) <= ROTATION_TOLERANCE, ok, "{eps}");
        let p = Placement {
            rotation: r,
            translation: [0.0; 3],
        };
        assert_eq!(p.validate("c").is_ok(), ok, "contact check, {eps}");
        assert_eq!(
            RigidTransform::new(r, [0.0; 3]).is_ok(),
            ok,
            "occupancy check, {eps}"
        );
    }
    // A reflection is no rotation for either.
    let m = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]];
    assert!(RigidTransform::new(m, [0.0; 3]).is_err());
    assert!(
        Placement {
            rotation: m,
            translation: [0.0; 3]
        }
        .validate("c")
        .is_err()
    );
}

fn stride() -> Command {
    Command::new(env!("CARGO_BIN_EXE_stride"))
}

#[test]
fn cli_never_overwrites_inputs_and_keeps_results_of_earlier_runs() {
    let dir = temp_dir("cli");
    let scenario = dir.join("two-steps.json");
    std::fs::write(&scenario, two_steps()).expect("write");
    let out = dir.join("out");
    let run = |args: &[&str]| stride().args(args).output().expect("stride runs");
    let ok = run(&[
        "solve",
        scenario.to_str().expect("utf8"),
        "--quiet",
        "--no-compare",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let problem = out.join("problem.json");
    let before = std::fs::read(&problem).expect("written");
    // Re-solving problem.json into its own folder would overwrite it: refused before solving.
    let r = run(&[
        "solve",
        problem.to_str().expect("utf8"),
        "--quiet",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(!r.status.success());
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("refusing to write"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert_eq!(std::fs::read(&problem).expect("kept"), before);
    // A failed solve (one iteration allowed) writes NAME.failed.EXT and keeps the earlier results.
    let r = run(&[
        "solve",
        problem.to_str().expect("utf8"),
        "--quiet",
        "--max-iter",
        "1",
        "--out",
        dir.join("out").join("retry").to_str().expect("utf8"),
    ]);
    assert!(!r.status.success());
    assert!(dir.join("out/retry/solution.failed.json").is_file());
    assert!(!dir.join("out/retry/solution.json").exists());
    assert!(String::from_utf8_lossy(&r.stderr).contains("MaxIterations"));
    // `cwc --svg` onto its scenario and `learn --out` onto its URDF are refused.
    let seq = dir.join("seq.json");
    let phase = Scenario::from_json(&two_steps()).expect("s").sequence;
    std::fs::write(&seq, phase.to_json().expect("json")).expect("write");
    let before = std::fs::read(&seq).expect("seq");
    let r = run(&[
        "cwc",
        "--scenario",
        seq.to_str().expect("utf8"),
        "--samples",
        "10",
        "--svg",
        seq.to_str().expect("utf8"),
    ]);
    assert!(!r.status.success());
    assert_eq!(std::fs::read(&seq).expect("kept"), before);
    let urdf = dir.join("robot.urdf");
    std::fs::copy(data("collada/robot.urdf"), &urdf).expect("copy");
    let before = std::fs::read(&urdf).expect("urdf");
    let r = run(&[
        "learn",
        "--urdf",
        urdf.to_str().expect("utf8"),
        "--out",
        urdf.to_str().expect("utf8"),
    ]);
    assert!(!r.status.success());
    assert!(String::from_utf8_lossy(&r.stderr).contains("refusing to write"));
    assert_eq!(std::fs::read(&urdf).expect("kept"), before);
    // A result with a non-finite number is a failure: a mass of 1e308 kg overflows the forces in N.
    let heavy = dir.join("heavy.json");
    std::fs::write(
        &heavy,
        two_steps().replace("\"mass\": 93.0", "\"mass\": 1e308"),
    )
    .expect("write");
    let r = run(&[
        "solve",
        heavy.to_str().expect("utf8"),
        "--quiet",
        "--no-compare",
        "--out",
        dir.join("heavy").to_str().expect("utf8"),
    ]);
    assert!(!r.status.success());
    assert!(
        String::from_utf8_lossy(&r.stderr).contains("non-finite"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    assert!(!dir.join("heavy/trajectory.csv").exists());
    assert!(dir.join("heavy/trajectory.failed.csv").is_file());
}

#[test]
fn cli_exits_quietly_on_a_closed_pipe() {
    // The reader is gone before the first write (as `stride ... | head` after head exits): exit 0,
    // nothing on stderr.
    for args in [
        &["schema", "problem"][..],
        &["inspect", "--robot", "talos"][..],
    ] {
        let mut child = stride()
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("stride runs");
        drop(child.stdout.take());
        let out = child.wait_with_output().expect("ends");
        assert!(out.status.success(), "{args:?}: {:?}", out.status);
        assert!(
            out.stderr.is_empty(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

#[test]
fn cli_names_contact_frames_and_foot_size() {
    // The biped has soles `l_sole`/`r_sole` (known aliases) and foot links; naming the foot links
    // instead changes the CoM height by the 0.05 m between them.
    let urdf = data("missing_meshes/biped.urdf");
    let run = |extra: &[&str]| {
        let mut a = vec!["inspect", "--urdf", urdf.to_str().expect("utf8")];
        a.extend_from_slice(extra);
        let o = stride().args(&a).output().expect("runs");
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(
            String::from_utf8_lossy(&o.stderr).contains("warning: "),
            "the missing meshes are reported"
        );
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).expect("json");
        j["frames"][0]["com_in_frame"][2].as_f64().expect("z")
    };
    let soles = run(&[]);
    let links = run(&["--left-foot", "l_foot_link", "--right-foot", "r_foot_link"]);
    assert!((soles - links - 0.05).abs() < 1e-12, "{soles} {links}");
    let o = stride()
        .args([
            "inspect",
            "--urdf",
            urdf.to_str().expect("utf8"),
            "--left-foot",
            "nope",
        ])
        .output()
        .expect("runs");
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--left-foot nope"));
}

/// Used by the fuzz module too.
pub fn example_scenario() -> String {
    two_steps()
}

/// A data file's path, for the fuzz module.
pub fn data_path(p: &str) -> PathBuf {
    data(p)
}

#[test]
fn urdf_model_com_is_finite_for_the_fixtures() {
    for f in ["missing_meshes/biped.urdf", "collada/robot.urdf"] {
        let m =
            RobotModel::from_urdf_file(data(f), &PackageResolver::default(), RootJoint::FreeFlyer)
                .expect("loads");
        let mut d = RobotData::new(&m);
        let c = center_of_mass(&m, &mut d, &m.neutral()).expect("com");
        assert!(c.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn occupancy_means_beyond_any_workspace_are_refused() {
    // Found by the occupancy fuzz: a mean of 1e308 m loaded, and its cost's gradient was NaN.
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("robotics/data/occupancy/hrp2_reduced.json");
    let text = std::fs::read_to_string(path).expect("shipped model");
    let mut v: serde_json::Value = serde_json::from_str(&text).expect("json");
    v["end_effectors"]["left_foot"]["gmm"]["means"][0][0] = serde_json::json!(1e308);
    let e = stride::robotics::occupancy::OccupancyModel::from_json_str(&v.to_string())
        .expect_err("refused");
    let m = e.to_string();
    assert!(
        m.contains("left_foot") && m.contains("means") && m.contains("1e308"),
        "{m}"
    );
}
