//! Centroidal wrench cone: MVEE, outer/inner Lorentz approximations, membership, validation (§4.4.4).
use nalgebra::{DMatrix, DVector};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use stride::robotics::contact::*;
use stride::robotics::cwc::validation::*;
use stride::robotics::cwc::*;
use stride::robotics::plot::{SectionCurve, SectionSettings, lipm_section, write_section_svg};

fn setup(name: &str) -> (ContactPhase, WrenchRays, LorentzApproximation) {
    let cfg = builtin(name).unwrap();
    let phase = cfg.sequence.phases[cfg.phase].clone();
    let rays = WrenchRays::from_phase(&phase, 4).unwrap();
    let ap = LorentzApproximation::compute(&rays, &ApproxSettings::default()).unwrap();
    (phase, rays, ap)
}

fn random_points(d: usize, n: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = StdRng::seed_from_u64(seed);
    // An anisotropic, off-centre cloud so neither the centre nor the axes are trivial.
    DMatrix::from_fn(d, n, |i, _| {
        (1.0 + i as f64) * rng.random_range(-1.0..1.0) + 0.3 * i as f64
    })
}

#[test]
fn mvee_matches_the_log_det_conic_program() {
    // Independent formulation: Cholesky-parametrised log-det program with exponential cones in Clarabel.
    // The MVEE algorithm stops at a duality gap that bounds its log-volume excess over the optimum by
    // n log(1 + tol) (n = d + 1 lifted, d centred; tol = 1e-6), Clarabel at 1e-11 gaps: the volume ratio
    // minus one lies in [-1e-9, e^(n log(1 + tol)) - 1 + 1e-9] (the MVEE is never smaller than the
    // optimum, up to Clarabel's accuracy).
    let mut solver = MveeSolver::new(MveeSettings::default());
    for (d, n, seed) in [(5, 32, 1), (5, 48, 2), (3, 20, 3), (2, 12, 4)] {
        let z = random_points(d, n, seed);
        for centered in [false, true] {
            let a = if centered {
                solver.centered(&z).unwrap()
            } else {
                solver.general(&z).unwrap()
            };
            let b = mvee_conic(&z, centered).unwrap();
            let rel = (a.log_volume_ratio() - b.log_volume_ratio()).exp() - 1.0;
            eprintln!("MVEE d={d} N={n} centred={centered}: volume ratio - 1 = {rel:.2e}");
            let lifted = if centered { d } else { d + 1 } as f64;
            let bound = (lifted * MveeSettings::default().tol.ln_1p()).exp_m1() + 1e-9;
            assert!(
                (-1e-9..=bound).contains(&rel),
                "d={d} n={n} centred={centered}: volume ratio - 1 = {rel:e}, bound {bound:e}"
            );
            // Every point inside (level <= 1 + 1e-6, the algorithm's tolerance).
            for j in 0..n {
                let p: DVector<f64> = z.column(j).into_owned();
                assert!(a.level(&p) <= 1.0 + 1e-6 * (d as f64 + 1.0));
            }
            // Centres agree to 1e-3 of the smallest radius (centres converge as the square root of the gap).
            let rmin = 1.0 / a.shape.symmetric_eigen().eigenvalues.max().sqrt();
            assert!(
                (&a.center - &b.center).norm() < 1e-3 * rmin,
                "centres differ"
            );
        }
    }
}

#[test]
fn mvee_closed_form_2d_diamond() {
    // The MVEE of the diamond (+-a, 0), (0, +-b) is the ellipse with semi-axes a, b (affine image of the
    // square's circumscribed circle). Interior points must not change it. Tolerance 1e-5 relative.
    let (a, b) = (2.0, 0.5);
    let mut cols = [
        [a, 0.0],
        [-a, 0.0],
        [0.0, b],
        [0.0, -b],
        [0.3, 0.1],
        [-0.5, -0.1],
    ];
    cols.iter_mut().for_each(|p| {
        p[0] += 1.0;
        p[1] -= 2.0;
    });
    let z = DMatrix::from_fn(2, cols.len(), |i, j| cols[j][i]);
    let e = MveeSolver::default().general(&z).unwrap();
    assert!((e.center[0] - 1.0).abs() < 1e-5 && (e.center[1] + 2.0).abs() < 1e-5);
    assert!((e.shape[(0, 0)] * a * a - 1.0).abs() < 1e-5);
    assert!((e.shape[(1, 1)] * b * b - 1.0).abs() < 1e-5);
    assert!(e.shape[(0, 1)].abs() < 1e-5);
}

