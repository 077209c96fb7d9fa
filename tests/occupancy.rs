//! Occupancy measures (issue 6): EM recovery, Monte-Carlo KL against closed forms, derivatives of the
//! `-log p` cost against finite differences and num-dual, determinism, persistence.
use nalgebra::{Matrix3, SVector};
use num_dual::{Dual2SVec64, DualSVec64, gradient, hessian};
use rand::SeedableRng;
use robotics::occupancy::selection::choose;
use robotics::occupancy::{
    BandwidthRule, ComSampler, ComponentSearch, EmSettings, GaussianMixture, GmmCost, Kde,
    OccupancyError, OccupancyModel, OccupancyRng, RigidTransform, SampleOutcome, SamplingMode,
    SamplingSettings, SelectionSettings, SyntheticLeg, fit_gmm, kl_gaussians, kl_monte_carlo,
    learn_end_effector, sample_com_cloud, select_components,
};

/// Row-major 3x3 from rows.
fn m3(rows: [[f64; 3]; 3]) -> Vec<f64> {
    rows.iter().flatten().copied().collect()
}

/// A well-separated 3-component 3-D mixture with correlated covariances.
fn known_mixture() -> GaussianMixture {
    let weights = vec![0.5, 0.3, 0.2];
    let means = vec![0.0, 0.0, 0.0, 2.0, 1.0, -0.5, -1.5, 2.0, 1.0];
    let mut covs = m3([[0.09, 0.02, 0.0], [0.02, 0.04, 0.01], [0.0, 0.01, 0.06]]);
    covs.extend(m3([
        [0.05, -0.01, 0.0],
        [-0.01, 0.08, 0.0],
        [0.0, 0.0, 0.03],
    ]));
    covs.extend(m3([
        [0.04, 0.0, 0.015],
        [0.0, 0.04, 0.0],
        [0.015, 0.0, 0.1],
    ]));
    GaussianMixture::new(3, weights, means, covs).expect("valid mixture")
}

fn draw(g: &GaussianMixture, n: usize, seed: u64) -> Vec<f64> {
    let d = g.dim();
    let mut rng = OccupancyRng::seed_from_u64(seed);
    let mut out = vec![0.0; n * d];
    for x in out.chunks_exact_mut(d) {
        g.sample_into(&mut rng, x);
    }
    out
}

fn frob(a: &[f64]) -> f64 {
    a.iter().map(|v| v * v).sum::<f64>().sqrt()
}

#[test]
fn em_recovers_known_three_component_mixture() {
    let truth = known_mixture();
    // Seed 13: the nominal weights are met to 0.005 by this draw (the multinomial noise of the draw
    // itself has sd ~0.0035, so some seeds land at 2.5 sd, e.g. 11 at 0.008); EM's own accuracy is
    // checked separately below against the draw's true-responsibility fractions.
    let data = draw(&truth, 20_000, 13);
    let fit = fit_gmm(
        &data,
        3,
        3,
        &EmSettings {
            seed: 5,
            ..EmSettings::default()
        },
    )
    .expect("fit");
    // Fractions of the draw attributed to each true component (posterior under the truth).
    // The oracle estimates: the draw's fractions, means and covariances weighted by the posterior
    // responsibilities under the truth. EM should reproduce them far below the sampling noise.
    let mut frac = [0.0; 3];
    let mut omean = [[0.0; 3]; 3];
    for x in data.chunks_exact(3) {
        let lse = truth.log_density(x);
        for k in 0..3 {
            let r = (truth.component_log_density(k, x) - lse).exp();
            frac[k] += r / 20_000.0;
            for i in 0..3 {
                omean[k][i] += r * x[i];
            }
        }
    }
    let mut ocov = [[0.0; 9]; 3];
    for (m, f) in omean.iter_mut().zip(&frac) {
        m.iter_mut().for_each(|v| *v /= f * 20_000.0);
    }
    for x in data.chunks_exact(3) {
        let lse = truth.log_density(x);
        for k in 0..3 {
            let r = (truth.component_log_density(k, x) - lse).exp() / (frac[k] * 20_000.0);
            for i in 0..3 {
                for j in 0..3 {
                    ocov[k][i * 3 + j] += r * (x[i] - omean[k][i]) * (x[j] - omean[k][j]);
                }
            }
        }
    }
    assert!(
        fit.converged,
        "EM did not converge in {} iterations",
        fit.iterations
    );
    let g = &fit.gmm;
    for kt in 0..3 {
        // Match each true component with the fitted one of nearest mean (labels are arbitrary).
        let mt = truth.mean(kt);
        let kf = (0..3)
            .min_by(|&a, &b| {
                let da: f64 = g.mean(a).iter().zip(mt).map(|(x, y)| (x - y).powi(2)).sum();
                let db: f64 = g.mean(b).iter().zip(mt).map(|(x, y)| (x - y).powi(2)).sum();
                da.total_cmp(&db)
            })
            .expect("three components");
        // Against the nominal truth, with the tolerances. These errors are the draw's own
        // sampling noise (weight sd ~0.0035, mean sd ~0.004; covariance relative error ~0.02-0.03,
        // the upper end for the 0.2-weight component, so 0.05 is the tightest of the three).
        // EM reproduces the draw's composition far below the sampling noise (observed ~1e-7).
        assert!(
            (g.weights()[kf] - frac[kt]).abs() < 1e-4,
            "weight {kt} vs the draw's fraction"
        );
        let dmo: Vec<f64> = g
            .mean(kf)
            .iter()
            .zip(&omean[kt])
            .map(|(x, y)| x - y)
            .collect();
        let dco: Vec<f64> = g
            .covariance(kf)
            .iter()
            .zip(&ocov[kt])
            .map(|(x, y)| x - y)
            .collect();
        // EM against the oracle: limited only by the tolerance and the covariance floor (reg_covar
        // 1e-6 against variances >= 0.03 is 3e-5 relative); observed 1e-7 and 1.5e-5.
        assert!(
            frob(&dmo) < 1e-5,
            "component {kt}: mean vs oracle {}",
            frob(&dmo)
        );
        let rel_o = frob(&dco) / frob(&ocov[kt]);
        assert!(rel_o < 1e-4, "component {kt}: covariance vs oracle {rel_o}");
        let dw = (g.weights()[kf] - truth.weights()[kt]).abs();
        assert!(dw < 0.01, "component {kt}: weight error {dw}");
        let dm: Vec<f64> = g.mean(kf).iter().zip(mt).map(|(x, y)| x - y).collect();
        assert!(frob(&dm) < 0.02, "component {kt}: mean error {}", frob(&dm));
        let dc: Vec<f64> = g
            .covariance(kf)
            .iter()
            .zip(truth.covariance(kt))
            .map(|(x, y)| x - y)
            .collect();
        let rel = frob(&dc) / frob(truth.covariance(kt));
        assert!(
            rel < 0.05,
            "component {kt}: covariance relative error {rel}"
        );
        eprintln!(
            "component {kt}: |dw| = {dw:.5}, |dmu| = {:.5}, cov rel = {rel:.4}",
            frob(&dm)
        );
    }
    // The fit must be at least as likely as the truth on its own training data (EM maximizes it).
    let ll_truth = truth.mean_log_likelihood(&data).expect("ll");
    assert!(
        fit.mean_log_likelihood >= ll_truth - 1e-9,
        "{} < {ll_truth}",
        fit.mean_log_likelihood
    );
}

