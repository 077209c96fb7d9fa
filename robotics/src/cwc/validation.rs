//! The validation protocol of thesis §4.4.4 and built-in contact configurations.
//!
//! Wrenches are drawn uniformly in a box around the gravito-inertial wrench of a robot standing still with
//! its CoM above the contact points' centroid; each is tested against the exact CWC, the linearized CWC,
//! the outer cone and inner cones of several factors.
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use super::{CwcError, ExactCwc, LinearCwc, LorentzApproximation, WrenchRays};
use crate::contact::{
    ContactPhase, ContactSequence, ContactSurface, FootSize, HandrailParams, HandrailSide,
    StairGait, StairsParams, SupportDurations,
};

/// Standard gravity (m/s^2).
pub const GRAVITY: f64 = 9.81;

/// A named contact configuration: a sequence and the phase of interest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Configuration {
    /// Name.
    pub name: String,
    /// What it is.
    pub description: String,
    /// The contact sequence it comes from.
    pub sequence: ContactSequence,
    /// The phase of interest.
    pub phase: usize,
}

/// Names accepted by [`builtin`].
pub const BUILTIN_NAMES: [&str; 3] = ["stairs-two-feet", "handrail", "four-contacts"];

fn stairs() -> StairsParams {
    StairsParams {
        step_height: 0.15,
        step_length: 0.30,
        steps: 4,
        foot_spacing: 0.19,
        gait: StairGait::Alternating,
        foot: FootSize::TALOS,
        mu: 0.7,
        durations: SupportDurations {
            single: 1.8,
            double: 1.8,
            triple: 0.4,
            ..SupportDurations::default()
        },
        ..StairsParams::default()
    }
}

/// The built-in configurations of the thesis's validation (Figs. 4.5 and 4.7), built with the generators on
/// 15 cm x 30 cm stairs, TALOS-class feet, mu = 0.7 on the treads and 1.0 at the hand:
/// - `stairs-two-feet`: double support with the right foot on stair 1 and the left on the floor (phase 2);
/// - `handrail`: the same feet plus the right hand on a rail 0.9 m above the nosing line (phase 2);
/// - `four-contacts`: the same feet plus both hands on rails on both sides (phase 2).
///
/// # Errors
/// [`CwcError::InvalidParameter`] for an unknown name (value = NaN), or a generator error.
pub fn builtin(name: &str) -> Result<Configuration, CwcError> {
    let (sequence, description) = match name {
        "stairs-two-feet" => (
            stairs().build()?,
            "two feet on stairs (right foot on stair 1)",
        ),
        "handrail" => (
            HandrailParams {
                stairs: stairs(),
                side: HandrailSide::Right,
                ..HandrailParams::default()
            }
            .build()?,
            "two feet on stairs and the right hand on a handrail",
        ),
        "four-contacts" => (
            HandrailParams {
                stairs: stairs(),
                side: HandrailSide::Both,
                ..HandrailParams::default()
            }
            .build()?,
            "two feet on stairs and both hands on handrails",
        ),
        _ => {
            return Err(CwcError::InvalidParameter {
                field: "configuration name",
                value: f64::NAN,
                reason: "expected stairs-two-feet, handrail or four-contacts",
            });
        }
    };
    Ok(Configuration {
        name: name.to_string(),
        description: description.to_string(),
        sequence,
        phase: 2,
    })
}

/// Box of wrenches around the standing gravito-inertial wrench.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SampleBox {
    /// Robot mass (kg).
    pub mass: f64,
    /// CoM position (m) of the standing robot.
    pub com: [f64; 3],
    /// Half-widths on the force components, in body weights `m g`.
    pub force_half_width: [f64; 3],
    /// Half-widths on the torque components, in `m g` x 1 m.
    pub torque_half_width: [f64; 3],
}

impl SampleBox {
    /// The box around a robot of `mass` standing with its CoM above the centroid of the phase's contact
    /// points, `com_height` above the mean height of the patch (foot) points (of all points if there is no
    /// patch). Default half-widths: 0.5 m g on forces, 0.15 m g m on torques.
    pub fn standing(phase: &ContactPhase, mass: f64, com_height: f64) -> Self {
        let cones = phase.friction_cones();
        let n = cones.len().max(1) as f64;
        let mut c = [0.0; 3];
        for k in &cones {
            for (i, v) in c.iter_mut().enumerate() {
                *v += k.point[i] / n;
            }
        }
        let feet: Vec<f64> = phase
            .contacts
            .iter()
            .filter(|k| matches!(k.surface, ContactSurface::Rectangle { .. }))
            .flat_map(|k| k.friction_cones().into_iter().map(|f| f.point.z))
            .collect();
        if !feet.is_empty() {
            c[2] = feet.iter().sum::<f64>() / feet.len() as f64;
        }
        c[2] += com_height;
        Self {
            mass,
            com: c,
            force_half_width: [0.5; 3],
            torque_half_width: [0.15; 3],
        }
    }

    /// The gravito-inertial wrench at rest: `f = -m g`, `tau = c x f` (eq. 4.5 with zero accelerations).
    pub fn center(&self) -> [f64; 6] {
        let f = [0.0, 0.0, self.mass * GRAVITY];
        let c = self.com;
        [
            f[0],
            f[1],
            f[2],
            c[1] * f[2] - c[2] * f[1],
            c[2] * f[0] - c[0] * f[2],
            c[0] * f[1] - c[1] * f[0],
        ]
    }