#[test]
fn validation_guarantees_on_three_configurations() {
    // Thesis §4.4.4: wrenches uniform in a box around the standing wrench of a 90 kg robot.
    // Guarantees asserted exactly (counts): alpha = 1/5 samples are in the exact CWC (John's theorem on a
    // centred section, rays on the Lorentz surfaces); linearized samples are in the outer cone (every ray is);
    // linearized samples are in the exact CWC (inscribed pyramids). Shares are printed.
    let mut rows = Vec::new();
    for name in BUILTIN_NAMES {
        let (phase, rays, ap) = setup(name);
        assert!(
            ap.center_offset <= 1e-5,
            "{name}: section not centred ({:e})",
            ap.center_offset
        );
        // Every ray is inside the outer cone: the section is scaled to the largest level, so only rounding
        // remains (1e-12 on unit rays).
        for r in &rays.rays {
            assert!(
                ap.outer.margin(r) >= -1e-12,
                "{name}: ray outside the outer cone"
            );
        }
        let bx = SampleBox::standing(&phase, 90.0, 0.9);
        let (rep, _) = containment(&rays, &ap, &bx, 300, 7, &[0.2, 0.3, 0.5]).unwrap();
        assert_eq!(
            rep.inner[0].outside_exact, 0,
            "{name}: an alpha = 1/5 sample is outside the exact CWC"
        );
        assert_eq!(
            rep.linear_outside_outer, 0,
            "{name}: a linearized sample is outside the outer cone"
        );
        assert_eq!(
            rep.linear_outside_exact, 0,
            "{name}: a linearized sample is outside the exact CWC"
        );
        // The box is informative: it contains wrenches inside and outside the CWC.
        assert!(
            rep.exact > 0 && rep.exact < rep.samples,
            "{name}: box too small or too large"
        );
        assert!(
            rep.inner[0].inside > 0,
            "{name}: the alpha = 1/5 cone was never hit"
        );
        rows.push((name, rep));
    }
    let mut out = Vec::new();
    let refs: Vec<(&str, &ContainmentReport)> = rows.iter().map(|(n, r)| (*n, r)).collect();
    write_table(&refs, &mut out).unwrap();
    eprintln!("{}", String::from_utf8(out).unwrap());
}

#[test]
fn cwc_grows_when_a_contact_is_added() {
    // The handrail phase minus its hand: every sample in the two-contact exact CWC is in the three-contact one
    // (exactly: the Minkowski sum with a cone containing 0), and the hand adds wrenches (strictly more).
    let (phase3, rays3, _) = setup("handrail");
    let mut phase2 = phase3.clone();
    phase2.contacts.retain(|c| c.effector != "right_hand");
    assert_eq!(phase2.contacts.len(), 2);
    let rays2 = WrenchRays::from_phase(&phase2, 4).unwrap();
    let mut e2 = ExactCwc::new(&rays2).unwrap();
    let mut e3 = ExactCwc::new(&rays3).unwrap();
    let bx = SampleBox::standing(&phase2, 90.0, 0.9);
    let mut rng = StdRng::seed_from_u64(11);
    let (mut n2, mut n3) = (0, 0);
    for _ in 0..300 {
        let y = bx.sample(&mut rng);
        let (a, b) = (e2.contains(&y).unwrap(), e3.contains(&y).unwrap());
        assert!(
            !a || b,
            "a two-contact wrench is outside the three-contact CWC"
        );
        n2 += usize::from(a);
        n3 += usize::from(b);
    }
    eprintln!("two contacts: {n2}/300, three contacts: {n3}/300");
    assert!(n3 > n2);
}