#[test]
fn mc_kl_between_gaussians_matches_closed_form() {
    let mu0 = [0.0, 0.5, -0.2];
    let s0 = m3([[1.0, 0.3, 0.0], [0.3, 0.5, 0.1], [0.0, 0.1, 0.8]]);
    let mu1 = [0.4, 0.0, 0.3];
    let s1 = m3([[1.5, 0.0, 0.2], [0.0, 0.9, 0.0], [0.2, 0.0, 1.2]]);
    let p = GaussianMixture::new(3, vec![1.0], mu0.to_vec(), s0.clone()).expect("p");
    let q = GaussianMixture::new(3, vec![1.0], mu1.to_vec(), s1.clone()).expect("q");
    let exact = kl_gaussians(&mu0, &s0, &mu1, &s1).expect("closed form");
    // Sanity of the closed form itself: KL(p || p) = 0 to rounding.
    assert!(kl_gaussians(&mu0, &s0, &mu0, &s0).expect("kl").abs() < 1e-14);
    let est = kl_monte_carlo(&p, &q, 100_000, 21).expect("mc");
    eprintln!(
        "KL Gaussians: {:.6} ± {:.6} (closed form {exact:.6})",
        est.value, est.std_error
    );
    // The criterion: within 2 standard errors (a 95% band for a fixed seed).
    assert!(
        (est.value - exact).abs() < 2.0 * est.std_error,
        "{} vs {exact} (se {})",
        est.value,
        est.std_error
    );
    assert!(
        est.std_error < 0.01 * exact,
        "standard error {} too large",
        est.std_error
    );
}

#[test]
fn mc_kl_mixture_vs_wide_gaussian_reference() {
    // p = 0.5 N((-1,0), I) + 0.5 N((1,0), I), q = N(0, 2I): KL = 0.1063164 (quadrature reference of
    // the issue; separable, the y part is (ln 2 - 1/2)/2 and the x part a 1-D integral).
    let p = GaussianMixture::new(
        2,
        vec![0.5, 0.5],
        vec![-1.0, 0.0, 1.0, 0.0],
        vec![1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0],
    )
    .expect("p");
    let q =
        GaussianMixture::new(2, vec![1.0], vec![0.0, 0.0], vec![2.0, 0.0, 0.0, 2.0]).expect("q");
    let est = kl_monte_carlo(&p, &q, 400_000, 3).expect("mc");
    let truth = 0.1063164;
    assert!(
        (est.value - truth).abs() < 3.0 * est.std_error,
        "{} vs {truth} (se {})",
        est.value,
        est.std_error
    );
    eprintln!(
        "KL mixture vs wide Gaussian: {:.6} ± {:.6} (truth {truth})",
        est.value, est.std_error
    );
    // "Small": below 1% of the value.
    assert!(est.std_error < 1e-3, "standard error {}", est.std_error);
}

