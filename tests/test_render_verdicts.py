"""README's and the docs' verdicts are the committed reports' (``benchmarks/render_verdicts.py``): ``--check``
finds no difference on the committed files, and fails with a diff when a report's verdict changes under them."""

import importlib.util
import json
import math
import pathlib
import shutil
import subprocess
import sys

import numpy as np
import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "benchmarks" / "render_verdicts.py"
RESULTS = ROOT / "benchmarks" / "results"

pytestmark = pytest.mark.skipif(not RESULTS.is_dir(), reason="no benchmarks/results in this checkout")

#: what the script reads under benchmarks/results/, as globs
READ = [
    "*/report.json",
    "*/report/report.json",
    "*/comparison.csv",
    "*/report/comparison.csv",
    "*/claims_intervals.md",
    "mujoco-standard/table.md",
    "*/sweep/*/*/seed*/config.json",
    "reptile/half_cheetah_velocity_step*.txt",
]


def load_script():
    spec = importlib.util.spec_from_file_location("render_verdicts", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, module)  # dataclasses look their module up there
    spec.loader.exec_module(sys.modules[spec.name])
    return sys.modules[spec.name]


def check(root: pathlib.Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(SCRIPT), "--check", "--root", str(root)], capture_output=True, text=True, timeout=120
    )


@pytest.fixture
def copy(tmp_path):
    """The files the script reads and writes, copied into a repository of their own."""
    for name in ("README.md", "docs/experiments.md", "docs/reptile.md"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / name, tmp_path / name)
    shutil.copytree(ROOT / "sb3_meta" / "experiments" / "configs", tmp_path / "sb3_meta" / "experiments" / "configs")
    target = tmp_path / "benchmarks" / "results"
    for folder in RESULTS.iterdir():
        if folder.is_dir():
            (target / folder.name).mkdir(parents=True)
    for pattern in READ:
        for path in RESULTS.glob(pattern):
            (target / path.relative_to(RESULTS)).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(path, target / path.relative_to(RESULTS))
    return tmp_path


def test_check_passes_on_the_committed_files():
    result = check(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert result.stdout == ""


def test_a_copy_renders_the_same(copy):
    result = check(copy)
    assert result.returncode == 0, result.stdout + result.stderr


def test_a_changed_verdict_in_a_report_fails_the_check_with_a_diff(copy):
    path = copy / "benchmarks" / "results" / "navigation-uniform" / "report.json"
    report = json.loads(path.read_text())
    (claim,) = [c for c in report["claims"] if c["claim"] == "uniform +-0.5 converges on 5 of 5 seeds"]
    assert claim["verdict"] == "reproduced"
    claim["verdict"] = "not reproduced"
    path.write_text(json.dumps(report))
    result = check(copy)
    assert result.returncode == 1
    assert "-| `navigation-uniform` | uniform +-0.5 converges on 5 of 5 seeds |" in result.stdout  # docs/experiments.md
    assert "+| `navigation-uniform` | uniform +-0.5 converges on 5 of 5 seeds | 5 of 5 seeds converged" in result.stdout
    assert "**not reproduced** on +-0.3 (5 of 5, paper 3), +-0.5 (5 of 5, paper 5)" in result.stdout  # README
    # writing them fixes it
    subprocess.run([sys.executable, str(SCRIPT), "--root", str(copy)], check=True, capture_output=True, timeout=120)
    assert check(copy).returncode == 0


def test_a_changed_seed_value_changes_the_pooled_verdict(copy):
    path = copy / "benchmarks" / "results" / "navigation-teachers" / "report" / "report.json"
    report = json.loads(path.read_text())
    (cell,) = [r for r in report["summary"] if (r["distribution"], r["sampler"]) == ("pm0.5", "meta-adr")]
    cell["in_post_mean"] -= 20.0  # Meta-ADR's +-0.5 seeds 20 lower: the pooled difference below zero
    path.write_text(json.dumps(report))
    result = check(copy)
    assert result.returncode == 1
    assert "Meta-ADR better in distribution: **not reproduced** (better on 0 of 4" in result.stdout


def test_runs_of_other_settings_are_not_pooled(copy):
    path = copy / "sb3_meta" / "experiments" / "configs" / "navigation-teachers.yaml"
    config = yaml.safe_load(path.read_text())
    config["base"]["iterations"] = 100
    path.write_text(yaml.safe_dump(config))
    module = load_script()
    rows = {(row.box, row.part): row for row in module.pooled_claims(copy)}
    row = rows["pm0.5", "in"]
    assert row.pooled is None and "meta-adr: iterations differs" in row.differences
    # the committed run folders say 200: they differ from that config too
    assert any("seed0: iterations 200, expected 100" in d for d in row.differences)
    assert [label for label, _ in module.judged(row)] == ["navigation-meta-adr", "navigation-teachers"]
    assert rows["pm0.3", "in"].pooled is None and len(rows["pm0.3", "in"].parts) == 1  # one experiment: nothing to pool


def test_pooled_moments_are_those_of_the_union():
    module = load_script()
    rng = np.random.default_rng(0)
    a, b = rng.normal(-25, 5, size=5), rng.normal(-30, 3, size=7)
    cell = module.pooled([module.Cell(a.mean(), a.std(), 5), module.Cell(b.mean(), b.std(), 7)])
    union = np.concatenate([a, b])
    assert cell.n == 12
    assert math.isclose(cell.mean, union.mean(), rel_tol=1e-12)
    assert math.isclose(cell.std, union.std(), rel_tol=1e-12)


def test_the_pooled_plus_minus_half_verdict_is_the_welch_interval_of_the_ten_seeds():
    module = load_script()
    rows = {(row.box, row.part): row for row in module.pooled_claims(ROOT)}
    row = rows["pm0.5", "in"]
    assert row.differences == () and row.pooled is not None
    method, baseline, interval = row.pooled
    assert (method.n, baseline.n) == (10, 10)
    # navigation-teachers' per-seed values with navigation-meta-adr's mean and std: the same pooled moments
    teachers = json.loads((RESULTS / "navigation-teachers" / "report" / "report.json").read_text())
    (cell,) = [r for r in teachers["summary"] if (r["distribution"], r["sampler"]) == ("pm0.5", "meta-adr")]
    assert math.isclose(np.mean(cell["in_post_seeds"]), cell["in_post_mean"], rel_tol=1e-9)
    assert interval.low > 0 and module.verdict(interval) == "better"


def test_the_grid_of_an_unfinished_sweep_counts_its_finished_runs():
    module = load_script()
    cells = [
        {"distribution": "pm0.5", "sampler": "uniform", "seeds": 2},
        {"distribution": "pm0.5", "sampler": "meta-adr", "seeds": 0},
    ]
    unfinished = module.grid_of({"summary": cells, "missing": ["pm0.5/uniform/seed2", "pm0.5/meta-adr/seed0"]})
    assert unfinished.endswith("x uniform, meta-adr: 2 of 4 runs finished")
    cells[1]["seeds"] = 2
    assert module.grid_of({"summary": cells, "missing": []}).endswith("x uniform, meta-adr x 2 seeds")