#[test]
fn cone_rows_scaling_and_static_membership() {
    let (phase, rays, ap) = setup("stairs-two-feet");
    let inner = ap.inner(0.3).unwrap();
    let rows = inner.rows();
    // In the cone's own frame (torques about its origin: row . to_world(e_j) is the local row),
    // row 0 = alpha d and rows 1..6 annihilate d (1e-12: products of numbers of the size of the
    // contact positions, about 1).
    let local: Vec<[f64; 6]> = rows
        .iter()
        .map(|r| {
            std::array::from_fn(|j| {
                let mut e = [0.0; 6];
                e[j] = 1.0;
                let w = inner.to_world(&e);
                r.iter().zip(&w).map(|(a, b)| a * b).sum()
            })
        })
        .collect();
    let d = inner.d;
    assert!((0..6).all(|j| (local[0][j] - 0.3 * d[j]).abs() < 1e-12));
    for r in &local[1..] {
        assert!(r.iter().zip(&d).map(|(a, b)| a * b).sum::<f64>().abs() < 1e-12);
    }
    assert!((d.iter().map(|v| v * v).sum::<f64>() - 1.0).abs() < 1e-12);
    // margin() is the SOC evaluation of rows(), and rows_scaled() gives the same cone on y~ with y = S y~.
    let bx = SampleBox::standing(&phase, 90.0, 0.9);
    let mut rng = StdRng::seed_from_u64(3);
    let (sf, st) = (90.0 * GRAVITY, 90.0 * GRAVITY * 0.8);
    let scaled = inner.rows_scaled(sf, st);
    for _ in 0..50 {
        let y = bx.sample(&mut rng);
        let v: Vec<f64> = rows
            .iter()
            .map(|r| r.iter().zip(&y).map(|(a, b)| a * b).sum())
            .collect();
        let m = v[0] - v[1..].iter().map(|x| x * x).sum::<f64>().sqrt();
        assert!((m - inner.margin(&y)).abs() < 1e-9 * 900.0);
        let yt: [f64; 6] = std::array::from_fn(|j| y[j] / if j < 3 { sf } else { st });
        let vs: Vec<f64> = scaled
            .iter()
            .map(|r| r.iter().zip(&yt).map(|(a, b)| a * b).sum())
            .collect();
        for (a, b) in v.iter().zip(&vs) {
            assert!((a - b).abs() < 1e-9 * 900.0);
        }
    }
    // The standing wrench is inside every set; the same robot with its CoM 2 m ahead is in none but the outer.
    let mut exact = ExactCwc::new(&rays).unwrap();
    let mut linear = LinearCwc::new(&rays).unwrap();
    let y0 = bx.center();
    assert!(
        exact.contains(&y0).unwrap() && linear.contains(&y0).unwrap() && inner.contains(&y0, 0.0)
    );
    let far = SampleBox {
        com: [bx.com[0] + 2.0, bx.com[1], bx.com[2]],
        ..bx
    }
    .center();
    assert!(
        !exact.contains(&far).unwrap()
            && !linear.contains(&far).unwrap()
            && !inner.contains(&far, 0.0)
    );
}

