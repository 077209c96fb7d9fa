"""Thesis Table 4.1 from Python: every bundled scenario in both control formulations, as
`stride bench` prints it (motion duration, computation time, SQP iterations, ms per iteration,
status), beside the thesis's MUSCOD-II figures.

    pip install ./python
    python python/examples/table_4_1.py [--scenarios long-steps stairs-10cm]
"""
import argparse

import stride

THESIS = {
    ("long-steps", "wrench"): "8 s: 1.23 s / 22 it",
    ("long-steps", "forces"): "8 s: 3.89 s / 40 it",
    ("stairs-10cm", "wrench"): "24 s: 8 s / 42 it",
    ("stairs-handrail-15cm", "wrench"): "36 s: 10 s / 15 it",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="*", default=stride.builtin_scenarios())
    args = ap.parse_args()
    print(f"{'scenario':<22} {'control':<7} {'motion':>8} {'time':>9} {'it':>5} {'ms/it':>9} {'status':>10}  thesis")
    for name in args.scenarios:
        scenario = stride.Scenario.builtin(name)
        for control in ("wrench", "forces"):
            sol = stride.solve(scenario, control=control)
            t = sol.timing["total"]
            print(
                f"{name:<22} {control:<7} {sol.duration:>7.1f}s {t:>8.3f}s {sol.iterations:>5} "
                f"{1e3 * t / max(sol.iterations, 1):>9.2f} {sol.status:>10}  {THESIS.get((name, control), '-')}"
            )


if __name__ == "__main__":
    main()
