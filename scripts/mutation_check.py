#!/usr/bin/env python3
"""Mutation check of the test suite on the locomotion layer.

Breaks the code in five documented ways, one at a time, in a scratch worktree of HEAD, runs the test
suite on each mutant and lists the tests that fail. A mutant no test catches is a hole in the suite,
and the script exits 1. Nothing in the checkout is touched.

    python3 scripts/mutation_check.py            # all five (about 5 minutes each on 2 cores)
    python3 scripts/mutation_check.py --only cone-row --filter locomotion::
    python3 scripts/mutation_check.py --integration-only --no-baseline   # quicker

Each mutation names one exact piece of source text and its replacement; if the text is no longer in
the file (the code moved), the script says so and stops, so the list stays true to the code.
"""
import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile

MUTATIONS = [
    {
        "name": "dynamics-sign",
        "what": "a sign in the centroidal dynamics: the angular-momentum rate uses +c x f (eq. 4.5)",
        "file": "robotics/src/centroidal.rs",
        "old": "(u[3] - cf[0]) * G0,",
        "new": "(u[3] + cf[0]) * G0,",
    },
    {
        "name": "cone-row",
        "what": "a cone row: the inner CWC's axis row alpha d^T doubled (a cone wider than the exact CWC)",
        "file": "robotics/src/cwc/approx.rs",
        "old": "*v = self.alpha * self.d[j];",
        "new": "*v = 2.0 * self.alpha * self.d[j];",
    },
    {
        "name": "occupancy-gradient",
        "what": "the occupancy cost's gradient: the sign of its z component flipped (the value is right)",
        "file": "robotics/src/occupancy/cost.rs",
        "old": "gradient: [-gbar[0], -gbar[1], -gbar[2]],",
        "new": "gradient: [-gbar[0], -gbar[1], gbar[2]],",
    },
    {
        "name": "terminal-rest",
        "what": "the terminal rest (eq. 4.20e): the final CoM height left out of the constraint",
        "file": "robotics/src/locomotion/mod.rs",
        "old": "        for i in 0..3 {\n            g[i] = x[i] - self.target[i];\n        }\n        g[3..9]",
        "new": "        for i in 0..2 {\n            g[i] = x[i] - self.target[i];\n        }\n        g[3..9]",
    },
    {
        "name": "elastic-qp",
        "what": "the elastic QP: the penalty on the constraint slacks set to zero (slacks free)",
        "file": "ocp/src/sqp/mod.rs",
        "old": "let rho = (self.penalty * 10.0).max(10.0);",
        "new": "let rho = 0.0 * (self.penalty * 10.0).max(10.0);",
    },
]

FAILED = re.compile(r"^test (\S+) \.\.\. FAILED", re.M)


def run(cmd, cwd, env, log):
    with open(log, "w") as f:
        p = subprocess.run(cmd, cwd=cwd, env=env, stdout=f, stderr=subprocess.STDOUT)
    with open(log) as f:
        return p.returncode, f.read()


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", action="append", help="run only this mutation (repeatable)")
    ap.add_argument("--filter", default=None, help="test-name filter passed to the test binaries")
    ap.add_argument("--target-dir", default=None, help="cargo target directory (default: a scratch one)")
    ap.add_argument("--keep", action="store_true", help="keep the scratch worktree and logs")
    ap.add_argument("--integration-only", action="store_true",
                    help="run only the integration-test binary (tests/lib.rs: every area, robotics and ocp included) instead of the whole workspace")
    ap.add_argument("--no-baseline", action="store_true", help="skip the run of the unmutated suite (when it is known to pass)")
    a = ap.parse_args()
    repo = subprocess.check_output(["git", "rev-parse", "--show-toplevel"], text=True).strip()
    scratch = tempfile.mkdtemp(prefix="stride-mutants-")
    wt = os.path.join(scratch, "wt")
    subprocess.check_call(["git", "-C", repo, "worktree", "add", "--detach", "-q", wt, "HEAD"])
    env = dict(os.environ)
    env["CARGO_TARGET_DIR"] = a.target_dir or os.path.join(scratch, "target")
    # The mutants run the same suite as CI, with ../shared where the checkout has it.
    shared = os.path.join(os.path.dirname(repo), "shared")
    if os.path.isdir(shared) and not os.path.exists(os.path.join(scratch, "shared")):
        os.symlink(shared, os.path.join(scratch, "shared"))
    cmd = ["cargo", "test", "--no-fail-fast"] + (["--test", "lib"] if a.integration_only else ["--workspace"])
    if a.filter:
        cmd += ["--", a.filter]
    chosen = [m for m in MUTATIONS if not a.only or m["name"] in a.only]
    results = []
    try:
        if not a.no_baseline:
            print(f"baseline: {' '.join(cmd)} in {wt}", flush=True)
            rc, out = run(cmd, wt, env, os.path.join(scratch, "baseline.log"))
            base_failed = set(FAILED.findall(out))
            if rc != 0 or base_failed:
                print(f"the unmutated suite fails ({sorted(base_failed) or 'exit ' + str(rc)}): fix that first")
                return 2
        for m in chosen:
            path = os.path.join(wt, m["file"])
            src = open(path).read()
            if src.count(m["old"]) != 1:
                print(f"{m['name']}: the text to mutate occurs {src.count(m['old'])} times in {m['file']}: update MUTATIONS")
                return 2
            open(path, "w").write(src.replace(m["old"], m["new"]))
            print(f"{m['name']}: {m['what']} ...", flush=True)
            rc, out = run(cmd, wt, env, os.path.join(scratch, f"{m['name']}.log"))
            open(path, "w").write(src)
            failed = sorted(set(FAILED.findall(out)))
            if rc != 0 and not failed:
                failed = ["(did not build or a test binary aborted: see the log)"]
            results.append((m, failed))
            print(f"  caught by {len(failed)} test(s)" if failed else "  NOT CAUGHT", flush=True)
    finally:
        if not a.keep:
            subprocess.call(["git", "-C", repo, "worktree", "remove", "--force", wt])
            shutil.rmtree(scratch, ignore_errors=True)
        else:
            print(f"kept {scratch}")
    print("\n| mutation | what it breaks | tests that fail |\n|---|---|---|")
    for m, failed in results:
        names = ", ".join(f"`{t}`" for t in failed) if failed else "**none**"
        print(f"| {m['name']} | {m['what']} | {names} |")
    return 0 if all(f for _, f in results) else 1


if __name__ == "__main__":
    sys.exit(main())