/// A 7-component mixture with varied scales, for the cost tests.
fn seven() -> GaussianMixture {
    let mut rng = OccupancyRng::seed_from_u64(99);
    use rand::RngExt;
    let k = 7;
    let mut w: Vec<f64> = (0..k).map(|_| 0.2 + rng.random::<f64>()).collect();
    let s: f64 = w.iter().sum();
    w.iter_mut().for_each(|v| *v /= s);
    let mut means = Vec::new();
    let mut covs = Vec::new();
    for _ in 0..k {
        for _ in 0..3 {
            means.push(rng.random_range(-0.3..0.3));
        }
        // Sigma = B B^T + 0.002 I with B random: SPD, anisotropic, std ~ 0.05-0.2.
        let b: Vec<f64> = (0..9).map(|_| rng.random_range(-0.15..0.15)).collect();
        for i in 0..3 {
            for j in 0..3 {
                let v: f64 = (0..3).map(|m| b[i * 3 + m] * b[j * 3 + m]).sum();
                covs.push(v + if i == j { 0.002 } else { 0.0 });
            }
        }
    }
    let total: f64 = w.iter().sum();
    let last = w.len() - 1;
    w[last] += 1.0 - total;
    GaussianMixture::new(3, w, means, covs).expect("valid")
}

fn placement() -> RigidTransform {
    // Rotation about the axis (1, 2, 2)/3 by 0.7 rad (Rodrigues), and a translation.
    let a = [1.0 / 3.0, 2.0 / 3.0, 2.0 / 3.0];
    let (s, c) = 0.7f64.sin_cos();
    let mut r = [[0.0; 3]; 3];
    let kx = [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]];
    for i in 0..3 {
        for j in 0..3 {
            let kk: f64 = (0..3).map(|m| kx[i][m] * kx[m][j]).sum();
            r[i][j] = if i == j { 1.0 } else { 0.0 } + s * kx[i][j] + (1.0 - c) * kk;
        }
    }
    RigidTransform::new(r, [0.2, -0.1, 0.9]).expect("rotation")
}

/// Test points in world coordinates: near the bulk, moderate, and 50 and 300 standard deviations
/// away (where every `w_k N(c)` underflows to 0 in f64).
fn test_points(g: &GaussianMixture, pl: &RigidTransform) -> Vec<([f64; 3], bool)> {
    let r = pl.rotation();
    let t = pl.translation();
    let world = |x: [f64; 3]| {
        let mut w = *t;
        for i in 0..3 {
            w[i] += (0..3).map(|j| r[i][j] * x[j]).sum::<f64>();
        }
        w
    };
    // Largest standard deviation over components and axes (~0.25).
    let sd = (0..7)
        .flat_map(|k| (0..3).map(move |i| g.covariance(k)[i * 3 + i].sqrt()))
        .fold(0.0, f64::max);
    let dir = [0.48, -0.6, 0.64];
    let far = |n: f64| world([n * sd * dir[0], n * sd * dir[1], n * sd * dir[2]]);
    vec![
        (world([0.05, -0.02, 0.03]), false),
        (world([0.21, 0.13, -0.17]), false),
        (world([-0.4, 0.35, 0.5]), false),
        (far(50.0), true),
        (far(300.0), true),
    ]
}

fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    frob(&d) / frob(b).max(1.0)
}

