"""Plugins of another installed package, found through the ``fdi.*`` entry points.

The package is built and installed by pip into a folder of the test, as a user's
``pip install`` would; the ``fdi`` command then runs in a process that has it on
its path.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The plugin module: the detector of ``examples/custom_detector.py`` (its ``main`` runs only
#: as a script).
PLUGIN = (ROOT / "examples" / "custom_detector.py").read_text()


def _install(tmp: Path, name: str, entry_points: str, module: str = PLUGIN) -> Path:
    """Build and pip-install a one-module package declaring ``entry_points``; its site folder."""
    src = tmp / f"{name}-src"
    src.mkdir()
    (src / f"{name}.py").write_text(module)
    (src / "pyproject.toml").write_text(
        textwrap.dedent(
            f"""\
            [build-system]
            requires = ["setuptools>=61"]
            build-backend = "setuptools.build_meta"

            [project]
            name = "{name.replace("_", "-")}"
            version = "0.1"

            [tool.setuptools]
            py-modules = ["{name}"]

            """
        )
        + entry_points
    )
    site = tmp / "site"
    isolation = [] if importlib.util.find_spec("setuptools") is None else ["--no-build-isolation"]
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "-q", "--no-deps", *isolation, "--target",
         str(site), str(src)],
        check=True, capture_output=True, timeout=300,
    )  # fmt: skip
    return site


def _fdi(site: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    path = os.pathsep.join([str(site), str(ROOT)])
    return subprocess.run(
        [sys.executable, "-m", "fdi", *args],
        cwd=cwd,
        env={**os.environ, "PYTHONPATH": path},
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("plugin")
    return _install(
        tmp, "toy_fdi_peak", '[project.entry-points."fdi.detectors"]\npeak = "toy_fdi_peak:Peak"\n'
    )


def test_an_installed_detector_is_listed_and_named_in_a_scenario(site, tmp_path):
    done = _fdi(site, "detectors", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "peak       watches residual; statistic |z| (σ)" in done.stdout
    # a Python program gets it when a scenario names it (the table loads its group then)
    code = (
        "import fdi; d = fdi.Scenario.load('arm2dof-nominal').to_dict(); "
        "d['diagnosis']['detectors'] = ['cusum', 'peak']; "
        "print(fdi.Scenario.from_dict(d).diagnosis.detector_names)"
    )
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "'peak'" in done.stdout


#: A detector class without ``update``.
BROKEN = PLUGIN + textwrap.dedent(
    """

    class NoUpdate(fdi.Detector):
        def fit(self, z, dt, false_alarms_per_hour):
            return self
    """
)


def test_a_plugin_missing_a_method_is_one_line_naming_it(tmp_path):
    site = _install(
        tmp_path,
        "toy_fdi_bad",
        '[project.entry-points."fdi.detectors"]\nbad = "toy_fdi_bad:NoUpdate"\n',
        BROKEN,
    )
    done = _fdi(site, "detectors", cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip() == (
        "fdi: error: entry point bad = 'toy_fdi_bad:NoUpdate' in group fdi.detectors of "
        "package toy-fdi-bad 0.1: detector toy_fdi_bad.NoUpdate: does not define update "
        "(see fdi.Detector)"
    )


@pytest.mark.slow
def test_an_installed_detector_runs_and_logs_through_the_cli(site, tmp_path):
    scenario = tmp_path / "peak.toml"
    base = (ROOT / "datasets" / "arm2dof-nominal.toml").read_text()
    scenario.write_text(
        base.replace("[diagnosis]", '[diagnosis]\ndetectors = ["cusum", "peak"]', 1)
        if "[diagnosis]" in base
        else base + '\n[diagnosis]\ndetectors = ["cusum", "peak"]\n'
    )
    args = ["run", str(scenario), "--duration", "2", "--no-compare", "--no-figures"]
    done = _fdi(site, *args, "--out", str(tmp_path / "o"), "--fault",
                "actuator_bias:joint=2,t=1,size=5", cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr
    code = (
        "import sys, fdi; r = fdi.load_run(sys.argv[1]); print(r.detectors); "
        "print([e.message for e in r.events if e.message.startswith('peak:')][:1])"
    )
    log = next((tmp_path / "o").glob("*.mcap"))
    read = subprocess.run(
        [sys.executable, "-c", code, str(log)],
        env={**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(ROOT)])},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert read.returncode == 0, read.stderr
    assert "'peak'" in read.stdout.splitlines()[0]
    assert "peak: statistic" in read.stdout.splitlines()[1]
