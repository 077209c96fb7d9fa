//! `stride bench`: every bundled scenario in both control formulations (with the occupancy term of the
//! shipped mixtures unless `--no-occupancy`), the columns of thesis Table 4.1 beside the thesis's own
//! figures, and the Fig. 4.8 overlay (wrench vs forces on `long-steps`).
use std::io::Write;

use anyhow::Context;
use clap::Args;
use robotics::centroidal::ControlKind;
use robotics::locomotion::report::{Checks, Summary};
use robotics::locomotion::{
    BUILTIN_SCENARIOS, LocomotionSettings, ResolvedProblem, Scenario, solve,
};

use super::options::{OutArgs, PlanArgs, RobotArgs, ThreadArgs};

/// Arguments of `stride bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Where to write the Fig. 4.8 overlay (`long-steps-state.svg`).
    #[command(flatten)]
    pub out: OutArgs,
    /// Run every scenario on this robot (a URDF: mass and CoM height from the model) instead of each
    /// scenario's built-in class.
    #[command(flatten)]
    pub robot: RobotArgs,
    /// Solve without the occupancy term (by default the built-in robots use their shipped mixtures, as
    /// `stride solve` does; a `--urdf` robot has none and always runs without).
    #[arg(long)]
    pub no_occupancy: bool,
    /// Solve each case this many times and report the median computation time (with the range), since
    /// single runs on a shared machine vary by tens of percent.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=100))]
    pub repeat: u32,
    /// Threads (not with `--compare-threads`, which runs both settings).
    #[command(flatten)]
    pub threads: ThreadArgs,
    /// Compare the default threads against `--single-thread` instead: each case is solved `--repeat`
    /// times (at least 5) in each setting, alternately, and the table gives both medians and their
    /// ratio, with a verdict on the default never being more than 5 % slower.
    #[arg(long)]
    pub compare_threads: bool,
    /// Run beside busy processes (one spinning loop each, started by the bench and stopped at its
    /// end): one per core, or N. Implies `--compare-threads`.
    #[arg(long, value_name = "N", num_args = 0..=1, default_missing_value = "0", value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(0..=64))]
    pub busy: Option<usize>,
    /// The plans' kinematic terms (`--thesis` runs the thesis's variant).
    #[command(flatten)]
    pub plan: PlanArgs,
    /// Only these bundled scenarios (repeatable; default: all of them).
    #[arg(long = "scenario", value_name = "NAME", value_parser = clap::builder::PossibleValuesParser::new(BUILTIN_SCENARIOS))]
    pub scenarios: Vec<String>,
}

impl BenchArgs {
    /// The bundled scenarios to run.
    fn scenarios(&self) -> impl Iterator<Item = &'static str> + '_ {
        BUILTIN_SCENARIOS
            .into_iter()
            .filter(|n| self.scenarios.is_empty() || self.scenarios.iter().any(|s| s == n))
    }
}

/// The thesis's Table 4.1 figures (MUSCOD-II, i7 2.2 GHz): scenario, control, motion s, time s, iterations.
const THESIS: [(&str, ControlKind, &str); 4] = [
    ("long-steps", ControlKind::Wrench, "8 s: 1.23 s / 22 it"),
    ("long-steps", ControlKind::Forces, "8 s: 3.89 s / 40 it"),
    ("stairs-10cm", ControlKind::Wrench, "24 s: 8 s / 42 it"),
    (
        "stairs-handrail-15cm",
        ControlKind::Wrench,
        "36 s: 10 s / 15 it",
    ),
];

