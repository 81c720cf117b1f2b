"""Fixtures shared by the whole suite, and how its tests spread over pytest-xdist workers.

Fixtures: robots loaded once, a run builder, and a calibration cache that lives in a
temporary folder of the session (never the user's cache).

Scheduling (``make test``: ``-n auto --dist loadgroup --no-loadscope-reorder``): the tests
of a file form one xdist group, run on one worker (its module fixtures are built once), but
in the files that took longest (:data:`HEAVY_FIRST`) only the tests that use a module- or
class-scoped fixture are grouped and every other test goes to whichever worker is free.
Those files are handed out first, longest first, so that no worker is left alone with a
long file at the end. Under xdist the controller compiles the numba
kernels into numba's on-disk cache while the workers collect and run tests
(:mod:`_numba_warm`), and a worker's first import of a kernel module waits until that
module is cached instead of compiling the same kernels itself.

Floating point: numpy's AVX-512 kernels (x86-64-v4) round ``sin``, ``cos``, ``exp`` and
others differently in the last bit from its AVX2 ones, and a closed loop carries that into
every later sample, so a value recorded on one x86-64 machine (a fingerprint, the README's
printed output, an alarm count on a fixed seed) would not hold on the other. The suite
sets ``NPY_DISABLE_CPU_FEATURES`` to the targets above x86-64-v3 before numpy is imported
(unless it is set already; names a machine lacks are ignored), for its own processes and
the children they start.
"""

from __future__ import annotations

import os

os.environ.setdefault("NPY_DISABLE_CPU_FEATURES", "X86_V4 AVX512_ICL AVX512_SPR")

from collections.abc import Iterator  # noqa: E402

import _numba_warm
import pytest
from factories import load_robot, make_run

from fdi.robot import Robot


@pytest.fixture(autouse=True, scope="session")
def _calibration_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Point ``FDI_CACHE_DIR`` at a session folder.

    Under pytest-xdist the workers of one session share it (the temporary folder all their
    own ones sit in): a fit one worker made is read by the others, and fits are written
    atomically (:class:`fdi.sim.fit.FitCache`).
    """
    old = os.environ.get("FDI_CACHE_DIR")
    if os.environ.get("PYTEST_XDIST_WORKER"):
        folder = tmp_path_factory.getbasetemp().parent / "fdi-cache"
        folder.mkdir(exist_ok=True)
    else:
        folder = tmp_path_factory.mktemp("fdi-cache")
    os.environ["FDI_CACHE_DIR"] = str(folder)
    yield
    if old is None:
        os.environ.pop("FDI_CACHE_DIR", None)
    else:
        os.environ["FDI_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def arm2dof() -> Robot:
    """The seed's 2-DOF arm (``urdf/arm2dof.urdf``)."""
    return load_robot("arm2dof")


@pytest.fixture(scope="session")
def ur5() -> Robot:
    """The example-robot-data UR5."""
    return load_robot("ur5")


@pytest.fixture(name="make_run")
def make_run_fixture():  # noqa: ANN201
    """:func:`factories.make_run`, the builder of hand-made runs."""
    return make_run


#: Test files in the order their tests are handed out first, the longest first: those whose
#: summed test durations came to 25 s or more in a default run on 2 workers at 75329f4
#: (under a load of 15, about five times their quiet durations); the files not listed
#: follow in collection order. The three heavy files whose runs have no diagnosis (they
#: import no numba kernel) lead, so that on a fresh clone both workers have tests to run
#: while the kernels compile.
HEAVY_FIRST = (
    "tests/campaign/test_campaign_crash.py",
    "tests/test_interrupt.py",
    "tests/campaign/test_campaign_dask.py",
    "tests/analysis/test_dataset_report.py",
    "tests/test_cli.py",
    "tests/campaign/test_campaign.py",
    "tests/io/test_live.py",
    "tests/ros2/test_ros2_diagnose.py",
    "tests/sim/test_identification.py",
    "tests/campaign/test_campaign_families.py",
    "tests/io/test_foxglove_layout.py",
    "tests/analysis/test_scoring.py",
    "tests/io/test_io.py",
    "tests/analysis/test_replay.py",
    "tests/detect/test_registry.py",
    "tests/sim/test_calibration_holdout.py",
    "tests/campaign/test_campaign_intensity.py",
    "tests/io/test_detector_channels.py",
    "tests/detect/test_calibrate.py",
    "tests/sim/test_calibration_kalman.py",
    "tests/test_fingerprints.py",
    "tests/test_imports.py",
    "tests/monitor/test_compiled.py",
    "tests/observers/test_kalman.py",
    "tests/analysis/test_residual_figures.py",
    "tests/campaign/test_dataset_report_cli.py",
    "tests/identify/test_identify_model.py",
    "tests/test_entry_points.py",
    "tests/test_typed_results.py",
    "tests/monitor/test_calibration_cache.py",
    "tests/detect/test_calibration_accuracy.py",
    "tests/sim/test_calibration_check.py",
    "tests/sim/test_scene.py",
    "tests/test_examples.py",
    "tests/identify/test_identify_holdout.py",
    "tests/sim/test_mismatch_runs.py",
    "tests/test_cli_report.py",
    "tests/analysis/test_figure_legibility.py",
    "tests/test_toml.py",
    "tests/identify/test_identify_fit.py",
    "tests/ros2/test_ros2_export.py",
    "tests/packaging/test_packaging.py",
    "tests/ros2/test_ros2_read.py",
)

#: Fixture scopes whose value the tests of one xdist group share.
_SHARED_SCOPES = frozenset({"module", "class", "package"})


def _shares_a_fixture(item: pytest.Item) -> bool:
    """Whether ``item`` uses a fixture (directly or through another) of a shared scope."""
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return False
    return any(defs and defs[-1].scope in _SHARED_SCOPES for defs in info.name2fixturedefs.values())


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Group the tests by file but for the free ones of heavy files; heavy files first."""
    root = config.rootpath
    rank = {name: i for i, name in enumerate(HEAVY_FIRST)}

    def path(item: pytest.Item) -> str:
        return item.path.relative_to(root).as_posix()

    for item in items:
        if path(item) not in rank or _shares_a_fixture(item):
            item.add_marker(pytest.mark.xdist_group(path(item)))
    # a stable sort: within a file (and a group) pytest's own order, fixtures' order, stays
    items.sort(key=lambda item: rank.get(path(item), len(rank)))


def pytest_configure(config: pytest.Config) -> None:
    """Under xdist, compile the numba kernels in the controller; wait for them in a worker."""
    _numba_warm.start(config)
    _numba_warm.install()


def pytest_unconfigure(config: pytest.Config) -> None:
    """Reap the compiling process (it has finished by the end of any session with tests)."""
    _numba_warm.stop(config)
