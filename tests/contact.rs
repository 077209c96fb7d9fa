//! Contacts, phases, sequences, generators and friction cones.
use stride::robotics::contact::*;

/// x of each foot in a phase (None if the foot is not in contact).
fn feet_x(p: &ContactPhase) -> (Option<f64>, Option<f64>) {
    (
        p.contact("left_foot").map(|c| c.position().x),
        p.contact("right_foot").map(|c| c.position().x),
    )
}

#[test]
fn long_steps_sequence_is_expressible_exactly() {
    // Thesis Exp. 1 / issue 7 `long-steps`: DS 1.0 at x = 0, four SS of 1.2 s separated by DS of 0.4 s,
    // right foot to 0.45, left to 0.90, right to 1.35, left closing at 1.35, final DS 1.0 s: 8.0 s.
    let p = WalkParams {
        stride: 0.9,
        steps: 4,
        foot_spacing: 0.19,
        first_foot: Foot::Right,
        close_last_step: true,
        foot: FootSize::HRP2,
        mu: 0.7,
        durations: SupportDurations {
            single: 1.2,
            double: 0.4,
            triple: 0.4,
            initial: Some(1.0),
            final_: Some(1.0),
            bounds_fraction: None,
        },
    };
    let s = p.build().unwrap();
    let expect: [(Option<f64>, Option<f64>, f64); 9] = [
        (Some(0.0), Some(0.0), 1.0),
        (Some(0.0), None, 1.2),
        (Some(0.0), Some(0.45), 0.4),
        (None, Some(0.45), 1.2),
        (Some(0.9), Some(0.45), 0.4),
        (Some(0.9), None, 1.2),
        (Some(0.9), Some(1.35), 0.4),
        (None, Some(1.35), 1.2),
        (Some(1.35), Some(1.35), 1.0),
    ];
    assert_eq!(s.phases.len(), expect.len());
    // Positions are sums of 0.45 m halves: exact to rounding (1e-12).
    for (k, (ph, (l, r, d))) in s.phases.iter().zip(expect).enumerate() {
        let (pl, pr) = feet_x(ph);
        assert_eq!(pl.is_some(), l.is_some(), "phase {k}");
        assert_eq!(pr.is_some(), r.is_some(), "phase {k}");
        if let (Some(a), Some(b)) = (pl, l) {
            assert!((a - b).abs() < 1e-12, "phase {k}: left x {a} vs {b}");
        }
        if let (Some(a), Some(b)) = (pr, r) {
            assert!((a - b).abs() < 1e-12, "phase {k}: right x {a} vs {b}");
        }
        assert!((ph.duration - d).abs() < 1e-12, "phase {k} duration");
        for c in &ph.contacts {
            let y = c.position().y;
            assert!((y.abs() - 0.095).abs() < 1e-12 && (y > 0.0) == (c.effector == "left_foot"));
        }
    }
    assert!((s.total_duration() - 8.0).abs() < 1e-12);
    // HRP-2 soles: 4 vertices 0.24 x 0.14 around the centre.
    let cones = s.phases[0].contacts[0].friction_cones();
    assert_eq!(cones.len(), 4);
    let xs: Vec<f64> = cones.iter().map(|c| c.point.x).collect();
    let spread =
        xs.iter().cloned().fold(f64::MIN, f64::max) - xs.iter().cloned().fold(f64::MAX, f64::min);
    assert!((spread - 0.24).abs() < 1e-12);
}

#[test]
fn stairs_generator_places_feet_on_treads() {
    // Six 10 cm steps 30 cm long, SS 1.4 s, DS 0.2 s, the generator's default alternating gait (the
    // bundled `stairs-10cm` climbs step-to: see `locomotion::stairs_scenarios_last_as_in_table_4_1`).
    let p = StairsParams {
        step_height: 0.10,
        step_length: 0.30,
        steps: 6,
        durations: SupportDurations {
            single: 1.4,
            double: 0.2,
            initial: None,
            final_: None,
            ..SupportDurations::default()
        },
        ..StairsParams::default()
    };
    let s = p.build().unwrap();
    // 1 initial DS + 7 swings (6 stairs + closing) x (SS, DS).
    assert_eq!(s.phases.len(), 1 + 2 * 7);
    for ph in &s.phases {
        let want = if ph.contacts.len() == 1 { 1.4 } else { 0.2 };
        assert!((ph.duration - want).abs() < 1e-12);
        for c in &ph.contacts {
            let p = c.position();
            let k = (p.x / 0.30).round();
            assert!(
                (p.x - 0.30 * k).abs() < 1e-12 && (p.z - 0.10 * k).abs() < 1e-12,
                "foot off a tread: {p:?}"
            );
        }
    }
    let last = s.phases.last().unwrap();
    // Both feet end on stair 6 at x = 6 x 0.3 (1e-12: rounding of the product).
    let (l, r) = feet_x(last);
    assert!((l.unwrap() - 1.8).abs() < 1e-12 && (r.unwrap() - 1.8).abs() < 1e-12);
    let step_to = StairsParams {
        gait: StairGait::StepTo,
        ..p
    }
    .build()
    .unwrap();
    assert_eq!(step_to.phases.len(), 1 + 2 * 12);
}