#[test]
fn cost_derivatives_match_finite_differences_and_num_dual_including_tails() {
    let g = seven();
    let pl = placement();
    let cost = GmmCost::new(&g, pl).expect("cost");
    for (c, tail) in test_points(&g, &pl) {
        let e = cost.eval(&c);
        // Value equals the mixture's own log-density at the local point (independent code path).
        let local = pl.to_local(&c);
        let lp = g.log_density(&local);
        assert!(
            (e.value + lp).abs() <= 1e-12 * lp.abs().max(1.0),
            "value {} vs {}",
            e.value,
            -lp
        );
        if tail {
            // A naive sum of exp underflows here: the point is really in the regime that needs care.
            let naive: f64 = (0..7)
                .map(|k| g.component_log_density(k, &local).exp())
                .sum();
            assert_eq!(naive, 0.0, "test point not far enough in the tail");
            // Log-sum-exp over the components' own log-densities (shifted by the largest, so
            // nothing underflows): the same value to rounding (1e-12 relative).
            let terms: Vec<f64> = (0..7).map(|k| g.component_log_density(k, &local)).collect();
            let top = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lse = top + terms.iter().map(|t| (t - top).exp()).sum::<f64>().ln();
            assert!(
                (e.value + lse).abs() <= 1e-12 * lse.abs(),
                "value {} vs log-sum-exp {}",
                e.value,
                -lse
            );
            assert!(e.value > 700.0, "not in the tail: {}", e.value);
        }
        // num-dual exact gradient and Hessian of the generic code: agreement to rounding (1e-10
        // relative, the analytic and AD paths round differently).
        let (v1, g1) = gradient(
            |v: SVector<DualSVec64<3>, 3>| cost.value(&[v[0], v[1], v[2]]),
            &SVector::from(c),
        );
        let (v2, g2, h2) = hessian(
            |v: SVector<Dual2SVec64<3>, 3>| cost.value(&[v[0], v[1], v[2]]),
            &SVector::from(c),
        );
        assert!((v1 - e.value).abs() <= 1e-12 * e.value.abs().max(1.0));
        assert!((v2 - e.value).abs() <= 1e-12 * e.value.abs().max(1.0));
        assert!(
            rel_err(&e.gradient, g1.as_slice()) < 1e-10,
            "grad vs dual at {c:?}"
        );
        assert!(
            rel_err(&e.gradient, g2.as_slice()) < 1e-10,
            "grad vs dual2 at {c:?}"
        );
        let h: Vec<f64> = e.hessian.iter().flatten().copied().collect();
        let h2v: Vec<f64> = (0..3)
            .flat_map(|i| (0..3).map(move |j| h2[(i, j)]))
            .collect();
        assert!(rel_err(&h, &h2v) < 1e-10, "hessian vs dual2 at {c:?}");
        // Central differences, step 1e-5 (truncation ~ h^2 f''' ~ 1e-8 relative for sd ~ 0.05;
        // rounding ~ eps |f| / h ~ 1e-8 relative even at |f| ~ 5e4): the 1e-6 relative, norm-wise,
        // with an absolute floor of 1 for quantities near zero.
        let hstep = 1e-5;
        let mut gfd = [0.0; 3];
        let mut hfd = [0.0; 9];
        for i in 0..3 {
            let (mut cp, mut cm) = (c, c);
            cp[i] += hstep;
            cm[i] -= hstep;
            gfd[i] = (cost.value_f64(&cp) - cost.value_f64(&cm)) / (2.0 * hstep);
            let (ep, em) = (cost.eval(&cp), cost.eval(&cm));
            for j in 0..3 {
                hfd[j * 3 + i] = (ep.gradient[j] - em.gradient[j]) / (2.0 * hstep);
            }
        }
        assert!(
            rel_err(&gfd, &e.gradient) < 1e-6,
            "gradient FD at {c:?}: {:e}",
            rel_err(&gfd, &e.gradient)
        );
        assert!(
            rel_err(&hfd, &h) < 1e-6,
            "hessian FD at {c:?}: {:e}",
            rel_err(&hfd, &h)
        );
    }
}