/// Runs the subcommand.
pub fn run(args: BenchArgs) -> anyhow::Result<()> {
    if args.compare_threads || args.busy.is_some() {
        if args.threads.single_thread {
            anyhow::bail!("--single-thread and --compare-threads/--busy: the comparison runs both");
        }
        return compare_threads(&args);
    }
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "{:<22} {:<7} {:>8} {:>9} {:>5} {:>9} {:>12} {:>5} {:>6} {:>9}  thesis",
        "scenario",
        "control",
        "motion",
        "time",
        "it",
        "ms/it",
        "ms/it/s mot",
        "QP",
        "sens",
        "status"
    )?;
    let robot = args.robot.spec()?;
    if let Some(r) = &robot {
        writeln!(
            out,
            "robot from the URDF: {} ({:.3} kg, CoM {:.4} m above the soles)",
            r.name, r.mass, r.com_height
        )?;
    }
    let mut long_steps = Vec::new();
    let mut results = Vec::new();
    for name in args.scenarios() {
        let sc = Scenario::builtin(name, robot.clone())?;
        let mixtures = (!args.no_occupancy && robot.is_none())
            .then(|| args.plan.builtin_mixtures(&sc.robot.name))
            .flatten();
        for control in [ControlKind::Wrench, ControlKind::Forces] {
            let settings = settings_for(control, mixtures.is_some(), args.threads, &args.plan)?;
            let p = ResolvedProblem::new(&sc, &settings, mixtures.as_ref())?;
            let mut times = Vec::with_capacity(args.repeat as usize);
            let mut s = solve(&p, None)?;
            times.push(s.sqp.timing.total);
            for _ in 1..args.repeat {
                s = solve(&p, None)?;
                times.push(s.sqp.timing.total);
            }
            let mut m = Summary::new(&p, &s);
            let range = median_of(&mut times).map(|(median, lo, hi)| {
                m.set_computation_time(median);
                format!(" [{lo:.3}-{hi:.3} s over {} runs]", times.len())
            });
            let c = Checks::compute(&p, &s)?;
            let tag = control_tag(control);
            let thesis = THESIS
                .iter()
                .find(|(n, k, _)| *n == name && *k == control)
                .map_or("-", |t| t.2);
            writeln!(
                out,
                "{:<22} {:<7} {:>7.1}s {:>8.3}s {:>5} {:>9.2} {:>12.3} {:>4.0}% {:>5.0}% {:>9}  {}   (reint {:.1e}, cone {:.1e}, rest {:.1e}){}",
                name,
                tag,
                m.motion_duration,
                m.computation_time,
                m.iterations,
                m.time_per_iteration * 1e3,
                m.ms_per_iteration_per_second,
                100.0 * m.qp_share,
                100.0 * m.sensitivity_share,
                m.status,
                thesis,
                c.reintegration,
                c.cone_violation,
                c.terminal_rest,
                range.unwrap_or_default()
            )?;
            results.push(Measured {
                scenario: name,
                control,
                converged: s.converged(),
                time: m.computation_time,
                ms_per_iteration_per_second: m.ms_per_iteration_per_second,
            });
            if name == "long-steps" {
                long_steps.push((tag, s));
            }
        }
    }
    if long_steps.len() == 2 {
        if let Some(d) =
            robotics::locomotion::report::max_com_difference(&long_steps[0].1, &long_steps[1].1)
        {
            writeln!(
                out,
                "long-steps: max CoM difference wrench vs forces {:.1} mm (thesis Fig. 4.8: marginal)",
                d * 1e3
            )?;
        }
        let mass = Scenario::builtin("long-steps", None)?.robot.mass;
        let series: Vec<(&str, &_)> = long_steps.iter().map(|(t, s)| (*t, s)).collect();
        let mut svg = Vec::new();
        robotics::locomotion::figures::write_state_svg(&series, mass, &mut svg)?;
        let p = args.out.create()?.join("long-steps-state.svg");
        std::fs::write(&p, svg).with_context(|| format!("writing `{}`", p.display()))?;
        writeln!(out, "wrote {}", p.display())?;
    }
    writeln!(
        out,
        "performance targets of the locomotion issue (this run, this machine):"
    )?;
    for line in target_lines(&results) {
        writeln!(out, "  {line}")?;
    }
    Ok(())
}