#[test]
fn handrail_generator_durations_and_rail_geometry() {
    // Four 15 cm steps, right hand on the rail, DS 1.8 s, triple 0.4 s, the generator's default
    // alternating gait (the bundled `stairs-handrail-15cm` climbs step-to).
    let p = HandrailParams {
        stairs: StairsParams {
            step_height: 0.15,
            steps: 4,
            durations: SupportDurations {
                single: 1.8,
                double: 1.8,
                triple: 0.4,
                initial: None,
                final_: None,
                bounds_fraction: Some(0.3),
            },
            ..StairsParams::default()
        },
        side: HandrailSide::Right,
        ..HandrailParams::default()
    };
    let s = p.build().unwrap();
    let mut saw_hand_move = false;
    for (k, ph) in s.phases.iter().enumerate() {
        let n = ph.contacts.len();
        assert!(n == 2 || n == 3, "phase {k} has {n} contacts");
        let want = if n == 3 { 0.4 } else { 1.8 };
        assert!((ph.duration - want).abs() < 1e-12);
        let [lo, hi] = ph.duration_bounds.unwrap();
        assert!((lo - 0.7 * want).abs() < 1e-12 && (hi - 1.3 * want).abs() < 1e-12);
        if let Some(h) = ph.contact("right_hand") {
            assert_eq!(h.surface, ContactSurface::Point);
            let x = h.position();
            // Rail: z = 0.9 + x * 0.15 / 0.30 at y = -0.45.
            assert!((x.z - (0.9 + x.x * 0.5)).abs() < 1e-12 && (x.y + 0.45).abs() < 1e-12);
        } else {
            saw_hand_move = true;
            assert!(ph.contact("left_foot").is_some() && ph.contact("right_foot").is_some());
        }
    }
    assert!(saw_hand_move, "the hand never regrasps");
    assert_eq!(s.phases[0].contacts.len(), 3);
}

#[test]
fn json_round_trip_and_hand_written_file() {
    let s = HandrailParams::default().build().unwrap();
    let back = ContactSequence::from_json(&s.to_json().unwrap()).unwrap();
    assert_eq!(s, back);
    let text = r#"{ "phases": [ { "duration": 0.8, "duration_bounds": [0.5, 1.0], "contacts": [
        { "effector": "left_foot", "mu": 0.5, "surface": { "type": "rectangle",
          "vertices": [[0.1, 0.05], [-0.1, 0.05], [-0.1, -0.05], [0.1, -0.05]] },
          "placement": { "rotation": [[1,0,0],[0,1,0],[0,0,1]], "translation": [0, 0.1, 0] } },
        { "effector": "right_gripper", "mu": 1.0, "surface": { "type": "point" },
          "placement": { "rotation": [[0,0,1],[0,1,0],[-1,0,0]], "translation": [0.3, -0.4, 1.0] } } ] } ] }"#;
    let s = ContactSequence::from_json(text).unwrap();
    let cones = s.phases[0].friction_cones();
    assert_eq!(cones.len(), 5);
    // The gripper's cone axis is the placement's z axis: column 2 of the rotation = (1, 0, 0).
    assert!((cones[4].normal() - nalgebra::Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-15);
}

fn base_phase() -> ContactPhase {
    ContactPhase::new(
        vec![Contact::foot(
            "left_foot",
            FootSize::TALOS,
            [0.0, 0.1, 0.0],
            0.0,
            0.7,
        )],
        1.0,
    )
}

