#!/usr/bin/env python3
"""Lines of code of each suite problem: the stride definition (ocp/src/suite/problems.rs, from `pub fn`
through the problem and its starting point, without comments, blank lines and the source / optimum
records) against the CasADi one (scripts/suite_casadi.py, the problem's function, without comments,
blank lines and docstrings; it calls the script's shared transcription `ocp()`, counted apart).

    python3 scripts/suite_lines.py        # prints a Markdown table
"""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def code(lines):
    """Lines that are neither blank nor comments."""
    return [l for l in lines if l.strip() and not l.strip().startswith(("//", "#"))]


def count(lines):
    """(lines, characters other than white space) of the code lines: the characters do not depend
    on how a formatter wraps them (rustfmt breaks a builder chain at every call)."""
    c = code(lines)
    return len(c), sum(len("".join(l.split())) for l in c)


def rust_problems(text):
    out = {}
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        m = re.match(r"pub fn (\w+)\(n: usize\) -> SuiteProblem \{", lines[i])
        if not m:
            i += 1
            continue
        body = [lines[i]]
        j = i + 1
        while not re.match(r"\s*let (mut )?guess", lines[j]):
            body.append(lines[j])
            j += 1
        # The guess statement, then any loop that edits the guess.
        while True:
            body.append(lines[j])
            if lines[j].rstrip().endswith(";"):
                break
            j += 1
        j += 1
        if lines[j].strip().startswith("for ") and "guess" in lines[j]:
            indent = len(lines[j]) - len(lines[j].lstrip())
            while True:
                body.append(lines[j])
                if lines[j].rstrip() == " " * indent + "}":
                    break
                j += 1
        out[m.group(1)] = count(body)
        i = j
    return out


def python_problems(text):
    out = {}
    lines = text.splitlines()
    starts = [i for i, l in enumerate(lines) if l.startswith("def ")] + [len(lines)]
    for a, b in zip(starts, starts[1:]):
        name = re.match(r"def (\w+)\(", lines[a]).group(1)
        body = [l for l in lines[a:b] if not l.startswith("if __name__")]
        body = [l for l in body if not l.strip().startswith(('"""', "'''"))]
        out[name] = count(body)
    return out


def main():
    rust = rust_problems((ROOT / "ocp/src/suite/problems.rs").read_text())
    py = python_problems((ROOT / "scripts/suite_casadi.py").read_text())
    alias = {"bryson_denham_two_phases": "two_phases"}
    first = (ROOT / "README.md").read_text().split("```rust\n", 1)[1].split("```", 1)[0]
    first_py = (ROOT / "scripts/first_example_casadi.py").read_text().split('"""', 2)[2]
    print("| problem | stride lines | CasADi lines | stride chars | CasADi chars |")
    print("|---|---|---|---|---|")
    (a, b), (c, d) = count(first.splitlines()), count(first_py.splitlines())
    print(f"| README's first example (whole program vs scripts/first_example_casadi.py) | {a} | {c} | {b} | {d} |")
    for name, (r, rc) in rust.items():
        p = py.get(alias.get(name, name))
        if name == "bryson_denham_two_phases":
            p = None  # the CasADi script reuses the one-phase problem (the same discrete problem)
        pl, pc = p if p is not None else ("-", "-")
        print(f"| {name.replace('_', '-')} | {r} | {pl} | {rc} | {pc} |")
    hl, hc = py["ocp"]
    print(f"| (CasADi's shared transcription `ocp()` the problems above call) | - | {hl} | - | {hc} |")

if __name__ == "__main__":
    main()