/// The largest ratio of the default's median time to `--single-thread`'s that the threads comparison
/// accepts (the internals issue: the default must never be slower than one thread, whatever the load).
const THREADS_RATIO_LIMIT: f64 = 1.05;

/// `stride bench --compare-threads` / `--busy`: every case in both thread settings, alternately.
fn compare_threads(args: &BenchArgs) -> anyhow::Result<()> {
    let cores = std::thread::available_parallelism().map_or(1, usize::from);
    let busy = match args.busy {
        Some(0) => cores,
        Some(n) => n,
        None => 0,
    };
    let _burners = Burners::start(busy)?;
    let repeat = args.repeat.max(5) as usize;
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "default threads against --single-thread, {busy} busy process(es) on {cores} core(s): back-to-back pairs of solves (which goes first alternates), at least {repeat} pairs and {COMPARE_SECONDS} s of solving per case"
    )?;
    writeln!(
        out,
        "{:<22} {:<7} {:>6} {:>12} {:>12} {:>7}  {:<13}",
        "scenario", "control", "pairs", "default [s]", "single [s]", "ratio", "95 % interval"
    )?;
    let robot = args.robot.spec()?;
    let mut worst: f64 = 0.0;
    let mut all_converged = true;
    for name in args.scenarios() {
        let sc = Scenario::builtin(name, robot.clone())?;
        let mixtures = (!args.no_occupancy && robot.is_none())
            .then(|| args.plan.builtin_mixtures(&sc.robot.name))
            .flatten();
        for control in [ControlKind::Wrench, ControlKind::Forces] {
            let problems = [false, true].map(|single| {
                let threads = ThreadArgs {
                    single_thread: single,
                };
                let settings = settings_for(control, mixtures.is_some(), threads, &args.plan)?;
                Ok::<_, anyhow::Error>(ResolvedProblem::new(&sc, &settings, mixtures.as_ref())?)
            });
            let [default, single] = problems;
            let (default, single) = (default?, single?);
            let (mut td, mut ts, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
            let clock = std::time::Instant::now();
            let mut k = 0;
            while k < repeat
                || (clock.elapsed().as_secs_f64() < COMPARE_SECONDS && k < COMPARE_MAX_PAIRS)
            {
                // Alternate which setting goes first, so that neither always follows the other.
                let order = if k % 2 == 0 {
                    [(&default, &mut td), (&single, &mut ts)]
                } else {
                    [(&single, &mut ts), (&default, &mut td)]
                };
                for (p, times) in order {
                    let s = solve(p, None)?;
                    all_converged &= s.converged();
                    times.push(s.sqp.timing.total);
                }
                ratios.push(td[k] / ts[k]);
                k += 1;
            }
            let ratio = median(&mut ratios);
            let (lo, hi) = median_interval(&ratios);
            worst = worst.max(ratio);
            writeln!(
                out,
                "{:<22} {:<7} {:>6} {:>12.4} {:>12.4} {:>7.3}  {:.3}-{:.3}",
                name,
                control_tag(control),
                k,
                median(&mut td),
                median(&mut ts),
                ratio,
                lo,
                hi
            )?;
        }
    }
    let met = worst <= THREADS_RATIO_LIMIT && all_converged;
    writeln!(
        out,
        "default / --single-thread at most {THREADS_RATIO_LIMIT} on every case (median of the pairs' ratios): largest {worst:.3} ({})",
        if met { "met" } else { "NOT met" }
    )?;
    Ok(())
}

/// Solving time per case of the threads comparison before it stops adding pairs (a busy machine's
/// timings vary two-fold from one solve to the next, as a thread gets a core to itself or shares
/// one, so small cases need many pairs for a median within a few percent).
const COMPARE_SECONDS: f64 = 10.0;

/// The most pairs of one case.
const COMPARE_MAX_PAIRS: usize = 400;

