"""`corridor bench` on a tiny preset: the files and fields the README and CI rely on."""
import json

import numpy as np
import pytest

from cli.main import main
from planner import PlanError
from planner.bench import make_config, markdown_table, summarise

FIELDS = {"algorithm", "scene", "run", "seed", "cost", "feasible", "length", "lower_bound",
          "min_clearance", "evaluations", "wall_s"}


def test_bench_writes_results_and_table(tmp_path, capsys):
    out = tmp_path / "bench"
    rc = main(["bench", "--scenes", "scene1", "--algorithms", "gspsode,pso", "aco", "--runs", "2",
               "--population", "8", "--iterations", "3", "--waypoints", "4", "--out", str(out), "--quiet"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "| gspsode |" in printed and "| aco |" in printed
    records = json.loads((out / "results.json").read_text())
    assert len(records) == 3 * 2
    for r in records:
        assert FIELDS <= set(r), FIELDS - set(r)
        assert r["scene"] == "scene1" and r["evaluations"] == 8 * 3 * 6  # P x I per leg, 6 legs
        assert len(r["curve"]) == 3 and r["curve"][-1] == pytest.approx(r["cost_legs"])
        assert r["init"] == "random"  # the paper's protocol unless asked
        assert r["lower_bound"] == pytest.approx(71.21, abs=0.05)  # scene 1's grid reference
        assert r["length"] >= r["lower_bound"] - 0.5  # nothing much shorter than the reference
        assert r["min_clearance_exact"] <= r["min_clearance"] + 1e-9  # exact is never looser
    # paired seeds: run r has seed r for every algorithm
    assert sorted({(r["run"], r["seed"]) for r in records}) == [(0, 0), (1, 1)]
    table = (out / "table.md").read_text()
    assert "### scene1" in table and "71.21 m" in table
    for a in ("gspsode", "pso", "aco"):
        assert f"| {a} |" in table
    assert (out / "convergence-scene1.png").stat().st_size > 1000


def test_bench_is_reproducible_and_summary_is_right(tmp_path):
    from planner.bench import run_benchmark

    cfg = make_config(scenes=["scene2"], algorithms=["ga", "spso"], runs=2, population=6, iterations=2, waypoints=3)
    a = run_benchmark(cfg)
    b = run_benchmark(cfg)
    assert [r["cost"] for r in a["records"]] == [r["cost"] for r in b["records"]]
    s = summarise(a["records"])["scene2"]
    for alg in ("ga", "spso"):
        costs = np.array([r["cost"] for r in a["records"] if r["algorithm"] == alg])
        st = s["algorithms"][alg]
        assert st["best"] == costs.min() and st["mean"] == pytest.approx(costs.mean())
        assert st["std"] == pytest.approx(costs.std(ddof=1))
    assert s["lowest_mean"] == min(s["algorithms"], key=lambda k: s["algorithms"][k]["mean"])
    text = markdown_table(a)
    assert ("GSPSODE" not in text)  # no verdict line without gspsode in the run


def test_bench_rejects_bad_options(tmp_path, capsys):
    with pytest.raises(PlanError, match="unknown algorithm"):
        make_config(algorithms=["simulated-annealing"])
    with pytest.raises(PlanError, match="runs"):
        make_config(runs=0)
    assert main(["bench", "--scenes", "nowhere", "--runs", "1", "--population", "4", "--iterations", "1",
                 "--quiet", "--out", str(tmp_path / "b")]) == 2
    assert "nowhere: not a scene" in capsys.readouterr().err
    assert not (tmp_path / "b").exists()  # nothing written for a bad request
