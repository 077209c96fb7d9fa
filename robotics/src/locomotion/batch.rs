//! Solving many scenarios: how one case is solved ([`solve_scenario`]), what is kept of it
//! ([`CaseRecord`]), how an array job splits a set ([`Shard`]) and the summary of a batch
//! ([`BatchSummary`]: status counts, time quantiles, the slowest and the failed cases). Scheduling
//! and files are the front-ends' (`stride batch`, the Python package).
use std::collections::BTreeMap;
use std::io::Write;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use super::{
    LocomotionError, LocomotionSettings, LocomotionSolution, ResolvedProblem, Scenario,
    mixtures_from_model, solve,
};
use crate::occupancy::{OccupancyModel, ShippedMixtures};

/// Solves one scenario with `settings`; the occupancy term uses the robot's shipped mixtures
/// (`shipped`) when its class is built in and `settings.occupancy` is on, and is off otherwise.
///
/// # Errors
/// The errors of [`ResolvedProblem::new`] and [`solve`] (bad input); a solve that does not converge
/// is a solution with its status.
pub fn solve_scenario(
    scenario: &Scenario,
    settings: &LocomotionSettings,
    shipped: ShippedMixtures,
) -> Result<(ResolvedProblem, LocomotionSolution), LocomotionError> {
    let mixtures = OccupancyModel::builtin_variant(&scenario.robot.name, shipped)
        .ok()
        .map(|m| mixtures_from_model(&m));
    let settings = LocomotionSettings {
        occupancy: settings.occupancy && mixtures.is_some(),
        ..settings.clone()
    };
    let problem = ResolvedProblem::new(scenario, &settings, mixtures.as_ref())?;
    let sol = solve(&problem, None)?;
    Ok((problem, sol))
}

/// What a batch keeps of one case: the row of its table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CaseRecord {
    /// The case's identifier (its result folder's name).
    pub id: String,
    /// The scenario's name.
    pub scenario: String,
    /// The robot class.
    pub robot: String,
    /// The SQP status (`Converged`, `MaxIterations`, ...) or `Error` for an input that could not be
    /// solved.
    pub status: String,
    /// Whether the SQP converged.
    pub converged: bool,
    /// SQP iterations.
    pub iterations: usize,
    /// Objective at the last iterate (`None` when there is none or it is not finite: JSON has no
    /// NaN, and a record must read back for a batch to resume).
    pub objective: Option<f64>,
    /// Wall time of the solve (s).
    pub solve_seconds: f64,
    /// Motion duration at the solution (s).
    pub duration: f64,
    /// The solver's message, or the error of an input that could not be solved.
    pub message: String,
}

impl CaseRecord {
    /// The record of a solve.
    pub fn solved(id: &str, problem: &ResolvedProblem, sol: &LocomotionSolution) -> Self {
        Self {
            id: id.into(),
            scenario: problem.scenario.clone(),
            robot: problem.robot.name.clone(),
            status: format!("{:?}", sol.sqp.status),
            converged: sol.converged(),
            iterations: sol.sqp.iterations,
            objective: Some(sol.sqp.objective).filter(|v| v.is_finite()),
            solve_seconds: sol.sqp.timing.total,
            duration: sol.duration,
            message: sol.sqp.message.clone(),
        }
    }

    /// The record of a case that could not be solved (its input was rejected).
    pub fn error(id: &str, scenario: &str, robot: &str, error: &dyn std::fmt::Display) -> Self {
        Self {
            id: id.into(),
            scenario: scenario.into(),
            robot: robot.into(),
            status: "Error".into(),
            converged: false,
            iterations: 0,
            objective: None,
            solve_seconds: 0.0,
            duration: 0.0,
            message: error.to_string(),
        }
    }
}

/// Part `index` of `count` of a set (`--shard K/N`, 1-based): case `i` of the set (in its order)
/// belongs to part `i mod count + 1`, so the parts are disjoint, cover the set and differ in size
/// by at most one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    /// Which part (1..=count).
    pub index: usize,
    /// How many parts.
    pub count: usize,
}

impl Shard {
    /// The whole set.
    pub const ALL: Self = Self { index: 1, count: 1 };

    /// Whether case `i` (0-based) belongs to this part.
    pub fn contains(&self, i: usize) -> bool {
        i % self.count + 1 == self.index
    }
}

impl FromStr for Shard {
    type Err = LocomotionError;

    /// `K/N` with `1 <= K <= N`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let parsed = s
            .split_once('/')
            .and_then(|(k, n)| Some((k.trim().parse().ok()?, n.trim().parse().ok()?)));
        match parsed {
            Some((index, count)) if index >= 1 && index <= count => Ok(Self { index, count }),
            _ => Err(LocomotionError::InvalidSetting {
                field: "shard".into(),
                value: s.into(),
                reason: "K/N with 1 <= K <= N, e.g. 2/8".into(),
            }),
        }
    }
}

/// How many cases a summary names among the slowest.
const SLOWEST: usize = 5;