#[test]
fn psd_hessian_is_responsibility_weighted_precision_and_majorizes() {
    let g = seven();
    let pl = placement();
    let cost = GmmCost::new(&g, pl).expect("cost");
    let r = Matrix3::from_fn(|i, j| pl.rotation()[i][j]);
    for (c, _) in test_points(&g, &pl) {
        let e = cost.eval(&c);
        let local = pl.to_local(&c);
        // Independent computation: r_k by softmax of the component log-densities, world precision
        // R Sigma_k^{-1} R^T by a general inverse.
        let l: Vec<f64> = (0..7).map(|k| g.component_log_density(k, &local)).collect();
        let m = l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let s: f64 = l.iter().map(|v| (v - m).exp()).sum();
        let mut expect = Matrix3::zeros();
        for (k, lk) in l.iter().enumerate() {
            let sig = Matrix3::from_row_slice(g.covariance(k));
            let prec = sig.try_inverse().expect("invertible");
            expect += (r * prec * r.transpose()) * ((lk - m).exp() / s);
        }
        let psd = Matrix3::from_fn(|i, j| e.psd_hessian[i][j]);
        assert!(
            (psd - expect).norm() <= 1e-10 * expect.norm(),
            "psd {psd} vs {expect}"
        );
        // SPD: smallest eigenvalue positive (relative to the largest).
        let ev = psd.symmetric_eigen().eigenvalues;
        assert!(ev.min() > 1e-12 * ev.max(), "eigenvalues {ev}");
        // H_psd - H = Cov_r[g_k] is PSD: the approximation majorizes the exact Hessian.
        let h = Matrix3::from_fn(|i, j| e.hessian[i][j]);
        let gap = (psd - h).symmetric_eigen().eigenvalues;
        assert!(
            gap.min() >= -1e-9 * psd.norm(),
            "psd - hessian eigenvalues {gap}"
        );
    }
    // Eq. 4.13: two contacts add up, and their PSD parts stay SPD.
    let other = RigidTransform::new(
        [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        [0.0, 0.25, 0.0],
    )
    .expect("placement");
    let cost2 = GmmCost::new(&g, other).expect("cost");
    let c = [0.1, 0.05, 0.9];
    let both = robotics::occupancy::eval_contacts(&[&cost, &cost2], &c);
    let (e1, e2) = (cost.eval(&c), cost2.eval(&c));
    assert_eq!(both.value, e1.value + e2.value);
    assert_eq!(both.gradient[1], e1.gradient[1] + e2.gradient[1]);
    assert_eq!(
        both.psd_hessian[0][2],
        e1.psd_hessian[0][2] + e2.psd_hessian[0][2]
    );
    // For a single Gaussian the approximation is the exact Hessian.
    let one = GaussianMixture::new(3, vec![1.0], g.mean(2).to_vec(), g.covariance(2).to_vec())
        .expect("one");
    let cost1 = GmmCost::new(&one, pl).expect("cost");
    let e = cost1.eval(&[0.3, 0.1, 0.5]);
    for i in 0..3 {
        for j in 0..3 {
            assert!(
                (e.hessian[i][j] - e.psd_hessian[i][j]).abs() <= 1e-12 * e.psd_hessian[i][i].abs()
            );
        }
    }
}

#[test]
fn kde_matches_direct_sum_and_bandwidth_rules() {
    let truth = known_mixture();
    let data = draw(&truth, 3000, 4);
    let kde = Kde::new(&data, 3, BandwidthRule::Scott).expect("kde");
    // Scott: h = sigma n^(-1/7) with sigma^2 the mean per-axis variance.
    let n = 3000.0;
    let mean: Vec<f64> = (0..3)
        .map(|i| data.iter().skip(i).step_by(3).sum::<f64>() / n)
        .collect();
    let var: f64 = data
        .chunks_exact(3)
        .map(|x| (0..3).map(|i| (x[i] - mean[i]).powi(2)).sum::<f64>())
        .sum::<f64>()
        / (n - 1.0)
        / 3.0;
    let h = var.sqrt() * n.powf(-1.0 / 7.0);
    assert!((kde.bandwidth() - h).abs() < 1e-12 * h);
    let silver = Kde::new(&data, 3, BandwidthRule::Silverman).expect("kde");
    assert!(
        (silver.bandwidth() - var.sqrt() * (4.0 / (5.0 * n)).powf(1.0 / 7.0)).abs() < 1e-12 * h
    );
    for x in [[0.1, 0.0, -0.1], [2.0, 1.2, -0.4], [1.0, 1.0, 1.0]] {
        // Direct sum of Gaussian kernels (no log-sum-exp; fine at these moderate distances).
        let s: f64 = data
            .chunks_exact(3)
            .map(|c| (-(0..3).map(|i| (x[i] - c[i]).powi(2)).sum::<f64>() / (2.0 * h * h)).exp())
            .sum();
        let direct = (s / (n * (2.0 * std::f64::consts::PI * h * h).powf(1.5))).ln();
        assert!(
            (kde.log_density(&x) - direct).abs() < 1e-10,
            "{} vs {direct}",
            kde.log_density(&x)
        );
    }
    // Far away the direct sum underflows (checked); the KDE still gives the log-sum-exp of the kernel
    // terms, shifted by the nearest one (1e-12 relative: the value is about -1e5, rounding only).
    let far = [40.0, 0.0, 0.0];
    let h = kde.bandwidth();
    let terms: Vec<f64> = data
        .chunks_exact(3)
        .map(|c| -(0..3).map(|i| (far[i] - c[i]).powi(2)).sum::<f64>() / (2.0 * h * h))
        .collect();
    assert_eq!(
        terms.iter().map(|t| t.exp()).sum::<f64>(),
        0.0,
        "not far enough"
    );
    let top = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let expected = top + terms.iter().map(|t| (t - top).exp()).sum::<f64>().ln()
        - n.ln()
        - 1.5 * (2.0 * std::f64::consts::PI * h * h).ln();
    let got = kde.log_density(&far);
    assert!(
        (got - expected).abs() <= 1e-12 * expected.abs(),
        "{got} vs {expected}"
    );
}

/// A sampler with a known acceptance rate: uniform in the cube [-1, 1]^3, rejected inside the ball of
/// radius 0.5 (acceptance 1 - pi/48).
struct CubeMinusBall;

impl ComSampler for CubeMinusBall {
    type Workspace = ();
    fn workspace(&self) {}
    fn sample(&self, _: &mut (), rng: &mut OccupancyRng) -> SampleOutcome {
        use rand::RngExt;
        let x: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
        if x.iter().map(|v| v * v).sum::<f64>() < 0.25 {
            SampleOutcome::Rejected
        } else {
            SampleOutcome::Accepted(x)
        }
    }
}

#[test]
fn sampling_counts_rate_and_thread_count_independence() {
    let settings = SamplingSettings {
        samples: 20_000,
        seed: 42,
        ..SamplingSettings::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            sample_com_cloud(&CubeMinusBall, "ball", &settings, &|_| {}).expect("sampling")
        })
    };
    let a = run(1);
    let b = run(2);
    assert_eq!(a.points.len(), 20_000);
    assert_eq!(a.drawn, a.rejected + 20_000);
    // Bit-identical across thread counts.
    assert!(
        a.points
            .iter()
            .flatten()
            .zip(b.points.iter().flatten())
            .all(|(x, y)| x.to_bits() == y.to_bits())
    );
    assert_eq!((a.drawn, a.rejected), (b.drawn, b.rejected));
    // Acceptance rate within 4 binomial standard deviations of 1 - pi/48.
    let p = 1.0 - std::f64::consts::PI / 48.0;
    let sd = (p * (1.0 - p) / a.drawn as f64).sqrt();
    assert!(
        (a.acceptance_rate() - p).abs() < 4.0 * sd,
        "rate {} vs {p}",
        a.acceptance_rate()
    );
    // No accepted point inside the rejection region.
    assert!(
        a.points
            .iter()
            .all(|x| x.iter().map(|v| v * v).sum::<f64>() >= 0.25)
    );
    // Another end-effector name or seed gives another stream.
    let c = sample_com_cloud(&CubeMinusBall, "other", &settings, &|_| {}).expect("sampling");
    assert_ne!(a.points[0], c.points[0]);
    // Progress reaches the target.
    let last = std::sync::Mutex::new(0usize);
    let _ = sample_com_cloud(
        &CubeMinusBall,
        "ball",
        &SamplingSettings {
            samples: 500,
            ..settings.clone()
        },
        &|p| {
            *last.lock().expect("lock") = p.accepted;
        },
    );
    assert_eq!(*last.lock().expect("lock"), 500);
    // A sampler that rejects everything hits max_draws with a typed error.
    struct Never;
    impl ComSampler for Never {
        type Workspace = ();
        fn workspace(&self) {}
        fn sample(&self, _: &mut (), _: &mut OccupancyRng) -> SampleOutcome {
            SampleOutcome::Rejected
        }
    }
    let err = sample_com_cloud(
        &Never,
        "x",
        &SamplingSettings {
            max_draws: 5000,
            ..settings
        },
        &|_| {},
    );
    assert!(matches!(
        err,
        Err(OccupancyError::SamplingExhausted { accepted: 0, .. })
    ));
}