#[test]
fn invalid_inputs_are_typed_errors() {
    let check = |p: ContactPhase| ContactSequence::new(vec![p]).unwrap_err();
    let mut p = base_phase();
    p.contacts[0].mu = 0.0;
    assert!(matches!(check(p), ContactError::InvalidFriction { mu, .. } if mu == 0.0));
    let mut p = base_phase();
    p.contacts[0].mu = -0.2;
    assert!(matches!(check(p), ContactError::InvalidFriction { .. }));
    let mut p = base_phase();
    p.contacts[0].placement.translation[1] = f64::NAN;
    assert!(
        matches!(check(p), ContactError::NonFinitePlacement { ref field, .. } if field == "translation[1]")
    );
    let mut p = base_phase();
    p.contacts[0].placement.rotation[0][0] = 1.01;
    assert!(matches!(
        check(p),
        ContactError::NonOrthonormalRotation { .. }
    ));
    let mut p = base_phase();
    p.contacts[0].placement.rotation[2][2] = -1.0; // orthonormal but a reflection
    assert!(matches!(check(p), ContactError::NonOrthonormalRotation { det, .. } if det < 0.0));
    let mut p = base_phase();
    p.contacts[0].surface = ContactSurface::Rectangle {
        vertices: [[0.1, 0.0], [0.1, 0.0], [0.0, 0.1], [0.0, 0.0]],
    };
    assert!(matches!(
        check(p),
        ContactError::CoincidentPoints {
            first: 0,
            second: 1,
            ..
        }
    ));
    let mut p = base_phase();
    p.contacts[0].surface = ContactSurface::Rectangle {
        vertices: [[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [0.3, 0.0]],
    };
    assert!(matches!(check(p), ContactError::DegeneratePatch { .. }));
    let mut p = base_phase();
    p.contacts.push(p.contacts[0].clone());
    assert!(matches!(check(p), ContactError::DuplicateEffector { .. }));
    let mut p = base_phase();
    let mut other = p.contacts[0].clone();
    other.effector = "right_foot".into();
    p.contacts.push(other);
    assert!(matches!(check(p), ContactError::CoincidentPoints { .. }));
    let p = ContactPhase::new(vec![], 1.0);
    assert!(matches!(check(p), ContactError::EmptyPhase { phase: 0 }));
    let mut p = base_phase();
    p.duration = 0.0;
    assert!(matches!(check(p), ContactError::InvalidDuration { .. }));
    let mut p = base_phase();
    p.duration_bounds = Some([1.5, 2.0]);
    assert!(matches!(check(p), ContactError::InvalidDuration { .. }));
    assert!(matches!(
        ContactSequence::new(vec![]).unwrap_err(),
        ContactError::EmptySequence
    ));
    assert!(matches!(
        ContactSequence::from_json("{\"phases\": [").unwrap_err(),
        ContactError::Json(_)
    ));
    assert!(matches!(
        Contact::point("h", [0.0; 3], [0.0; 3], 1.0).unwrap_err(),
        ContactError::InvalidNormal { .. }
    ));
    let bad = WalkParams {
        mu: -1.0,
        ..WalkParams::default()
    };
    assert!(matches!(
        bad.build().unwrap_err(),
        ContactError::InvalidParameter { field: "mu", .. }
    ));
    let bad = StairsParams {
        steps: 0,
        ..StairsParams::default()
    };
    assert!(matches!(
        bad.build().unwrap_err(),
        ContactError::InvalidParameter { field: "steps", .. }
    ));
}

#[test]
fn friction_cone_data_and_inscribed_pyramid() {
    let c = Contact::point("right_hand", [0.2, -0.3, 1.0], [0.3, -0.2, 1.0], 0.6).unwrap();
    let cone = c.friction_cones()[0];
    let r = cone.rotation;
    // Placement from a normal: proper rotation (1e-12: a Gram-Schmidt of unit vectors).
    assert!(
        (r.transpose() * r - nalgebra::Matrix3::identity())
            .abs()
            .max()
            < 1e-12
    );
    assert!((r.determinant() - 1.0).abs() < 1e-12);
    let (sur, world) = (cone.lorentz_surface(), cone.lorentz_world());
    // The world rows equal the surface rows times R^T (1e-14).
    let rs = nalgebra::Matrix3::from_fn(|i, j| sur.rows[i][j]) * r.transpose();
    for i in 0..3 {
        for j in 0..3 {
            assert!((rs[(i, j)] - world.rows[i][j]).abs() < 1e-14);
        }
    }
    // Rays lie on the cone surface: ||f_t|| = mu f_n to 1e-12, so they pass with tol 1e-12 and fail when
    // pushed outward by 1e-6.
    for f in cone.pyramid_rays(6) {
        let fa: [f64; 3] = f.into();
        assert!(world.contains(&fa, 1e-12));
        let t = f - cone.normal() * f.dot(&cone.normal());
        let out: [f64; 3] = (f + t * 1e-6).into();
        assert!(!world.contains(&out, 0.0));
    }
    // Facets: every ray satisfies every facet inequality, the normal is strictly inside.
    for a in cone.pyramid_facets(6) {
        for f in cone.pyramid_rays(6) {
            assert!(a.dot(&f) >= -1e-12);
        }
        assert!(a.dot(&cone.normal()) > 0.0);
    }
}