    /// One uniform sample.
    pub fn sample(&self, rng: &mut StdRng) -> [f64; 6] {
        let w = self.mass * GRAVITY;
        let mut y = self.center();
        for i in 0..3 {
            y[i] += w * self.force_half_width[i] * rng.random_range(-1.0..=1.0);
            y[3 + i] += w * self.torque_half_width[i] * rng.random_range(-1.0..=1.0);
        }
        y
    }
}

/// Counts for one inner factor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InnerCount {
    /// The factor.
    pub alpha: f64,
    /// Samples inside the inner cone.
    pub inside: usize,
    /// Of those, samples outside the exact CWC (0 expected for alpha <= 1/5).
    pub outside_exact: usize,
}

/// Containment counts over the samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContainmentReport {
    /// Number of samples.
    pub samples: usize,
    /// In the exact CWC.
    pub exact: usize,
    /// In the linearized CWC.
    pub linear: usize,
    /// In the outer cone.
    pub outer: usize,
    /// In the exact CWC and the outer cone.
    pub exact_in_outer: usize,
    /// In the linearized CWC but not in the outer cone (0 by construction).
    pub linear_outside_outer: usize,
    /// In the linearized CWC but not in the exact one (0: the pyramids are inscribed).
    pub linear_outside_exact: usize,
    /// Per inner factor.
    pub inner: Vec<InnerCount>,
}

impl ContainmentReport {
    /// Share of exact-CWC samples inside the outer cone.
    pub fn exact_in_outer_share(&self) -> f64 {
        self.exact_in_outer as f64 / self.exact.max(1) as f64
    }
}

/// Per-sample classification (for the "CWC grows with contacts" check and for plots).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Classification {
    /// In the exact CWC.
    pub exact: bool,
    /// In the linearized CWC.
    pub linear: bool,
    /// In the outer cone.
    pub outer: bool,
}

/// Runs the protocol: `samples` wrenches from `bx` with `seed`, inner factors `alphas`.
/// Membership in the Lorentz cones uses an absolute tolerance of `1e-9 |y|` (rounding).
///
/// # Errors
/// Any membership error.
pub fn containment(
    rays: &WrenchRays,
    approx: &LorentzApproximation,
    bx: &SampleBox,
    samples: usize,
    seed: u64,
    alphas: &[f64],
) -> Result<(ContainmentReport, Vec<Classification>), CwcError> {
    let mut exact = ExactCwc::new(rays)?;
    let mut linear = LinearCwc::new(rays)?;
    let inner: Vec<_> = alphas
        .iter()
        .map(|&a| approx.inner(a))
        .collect::<Result<_, _>>()?;
    let mut rng = StdRng::seed_from_u64(seed);
    let mut rep = ContainmentReport {
        samples,
        exact: 0,
        linear: 0,
        outer: 0,
        exact_in_outer: 0,
        linear_outside_outer: 0,
        linear_outside_exact: 0,
        inner: alphas
            .iter()
            .map(|&alpha| InnerCount {
                alpha,
                inside: 0,
                outside_exact: 0,
            })
            .collect(),
    };
    let mut classes = Vec::with_capacity(samples);
    for _ in 0..samples {
        let y = bx.sample(&mut rng);
        let tol = 1e-9 * y.iter().map(|v| v * v).sum::<f64>().sqrt();
        let e = exact.contains(&y)?;
        let l = linear.contains(&y)?;
        let o = approx.outer.contains(&y, tol);
        rep.exact += usize::from(e);
        rep.linear += usize::from(l);
        rep.outer += usize::from(o);
        rep.exact_in_outer += usize::from(e && o);
        rep.linear_outside_outer += usize::from(l && !o);
        rep.linear_outside_exact += usize::from(l && !e);
        for (cnt, cone) in rep.inner.iter_mut().zip(&inner) {
            if cone.contains(&y, -tol) {
                cnt.inside += 1;
                cnt.outside_exact += usize::from(!e);
            }
        }
        classes.push(Classification {
            exact: e,
            linear: l,
            outer: o,
        });
    }
    Ok((rep, classes))
}

/// Writes the containment table (one row per configuration) as fixed-width text.
///
/// # Errors
/// I/O errors of the writer.
pub fn write_table(
    rows: &[(&str, &ContainmentReport)],
    w: &mut dyn std::io::Write,
) -> std::io::Result<()> {
    let Some((_, first)) = rows.first() else {
        return Ok(());
    };
    write!(
        w,
        "{:<18} {:>7} {:>7} {:>7} {:>7} {:>10} {:>9}",
        "config", "N", "exact", "linear", "outer", "exact⊂out", "lin⊄out"
    )?;
    for c in &first.inner {
        write!(w, " {:>16}", format!("a={:.3} in/⊄ex", c.alpha))?;
    }
    writeln!(w)?;
    for (name, r) in rows {
        let pct = |k: usize| 100.0 * k as f64 / r.samples.max(1) as f64;
        write!(
            w,
            "{:<18} {:>7} {:>6.1}% {:>6.1}% {:>6.1}% {:>9.1}% {:>9}",
            name,
            r.samples,
            pct(r.exact),
            pct(r.linear),
            pct(r.outer),
            100.0 * r.exact_in_outer_share(),
            r.linear_outside_outer
        )?;
        for c in &r.inner {
            write!(
                w,
                " {:>16}",
                format!("{:.1}% / {}", pct(c.inside), c.outside_exact)
            )?;
        }
        writeln!(w)?;
    }
    writeln!(
        w,
        "columns: share of samples in each set; exact⊂out = share of exact-CWC samples inside the outer cone; \
         lin⊄out = linearized samples outside the outer cone (0 by construction); a=alpha: share inside the \
         inner cone / count of those outside the exact CWC (0 guaranteed for alpha <= 1/5)"
    )?;
    Ok(())
}