/// The summary of a batch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatchSummary {
    /// Number of cases.
    pub cases: usize,
    /// Cases per status.
    pub statuses: BTreeMap<String, usize>,
    /// Solve-time quantiles over the solved cases (s): min, median, 90 %, max (empty when none was
    /// solved).
    pub time_quantiles: Vec<(String, f64)>,
    /// The slowest cases, slowest first: (id, s).
    pub slowest: Vec<(String, f64)>,
    /// The cases that did not converge: (id, status, message).
    pub failed: Vec<(String, String, String)>,
}

impl BatchSummary {
    /// The summary of `records`.
    pub fn new(records: &[CaseRecord]) -> Self {
        let mut statuses = BTreeMap::new();
        for r in records {
            *statuses.entry(r.status.clone()).or_insert(0) += 1;
        }
        let mut timed: Vec<&CaseRecord> = records.iter().filter(|r| r.status != "Error").collect();
        timed.sort_by(|a, b| a.solve_seconds.total_cmp(&b.solve_seconds));
        let times: Vec<f64> = timed.iter().map(|r| r.solve_seconds).collect();
        let time_quantiles = if times.is_empty() {
            Vec::new()
        } else {
            [("min", 0.0), ("median", 0.5), ("p90", 0.9), ("max", 1.0)]
                .into_iter()
                .map(|(name, q)| (name.to_string(), quantile(&times, q)))
                .collect()
        };
        let slowest = timed
            .iter()
            .rev()
            .take(SLOWEST)
            .map(|r| (r.id.clone(), r.solve_seconds))
            .collect();
        let failed = records
            .iter()
            .filter(|r| !r.converged)
            .map(|r| (r.id.clone(), r.status.clone(), r.message.clone()))
            .collect();
        Self {
            cases: records.len(),
            statuses,
            time_quantiles,
            slowest,
            failed,
        }
    }

    /// Whether every case converged.
    pub fn all_converged(&self) -> bool {
        self.failed.is_empty()
    }

    /// The summary as a plain-text table.
    ///
    /// # Errors
    /// Those of `out`.
    pub fn write_table(&self, out: &mut dyn Write) -> std::io::Result<()> {
        writeln!(out, "{} cases", self.cases)?;
        for (status, n) in &self.statuses {
            writeln!(out, "  {status:<20} {n:>6}")?;
        }
        if !self.time_quantiles.is_empty() {
            let q: Vec<String> = self
                .time_quantiles
                .iter()
                .map(|(name, t)| format!("{name} {t:.3}"))
                .collect();
            writeln!(out, "solve time (s): {}", q.join(", "))?;
        }
        if !self.slowest.is_empty() {
            writeln!(out, "slowest:")?;
            for (id, t) in &self.slowest {
                writeln!(out, "  {id:<32} {t:>8.3} s")?;
            }
        }
        if !self.failed.is_empty() {
            writeln!(out, "failed:")?;
            for (id, status, message) in &self.failed {
                writeln!(out, "  {id:<32} {status}: {message}")?;
            }
        }
        Ok(())
    }
}

/// The `q` quantile of sorted `x` (linear interpolation between order statistics).
fn quantile(x: &[f64], q: f64) -> f64 {
    let at = q * (x.len() - 1) as f64;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    x[lo] + (at - lo as f64) * (x[hi] - x[lo])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_any_set() {
        for n in 1..6 {
            let shards: Vec<Shard> = (1..=n)
                .map(|k| format!("{k}/{n}").parse().unwrap())
                .collect();
            for len in [0, 1, 7, 20] {
                let sizes: Vec<usize> = shards
                    .iter()
                    .map(|s| (0..len).filter(|&i| s.contains(i)).count())
                    .collect();
                assert_eq!(sizes.iter().sum::<usize>(), len);
                for i in 0..len {
                    assert_eq!(shards.iter().filter(|s| s.contains(i)).count(), 1);
                }
                let (lo, hi) = (sizes.iter().min().unwrap(), sizes.iter().max().unwrap());
                assert!(hi - lo <= 1, "{sizes:?}");
            }
        }
        for bad in ["0/3", "4/3", "1", "a/b", "1/0"] {
            let e = bad.parse::<Shard>().unwrap_err().to_string();
            assert!(e.contains("shard") && e.contains(bad), "{e}");
        }
    }

    #[test]
    fn summary_counts_statuses_and_orders_times() {
        let rec = |id: &str, status: &str, t: f64| CaseRecord {
            id: id.into(),
            scenario: "s".into(),
            robot: "talos".into(),
            status: status.into(),
            converged: status == "Converged",
            iterations: 3,
            objective: Some(1.0),
            solve_seconds: t,
            duration: 1.0,
            message: String::new(),
        };
        let s = BatchSummary::new(&[
            rec("a", "Converged", 1.0),
            rec("b", "Converged", 3.0),
            rec("c", "MaxIterations", 2.0),
            rec("d", "Error", 0.0),
        ]);
        assert_eq!(s.cases, 4);
        assert_eq!(s.statuses["Converged"], 2);
        assert_eq!(s.time_quantiles[1], ("median".into(), 2.0));
        assert_eq!(s.slowest[0], ("b".into(), 3.0));
        let failed: Vec<&str> = s.failed.iter().map(|f| f.0.as_str()).collect();
        assert_eq!(failed, ["c", "d"]);
    }
}
