"""`stride.batch.ray` on a local Ray instance: 20 generated scenarios, each result checked against
a direct solve of the same scenario (same status, iterations, objective to 1e-9 relative: the same
single-threaded arithmetic in another process)."""
import os

import pytest

import stride

ray = pytest.importorskip("ray")


def test_ray_batch_matches_direct_solves(tmp_path):
    import stride.batch

    lib = stride.generate("walk:20", seed=21, ranges={"steps": [2, 3]})
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        table = stride.batch.ray(lib, out=str(tmp_path))
    finally:
        ray.shutdown()
    assert table.num_rows == 20
    rows = table.to_pylist()
    for s, row in zip(lib, rows):
        direct = stride.solve(s, single_thread=True)
        assert row["id"] == s.name
        assert row["status"] == direct.status
        assert row["iterations"] == direct.iterations
        assert row["objective"] == pytest.approx(direct.objective, rel=1e-9)
        assert os.path.isfile(tmp_path / s.name / "record.json")
    assert sum(r["converged"] for r in rows) >= 18, [r["status"] for r in rows]