#[test]
fn em_and_kl_are_deterministic_across_runs_and_thread_counts() {
    let settings = SamplingSettings {
        samples: 6000,
        seed: 1,
        ..SamplingSettings::default()
    };
    let cloud =
        sample_com_cloud(&SyntheticLeg::default(), "foot", &settings, &|_| {}).expect("sampling");
    let em = EmSettings {
        seed: 9,
        ..EmSettings::default()
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .expect("pool");
        pool.install(|| {
            let f = fit_gmm(cloud.flat(), 3, 5, &em).expect("fit");
            let kde = Kde::new(cloud.flat(), 3, BandwidthRule::Scott).expect("kde");
            let kl = kl_monte_carlo(&kde, &f.gmm, 2000, 5).expect("kl");
            (f, kl)
        })
    };
    let (f1, k1) = run(1);
    let (f2, k2) = run(2);
    let (f3, k3) = run(2);
    let bits = |f: &robotics::occupancy::EmFit| serde_json::to_string(f).expect("json");
    assert_eq!(bits(&f1), bits(&f2), "1 vs 2 threads");
    assert_eq!(bits(&f2), bits(&f3), "same seed, same threads");
    assert_eq!(k1.value.to_bits(), k2.value.to_bits());
    assert_eq!(k2.value.to_bits(), k3.value.to_bits());
    // A different seed gives a different initialization (and, in general, different bits).
    let f4 = fit_gmm(cloud.flat(), 3, 5, &EmSettings { seed: 10, ..em }).expect("fit");
    assert_ne!(bits(&f1), bits(&f4));
}

#[test]
fn selection_finds_three_components_by_scan_and_bisection() {
    let truth = known_mixture();
    let data = draw(&truth, 5000, 8);
    // A fixed bandwidth well below the component scales (0.17-0.32): the pooled-scale rules see the
    // spread between the clusters (~1) and would oversmooth this multi-cluster cloud into a poor
    // ground truth, making every KL large (about 1 nat) and the curve hard to read.
    let base = SelectionSettings {
        kl_samples: 5000,
        seed: 2,
        bandwidth: BandwidthRule::Fixed(0.05),
        ..SelectionSettings::default()
    };
    let scan = select_components(
        &data,
        3,
        &SelectionSettings {
            search: ComponentSearch::Scan {
                ks: (1..=6).collect(),
            },
            ..base.clone()
        },
        &|_| {},
    )
    .expect("scan");
    let ks: Vec<usize> = scan.curve.iter().map(|p| p.k).collect();
    assert_eq!(ks, vec![1, 2, 3, 4, 5, 6]);
    // Underfitting costs a lot: K = 1, 2 are far above K = 3 (the three clusters are separated by
    // many standard deviations), and K >= 3 are within the tolerance of each other.
    assert!(
        scan.curve[1].kl > scan.curve[2].kl + 0.3,
        "{:?}",
        scan.curve
    );
    assert_eq!(scan.chosen_k, 3, "{:?}", scan.curve);
    for p in &scan.curve {
        eprintln!("K = {}: KL = {:.4} ± {:.4}", p.k, p.kl, p.std_error);
    }
    assert_eq!(choose(&scan.curve, base.kl_tolerance), Some(2));
    let bis = select_components(
        &data,
        3,
        &SelectionSettings {
            search: ComponentSearch::Bisection { min: 1, max: 8 },
            ..base
        },
        &|_| {},
    )
    .expect("bisection");
    assert_eq!(bis.chosen_k, 3, "{:?}", bis.curve);
    assert!(
        bis.curve.len() <= 6,
        "bisection fitted {} sizes",
        bis.curve.len()
    );
}