#[test]
fn degenerate_inputs_are_typed_errors() {
    let empty = ContactPhase::new(vec![], 1.0);
    assert!(matches!(
        WrenchRays::from_phase(&empty, 4),
        Err(CwcError::NoContacts)
    ));
    let foot =
        |x: f64, mu: f64| Contact::foot("left_foot", FootSize::TALOS, [x, 0.0, 0.0], 0.0, mu);
    let p = ContactPhase::new(vec![foot(0.0, 0.0)], 1.0);
    assert!(matches!(
        WrenchRays::from_phase(&p, 4),
        Err(CwcError::Contact(ContactError::InvalidFriction { .. }))
    ));
    let mut p = ContactPhase::new(vec![foot(0.0, 0.5)], 1.0);
    p.contacts[0].placement.translation[0] = f64::NAN;
    assert!(matches!(
        WrenchRays::from_phase(&p, 4),
        Err(CwcError::Contact(ContactError::NonFinitePlacement { .. }))
    ));
    let mut other = foot(0.0, 0.5);
    other.effector = "right_foot".into();
    let p = ContactPhase::new(vec![foot(0.0, 0.5), other], 1.0);
    assert!(matches!(
        WrenchRays::from_phase(&p, 4),
        Err(CwcError::Contact(ContactError::CoincidentPoints { .. }))
    ));
    let p = ContactPhase::new(vec![foot(0.0, 0.5)], 1.0);
    assert!(matches!(
        WrenchRays::from_phase(&p, 2),
        Err(CwcError::InvalidParameter {
            field: "rays_per_cone",
            ..
        })
    ));
    // One point contact: rays span 3 dimensions only, no Lorentz cone of R^6 fits.
    let p = ContactPhase::new(
        vec![Contact::point("right_hand", [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], 1.0).unwrap()],
        1.0,
    );
    let rays = WrenchRays::from_phase(&p, 4).unwrap();
    assert!(matches!(
        LorentzApproximation::compute(&rays, &ApproxSettings::default()),
        Err(CwcError::NotFullDimensional { .. })
    ));
    let (_, _, ap) = setup("stairs-two-feet");
    assert!(matches!(
        ap.inner(0.0),
        Err(CwcError::InvalidParameter { field: "alpha", .. })
    ));
    assert!(matches!(
        ap.inner(1.5),
        Err(CwcError::InvalidParameter { .. })
    ));
    assert!(matches!(
        builtin("nope"),
        Err(CwcError::InvalidParameter { .. })
    ));
    let mut e = ExactCwc::new(
        &WrenchRays::from_phase(&ContactPhase::new(vec![foot(0.0, 0.5)], 1.0), 4).unwrap(),
    )
    .unwrap();
    assert!(matches!(
        e.contains(&[f64::NAN; 6]),
        Err(CwcError::NonFinite { .. })
    ));
}

#[test]
fn lipm_section_nesting_and_svg() {
    // In the section, linearized ⊂ exact, linearized ⊂ outer, inner(1/5) ⊂ linearized: radii along each
    // direction ordered up to 1e-6 m/s^2 (solver tolerances).
    let (phase, rays, ap) = setup("four-contacts");
    let bx = SampleBox::standing(&phase, 90.0, 0.9);
    let s = SectionSettings {
        mass: 90.0,
        com: bx.com,
        directions: 24,
        r_max: 40.0,
        alphas: vec![0.2, 0.3],
    };
    let curves = lipm_section(&rays, &ap, &s).unwrap();
    assert_eq!(curves.len(), 5);
    let radius = |c: &SectionCurve| {
        c.points
            .iter()
            .map(|p| p[0].hypot(p[1]))
            .collect::<Vec<_>>()
    };
    let (ex, li, ou, i2) = (
        radius(&curves[0]),
        radius(&curves[1]),
        radius(&curves[2]),
        radius(&curves[3]),
    );
    assert_eq!(ex.len(), 24);
    for k in 0..24 {
        assert!(
            li[k] <= ex[k] + 1e-6 && li[k] <= ou[k] + 1e-6 && i2[k] <= li[k] + 1e-6,
            "direction {k}"
        );
        assert!(i2[k] > 0.0);
    }
    let mut buf = Vec::new();
    write_section_svg(&curves, "test", "sub", &mut buf).unwrap();
    let svg = String::from_utf8(buf).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    assert_eq!(svg.matches("<polygon").count(), 5);
}

