"""The Ray path against the local one at 2 workers: the same generated walks solved by
`stride.batch.local(jobs=2)` and by `stride.batch.ray` on `ray.init(num_cpus=2)`, median wall time
of `--repeat` runs each (Ray's start-up is outside the timing: a cluster is started once).

    python python/examples/batch_timing.py --count 40 --repeat 3
"""
import argparse
import statistics
import time

import ray

import stride
import stride.batch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--count", type=int, default=40)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args()
    lib = stride.generate(f"walk:{args.count}", seed=args.seed)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    stride.batch.ray(lib[:2])  # workers started and the module imported before timing
    times = {"local": [], "ray": []}
    for _ in range(args.repeat):
        t = time.perf_counter()
        a = stride.batch.local(lib, jobs=2)
        times["local"].append(time.perf_counter() - t)
        t = time.perf_counter()
        b = stride.batch.ray(lib)
        times["ray"].append(time.perf_counter() - t)
        for x, y in zip(a.column("objective").to_pylist(), b.column("objective").to_pylist()):
            assert abs(x - y) <= 1e-9 * (1 + abs(x)), (x, y)
    ray.shutdown()
    for k, v in times.items():
        m = statistics.median(v)
        print(f"{k:<6} median {m:.2f} s for {args.count} walks: {args.count / m / 2:.2f} scenarios/s/core  (runs: {', '.join(f'{x:.2f}' for x in v)})")
    print(f"ray / local: {statistics.median(times['ray']) / statistics.median(times['local']):.3f}")


if __name__ == "__main__":
    main()