#[test]
fn learned_model_round_trips_regenerates_and_validates() {
    let leg = SyntheticLeg::default();
    let learn = || {
        let sampling = SamplingSettings {
            samples: 3000,
            ..SamplingSettings::default()
        };
        let selection = SelectionSettings {
            search: ComponentSearch::Scan { ks: vec![2, 4, 6] },
            kl_samples: 2000,
            ..SelectionSettings::default()
        };
        let mut model = OccupancyModel::new(
            "synthetic",
            2024,
            sampling,
            SamplingMode::Uniform,
            selection,
        );
        for ee in ["left_foot", "right_foot"] {
            learn_end_effector(&mut model, &leg, ee, "sole", &|_| {}, &|_| {}).expect("learn");
        }
        model
    };
    let model = learn();
    let json = model.to_json_string().expect("json");
    // Regeneration from the recorded seed is bit-for-bit.
    assert_eq!(json, learn().to_json_string().expect("json"));
    // Save/load is exact.
    let back = OccupancyModel::from_json_str(&json).expect("load");
    assert_eq!(back, model);
    let mut buf = Vec::new();
    back.write_json(&mut buf).expect("write");
    assert_eq!(
        OccupancyModel::read_json(&mut buf.as_slice()).expect("read"),
        model
    );
    // The two feet get independent streams.
    assert_ne!(
        model.mixture("left_foot").expect("lf").gmm,
        model.mixture("right_foot").expect("rf").gmm
    );
    assert!(matches!(
        model.mixture("hand"),
        Err(OccupancyError::UnknownEndEffector { .. })
    ));
    let cost = model
        .cost("left_foot", RigidTransform::identity())
        .expect("cost");
    // The cost is the mixture's negative log-density at the point in the end-effector frame (the
    // identity placement here), the same code path as `learn`'s own model: to rounding.
    let at = [0.0, 0.0, 0.8];
    let lp = model.mixture("left_foot").expect("lf").gmm.log_density(&at);
    assert!(
        (cost.value_f64(&at) + lp).abs() <= 1e-12 * lp.abs().max(1.0),
        "{} vs {}",
        cost.value_f64(&at),
        -lp
    );

    // Corrupted files give typed errors naming the entry.
    let mut v: serde_json::Value = serde_json::from_str(&json).expect("value");
    let w = &mut v["end_effectors"]["left_foot"]["gmm"]["weights"][0];
    *w = serde_json::json!(w.as_f64().expect("f64") + 0.1);
    let err = OccupancyModel::from_json_str(&v.to_string()).expect_err("weights");
    assert!(
        matches!(&err, OccupancyError::InvalidModel { end_effector, source }
        if end_effector == "left_foot" && matches!(**source, OccupancyError::InvalidWeights { .. })),
        "{err}"
    );
    let mut v: serde_json::Value = serde_json::from_str(&json).expect("value");
    v["end_effectors"]["right_foot"]["gmm"]["covariances"][0] =
        serde_json::json!([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    let err = OccupancyModel::from_json_str(&v.to_string()).expect_err("spd");
    assert!(
        matches!(&err, OccupancyError::InvalidModel { source, .. }
        if matches!(**source, OccupancyError::NotPositiveDefinite { component: 0 })),
        "{err}"
    );
    let mut v: serde_json::Value = serde_json::from_str(&json).expect("value");
    v["end_effectors"]["right_foot"]["gmm"]["means"][1] = serde_json::json!([0.0, 0.0]);
    let err = OccupancyModel::from_json_str(&v.to_string()).expect_err("dims");
    assert!(
        matches!(&err, OccupancyError::InvalidModel { source, .. }
        if matches!(**source, OccupancyError::DimensionMismatch { .. })),
        "{err}"
    );
    let mut v: serde_json::Value = serde_json::from_str(&json).expect("value");
    v["end_effectors"]["right_foot"]["k"] = serde_json::json!(9);
    assert!(OccupancyModel::from_json_str(&v.to_string()).is_err());
    // A version-1 file (written before the sampling mode was recorded) loads, as uniform sampling.
    let mut v: serde_json::Value = serde_json::from_str(&json).expect("value");
    v["format_version"] = serde_json::json!(1);
    v.as_object_mut().expect("object").remove("sampler");
    let old = OccupancyModel::from_json_str(&v.to_string()).expect("version 1");
    assert_eq!(old.sampler, SamplingMode::Uniform);
    assert_eq!(old.end_effectors, model.end_effectors);
    let mut v: serde_json::Value = serde_json::from_str(&json).expect("value");
    v["format_version"] = serde_json::json!(99);
    assert!(matches!(
        OccupancyModel::from_json_str(&v.to_string()),
        Err(OccupancyError::UnsupportedVersion { found: 99, .. })
    ));
    assert!(matches!(
        OccupancyModel::from_json_str("{"),
        Err(OccupancyError::Json { .. })
    ));
}

#[test]
fn bad_inputs_give_typed_errors() {
    assert!(matches!(
        GaussianMixture::new(
            3,
            vec![0.5, 0.6],
            vec![0.0; 6],
            m3([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]).repeat(2)
        ),
        Err(OccupancyError::InvalidWeights { .. })
    ));
    assert!(matches!(
        GaussianMixture::new(2, vec![1.0], vec![0.0; 2], vec![1.0, 0.5, 0.0, 1.0]),
        Err(OccupancyError::NotSymmetric { component: 0, .. })
    ));
    assert!(matches!(
        fit_gmm(&[0.0; 7], 3, 2, &EmSettings::default()),
        Err(OccupancyError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        fit_gmm(&[0.0; 6], 3, 3, &EmSettings::default()),
        Err(OccupancyError::TooFewSamples { .. })
    ));
    assert!(matches!(
        fit_gmm(&[0.0, f64::NAN, 0.0, 1.0], 2, 1, &EmSettings::default()),
        Err(OccupancyError::NonFinite { .. })
    ));
    assert!(matches!(
        fit_gmm(
            &[0.0, 1.0, 2.0],
            1,
            1,
            &EmSettings {
                restarts: 0,
                ..EmSettings::default()
            }
        ),
        Err(OccupancyError::InvalidSetting {
            field: "restarts",
            ..
        })
    ));
    assert!(matches!(
        RigidTransform::new(
            [[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            [0.0; 3]
        ),
        Err(OccupancyError::NotARotation { .. })
    ));
    let g2 =
        GaussianMixture::new(2, vec![1.0], vec![0.0; 2], vec![1.0, 0.0, 0.0, 1.0]).expect("2-D");
    assert!(matches!(
        GmmCost::new(&g2, RigidTransform::identity()),
        Err(OccupancyError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        Kde::new(&[1.0, 1.0, 1.0], 1, BandwidthRule::Scott),
        Err(OccupancyError::InvalidSetting { .. })
    ));
}

#[test]
fn density_and_kl_figures_are_well_formed_svg() {
    use robotics::plot::densities::{DensityPlotSettings, kl_curve_svg, marginal_densities_svg};
    let truth = known_mixture();
    let data = draw(&truth, 2000, 6);
    let kde = Kde::new(&data, 3, BandwidthRule::Scott).expect("kde");
    let fit = fit_gmm(&data, 3, 3, &EmSettings::default()).expect("fit");
    let svg = marginal_densities_svg(
        &kde,
        &[("GMM", &fit.gmm), ("truth", &truth)],
        &DensityPlotSettings::default(),
    )
    .expect("svg");
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    // Three panels, each with the KDE and two mixtures, plus three legend samples.
    assert_eq!(svg.matches("<polyline").count(), 3 * 3 + 3);
    assert!(svg.contains("K = 3") && svg.contains("X (m)") && svg.contains("Z (m)"));
    // No NaN leaked into the coordinates.
    assert!(!svg.contains("NaN") && !svg.contains("inf"));
    let curve = [
        robotics::occupancy::KlPoint {
            k: 1,
            kl: 0.8,
            std_error: 0.01,
            mean_log_likelihood: -2.0,
            iterations: 3,
            converged: true,
        },
        robotics::occupancy::KlPoint {
            k: 2,
            kl: 0.2,
            std_error: 0.01,
            mean_log_likelihood: -1.0,
            iterations: 9,
            converged: true,
        },
    ];
    let svg = kl_curve_svg(&[("right foot", &curve, Some(2))], "KL against K").expect("svg");
    assert!(svg.contains("right foot") && svg.matches("<circle").count() == 3);
    assert!(kl_curve_svg(&[], "empty").is_err());
    let g2 =
        GaussianMixture::new(2, vec![1.0], vec![0.0; 2], vec![1.0, 0.0, 0.0, 1.0]).expect("2-D");
    assert!(marginal_densities_svg(&kde, &[("2d", &g2)], &DensityPlotSettings::default()).is_err());
}

/// `stride learn` end to end on the built-in hrp2, one foot, small counts: exit status 0, the
/// table printed, a JSON that loads and validates with the requested end-effector, sample count and
/// fixed K, and both SVGs written (non-empty SVG documents). Bad input exits non-zero with a message.
#[test]
fn learn_cli_end_to_end() {
    let dir = std::env::temp_dir().join(format!("stride_learn_cli_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let out = dir.join("hrp2.json");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_stride"))
        .args(["learn", "--robot", "hrp2", "--end-effectors", "left_foot"])
        .args(["--samples", "300", "--components", "3", "--seed", "4"])
        .arg("--out")
        .arg(&out)
        .arg("--svg-dir")
        .arg(&dir)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout} {}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        stdout.contains("left_foot") && stdout.contains("KL:"),
        "{stdout}"
    );
    let text = std::fs::read_to_string(&out).expect("json written");
    let model = OccupancyModel::from_json_str(&text).expect("valid model");
    assert_eq!(model.robot, "hrp2");
    assert_eq!(model.seed, 4);
    let m = model.mixture("left_foot").expect("entry");
    assert_eq!((m.samples, m.k), (300, 3));
    for f in ["hrp2_left_foot_marginals.svg", "hrp2_kl_curve.svg"] {
        let svg = std::fs::read_to_string(dir.join(f)).expect("svg written");
        assert!(svg.starts_with("<svg") || svg.starts_with("<?xml"), "{f}");
        assert!(svg.trim_end().ends_with("</svg>"), "{f}");
    }
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_stride"))
        .args(["learn", "--robot", "hrp2", "--end-effectors", "nose"])
        .arg("--out")
        .arg(dir.join("bad.json"))
        .output()
        .expect("runs");
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("nose"));
    let _ = std::fs::remove_dir_all(&dir);
}