/// The 95 % confidence interval of the median of sorted `values` from their order statistics
/// (the binomial count of values below the median, in its normal approximation).
fn median_interval(sorted: &[f64]) -> (f64, f64) {
    let n = sorted.len();
    let spread = 0.98 * (n as f64).sqrt();
    // 1-based ranks floor(n/2 - 0.98 √n) and ceil(1 + n/2 + 0.98 √n).
    let lo = ((0.5 * n as f64 - spread).floor() as usize).clamp(1, n);
    let hi = ((1.0 + 0.5 * n as f64 + spread).ceil() as usize).clamp(1, n);
    (sorted[lo - 1], sorted[hi - 1])
}

/// The locomotion settings of a bench case.
fn settings_for(
    control: ControlKind,
    occupancy: bool,
    threads: ThreadArgs,
    plan: &PlanArgs,
) -> anyhow::Result<LocomotionSettings> {
    let mut settings = LocomotionSettings {
        control,
        occupancy,
        ..LocomotionSettings::default()
    };
    threads.apply(&mut settings.sqp);
    plan.apply(&mut settings)?;
    Ok(settings)
}

/// How the tables name a control formulation.
fn control_tag(control: ControlKind) -> &'static str {
    match control {
        ControlKind::Wrench => "wrench",
        ControlKind::Forces => "forces",
    }
}

/// The median of some timings (sorted in place; not empty).
fn median(times: &mut [f64]) -> f64 {
    median_of(times).map_or(times[0], |m| m.0)
}

/// Busy processes for the busy-machine comparison: copies of this program spinning in
/// `stride busy-loop`, which end when their standard input closes (this process exits or drops them).
struct Burners(Vec<std::process::Child>);

impl Burners {
    fn start(n: usize) -> anyhow::Result<Self> {
        let exe = std::env::current_exe().context("locating the stride executable")?;
        let mut children = Self(Vec::with_capacity(n));
        for _ in 0..n {
            let child = std::process::Command::new(&exe)
                .arg("busy-loop")
                .stdin(std::process::Stdio::piped())
                .stdout(std::process::Stdio::null())
                .spawn()
                .with_context(|| {
                    format!("starting a busy process `{} busy-loop`", exe.display())
                })?;
            children.0.push(child);
        }
        // Let them reach their loops before the first solve.
        std::thread::sleep(std::time::Duration::from_millis(200));
        Ok(children)
    }
}

impl Drop for Burners {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// `stride busy-loop` (hidden): spins on one core until standard input closes.
pub fn busy_loop() -> anyhow::Result<()> {
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let flag = std::sync::Arc::clone(&done);
    std::thread::spawn(move || {
        let _ = std::io::Read::read_to_end(&mut std::io::stdin(), &mut Vec::new());
        flag.store(true, std::sync::atomic::Ordering::Relaxed);
    });
    let mut x = 0u64;
    while !done.load(std::sync::atomic::Ordering::Relaxed) {
        for k in 0..100_000u64 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(k));
        }
    }
    Ok(())
}

/// One solve's figures for the targets.
#[derive(Debug, Clone, Copy)]
struct Measured {
    scenario: &'static str,
    control: ControlKind,
    converged: bool,
    /// Computation time (the median when repeated), s.
    time: f64,
    ms_per_iteration_per_second: f64,
}

/// How the verdict lines name a control formulation.
fn control_label(control: ControlKind) -> &'static str {
    match control {
        ControlKind::Wrench => "wrench control",
        ControlKind::Forces => "forces",
    }
}

