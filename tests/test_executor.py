"""Scale-out: the same results from this process, a local process pool and a Dask cluster (LocalCluster)."""
import json
import shutil
from pathlib import Path

import pytest
from distributed import LocalCluster

from synth.certificate import BUILD_ONLY
from synth.cli import main
from synth.executor import open_executor, project_config
from synth.robust import robustness_report

SPECS = ["tests/data/integrating-third-order-lqr.yaml", "tests/data/small-pid.yaml"]  # an LQR and a PID, both quick


def _untimed(x):
    """A certificate without its build-only fields (timings and versions may depend on where it ran)."""
    assert "wall" not in json.dumps({k: v for k, v in x.items() if k != "timing"})
    return {k: v for k, v in x.items() if k not in BUILD_ONLY}


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        yield c


def test_monte_carlo_on_dask_equals_local(cluster, same_numbers):
    local = robustness_report("specs/ipmc1-position-pid.yaml", "controllers", "gain", 0.2, 60, 7)
    with open_executor(dask=cluster) as ex:
        assert ex.kind == "dask" and ex.workers == 2
        remote = robustness_report("specs/ipmc1-position-pid.yaml", "controllers", "gain", 0.2, 60, 7, executor=ex)
    with open_executor(jobs=2) as ex:
        pooled = robustness_report("specs/ipmc1-position-pid.yaml", "controllers", "gain", 0.2, 60, 7, executor=ex)
    same_numbers(remote, local)
    same_numbers(pooled, local)
    assert 0 < local["passed_members"] < 60  # a set that separates members, so the equality means something


def test_batch_compile_on_dask_writes_the_same_certificates(cluster, tmp_path, capsys, same_numbers, same_csv):
    common = ["--no-report", "--no-physical-limit", "--no-lock"]
    assert main(["compile", *SPECS, "--out", str(tmp_path / "local"), "--jobs", "1", *common]) == 0
    assert main(["compile", *SPECS, "--out", str(tmp_path / "dask"), "--dask", cluster.scheduler_address, *common]) == 0
    err = capsys.readouterr().err
    assert "Dask cluster at" in err
    for spec in SPECS:
        stem = Path(spec).stem
        a = json.loads((tmp_path / "local" / stem / "controller.json").read_text())
        b = json.loads((tmp_path / "dask" / stem / "controller.json").read_text())
        assert a["passed"]
        same_numbers(_untimed(a), _untimed(b))
        for sc in a["verification"]["scenarios"]:
            same_csv(tmp_path / "local" / stem / sc["csv"], tmp_path / "dask" / stem / sc["csv"])


def test_config_key_and_unreachable_scheduler(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "pyproject.toml").write_text('[tool.synth]\ndask = "tcp://127.0.0.1:9"\njobs = 2\ndask_timeout_s = 1\n')
    assert project_config() == {"dask": "tcp://127.0.0.1:9", "jobs": 2, "dask_timeout_s": 1}
    root = Path(__file__).resolve().parents[1]
    # [tool.synth] is the spec's project's: a spec of this project reads the table above
    (tmp_path / "specs").mkdir()
    shutil.copy(root / "specs/ipmc1-position-pid.yaml", tmp_path / "specs")
    code = main(["robust", "specs/ipmc1-position-pid.yaml", "--controllers", str(root / "controllers"),
                 "--samples", "2"])
    err = capsys.readouterr().err
    assert code == 2 and "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in err and "Traceback" not in err
    # ... and a spec of another project (this repository, whose pyproject.toml has no dask key) does not
    assert project_config(root / "specs") == {}
    code = main(["robust", str(root / "specs/ipmc1-position-pid.yaml"), "--controllers", str(root / "controllers"),
                 "--samples", "2"])
    err = capsys.readouterr().err
    assert code in (0, 1) and "Dask" not in err, err  # a verdict on the members, run in this process