#[test]
fn initial_direction_qp_is_optimal() {
    // Step (i). With a small margin the mean ray is feasible and returned as is; with a margin the mean ray
    // violates, Clarabel's QP solution must be feasible (to 1e-7, the solver tolerance) and no feasible point
    // nearby may have a lower objective N/2 ||d - mean||^2 (the QP objective up to a constant).
    let (_, rays, _) = setup("handrail");
    let nr = rays.len() as f64;
    let mean: [f64; 6] = std::array::from_fn(|i| rays.rays.iter().map(|r| r[i]).sum::<f64>() / nr);
    let (d, used) = initial_direction(&rays, 1e-3).unwrap();
    assert!(!used);
    let mn = mean.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!((0..6).all(|i| (d[i] - mean[i] / mn).abs() < 1e-12));
    let min_dot = rays
        .rays
        .iter()
        .map(|r| (0..6).map(|i| r[i] * mean[i]).sum::<f64>())
        .fold(f64::INFINITY, f64::min);
    let margin = 1.5 * min_dot + 0.05;
    let (d, used) = initial_direction(&rays, margin).unwrap();
    assert!(used, "the mean ray should violate margin {margin}");
    // Undo the normalisation: the QP optimum x = s d with s fixed by the active constraints; search s.
    let dot = |a: &[f64; 6], b: &[f64; 6]| (0..6).map(|i| a[i] * b[i]).sum::<f64>();
    let min_d = rays
        .rays
        .iter()
        .map(|r| dot(r, &d))
        .fold(f64::INFINITY, f64::min);
    assert!(min_d > 0.0);
    let s = margin / min_d; // smallest scaling of d that is feasible
    let x: [f64; 6] = std::array::from_fn(|i| s * d[i]);
    let obj = |x: &[f64; 6]| (0..6).map(|i| (x[i] - mean[i]).powi(2)).sum::<f64>();
    let feasible = |x: &[f64; 6]| rays.rays.iter().all(|r| dot(r, x) >= margin - 1e-12);
    let mut rng = StdRng::seed_from_u64(5);
    let mut tried = 0;
    for _ in 0..2000 {
        let y: [f64; 6] = std::array::from_fn(|i| x[i] + 0.02 * rng.random_range(-1.0..1.0));
        if feasible(&y) {
            tried += 1;
            assert!(
                obj(&y) >= obj(&x) - 1e-6,
                "a feasible point beats the QP solution"
            );
        }
    }
    assert!(
        tried > 100,
        "only {tried} feasible neighbours: the check is vacuous"
    );
}

#[test]
fn inner_cone_boundary_lies_in_the_linearized_and_exact_cwc() {
    // A sharper check of John's theorem than uniform sampling (which rarely hits the small alpha = 1/5 cone):
    // wrenches exactly on the alpha = 1/5 cone's boundary, y = d + U w with ||C^T w|| = alpha, must be in the
    // linearized CWC (hence in the exact one). Membership to the solvers' 1e-9 depth tolerance. For alpha =
    // 1/sqrt(5) and 0.5 the count of boundary points outside is reported (not guaranteed: hulls are not
    // symmetric).
    for name in BUILTIN_NAMES {
        let (_, rays, ap) = setup(name);
        let mut linear = LinearCwc::new(&rays).unwrap();
        let mut exact = ExactCwc::new(&rays).unwrap();
        let chol = ap.shape.clone().cholesky().unwrap();
        let mut rng = StdRng::seed_from_u64(21);
        let mut outside = [0usize; 3];
        let alphas = [0.2, 1.0 / 5f64.sqrt(), 0.5];
        for _ in 0..100 {
            let w = DVector::from_fn(5, |_, _| rng.random_range(-1.0..1.0));
            let ctw = chol.l().transpose() * &w;
            for (k, &alpha) in alphas.iter().enumerate() {
                let ws = &w * (alpha / ctw.norm());
                // A point of the section in the cone's frame, then as a world wrench.
                let y: [f64; 6] = ap.outer.to_world(&std::array::from_fn(|j| {
                    ap.outer.d[j] + (0..5).map(|r| ap.basis[r][j] * ws[r]).sum::<f64>()
                }));
                // On the boundary of the alpha cone (1e-9: rounding).
                assert!(ap.inner(alpha).unwrap().margin(&y).abs() < 1e-9);
                let inside = linear.contains(&y).unwrap();
                if k == 0 {
                    assert!(
                        inside,
                        "{name}: alpha = 1/5 boundary point outside the linearized CWC"
                    );
                    assert!(
                        exact.contains(&y).unwrap(),
                        "{name}: alpha = 1/5 boundary point outside the exact CWC"
                    );
                }
                outside[k] += usize::from(!inside);
            }
        }
        eprintln!(
            "{name}: boundary points outside the linearized CWC for alpha = 1/5, 1/sqrt5, 0.5: {outside:?} / 100"
        );
    }
}