/// The performance targets against the measured solves: one line each, with the figures and
/// whether they are met (a solve that did not converge meets none).
fn target_lines(results: &[Measured]) -> Vec<String> {
    let verdict = |ok: bool| if ok { "met" } else { "NOT met" };
    let mut lines = Vec::new();
    let limits = [
        ("long-steps", Some(ControlKind::Wrench), 0.1),
        ("long-steps", Some(ControlKind::Forces), 0.4),
        ("stairs-handrail-15cm", None, 1.0),
    ];
    for (scenario, control, limit) in limits {
        let cases: Vec<&Measured> = results
            .iter()
            .filter(|m| m.scenario == scenario && control.is_none_or(|c| m.control == c))
            .collect();
        if cases.is_empty() {
            continue;
        }
        let times: Vec<String> = cases.iter().map(|m| format!("{:.3} s", m.time)).collect();
        let ok = cases.iter().all(|m| m.converged && m.time < limit);
        let what = control.map_or("both formulations", control_label);
        lines.push(format!(
            "{scenario}, {what}, under {limit} s: {} ({})",
            times.join(" / "),
            verdict(ok)
        ));
    }
    for control in [ControlKind::Wrench, ControlKind::Forces] {
        let what = control_label(control);
        let cases: Vec<&Measured> = results.iter().filter(|m| m.control == control).collect();
        if cases.is_empty() {
            continue;
        }
        let (lo, hi) = cases.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), m| {
            (
                lo.min(m.ms_per_iteration_per_second),
                hi.max(m.ms_per_iteration_per_second),
            )
        });
        let ok = cases
            .iter()
            .all(|m| m.converged && m.ms_per_iteration_per_second < 1.0);
        lines.push(format!(
            "time per SQP iteration per second of motion under 1 ms, {what}: {lo:.3}-{hi:.3} ms ({})",
            verdict(ok)
        ));
    }
    lines
}

/// Median, minimum and maximum of several timings (`None` for a single one, which needs no range).
fn median_of(times: &mut [f64]) -> Option<(f64, f64, f64)> {
    if times.len() < 2 {
        return None;
    }
    times.sort_by(f64::total_cmp);
    let n = times.len();
    let median = if n % 2 == 1 {
        times[n / 2]
    } else {
        0.5 * (times[n / 2 - 1] + times[n / 2])
    };
    Some((median, times[0], times[n - 1]))
}

#[cfg(test)]
mod tests {
    use super::{Measured, median_of, target_lines};
    use robotics::centroidal::ControlKind;

    #[test]
    fn targets_are_judged_on_every_matching_solve() {
        let m = |scenario, control, time, per| Measured {
            scenario,
            control,
            converged: true,
            time,
            ms_per_iteration_per_second: per,
        };
        let mut results = vec![
            m("long-steps", ControlKind::Wrench, 0.035, 0.7),
            m("long-steps", ControlKind::Forces, 0.5, 1.4),
            m("stairs-handrail-15cm", ControlKind::Wrench, 0.3, 0.9),
            m("stairs-handrail-15cm", ControlKind::Forces, 0.7, 1.9),
        ];
        let lines = target_lines(&results);
        assert_eq!(lines.len(), 5, "{lines:?}");
        assert!(lines[0].ends_with("0.035 s (met)"), "{}", lines[0]);
        assert!(lines[1].ends_with("0.500 s (NOT met)"), "{}", lines[1]);
        assert!(
            lines[2].ends_with("0.300 s / 0.700 s (met)"),
            "{}",
            lines[2]
        );
        assert!(lines[3].ends_with("0.700-0.900 ms (met)"), "{}", lines[3]);
        assert!(
            lines[4].ends_with("1.400-1.900 ms (NOT met)"),
            "{}",
            lines[4]
        );
        // A fast solve that did not converge meets nothing.
        results[0].converged = false;
        assert!(target_lines(&results)[0].ends_with("(NOT met)"));
    }

    #[test]
    fn the_median_interval_brackets_the_median() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        // n = 100: the 40th and 61st values (ranks 50 - 9.8 and 51 + 9.8).
        assert_eq!(super::median_interval(&v), (40.0, 61.0));
        assert_eq!(super::median_interval(&[2.0]), (2.0, 2.0));
    }

    #[test]
    fn median_and_range_of_timings() {
        assert_eq!(median_of(&mut [0.3]), None);
        assert_eq!(median_of(&mut [0.3, 0.1, 0.2]), Some((0.2, 0.1, 0.3)));
        assert_eq!(median_of(&mut [0.4, 0.1, 0.2, 0.3]), Some((0.25, 0.1, 0.4)));
    }
}
