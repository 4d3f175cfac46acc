# ---------------------------------------------------------------------------
# FMU tests section (tests/test_core.py, tests/test_fmus.py, tests/compliance/)
#
# - makes the repo root and fmu_sources importable when the project is not
#   installed (guarded: only if ``import auvppc`` fails);
# - puts tests/compliance on sys.path for the shared harness ``fmi_harness``;
# - builds the four FMUs ONCE per session into a temporary directory
#   (``fmu_dir``) and extracts each ONCE (``fmu_models``), so that every test
#   reuses the same shared libraries (each extra extracted copy of a pythonfmu
#   binary is one more library whose exit handler can misbehave, see
#   fmi_harness's module docstring).
#
# Under pytest-xdist (``-n``, in addopts) the session builds below run once
# per test run, not once per worker: see ``built_once``.  Extraction stays per
# worker, since each worker process loads its own copy of the libraries.
# ---------------------------------------------------------------------------
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

_TESTS = Path(__file__).resolve().parent
_ROOT = _TESTS.parent

try:
    import auvppc  # noqa: F401
except ImportError:
    for _p in (_ROOT / "fmu_sources", _ROOT):
        if str(_p) not in sys.path:
            sys.path.insert(0, str(_p))

if str(_TESTS / "compliance") not in sys.path:
    sys.path.insert(0, str(_TESTS / "compliance"))


_OWN_FMU_DIR = "_COSIM_TEST_FMU_DIR"  # the COSIM_FMU_DIR this conftest set (inherited by xdist workers)


def pytest_configure(config):
    """No test builds into the checkout's ``artifacts/fmus`` (which two xdist workers could write at
    once, and which is the user's): a test that resolves the project's FMUs without naming a
    directory gets one of its own process's (tests that need the default unset it themselves).  A
    COSIM_FMU_DIR the user set is kept."""
    if "COSIM_FMU_DIR" not in os.environ or os.environ.get(_OWN_FMU_DIR) == os.environ["COSIM_FMU_DIR"]:
        import tempfile

        worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
        d = tempfile.mkdtemp(prefix=f"cosim-test-fmus-{worker}-")
        os.environ["COSIM_FMU_DIR"] = os.environ[_OWN_FMU_DIR] = d
        config._cosim_own_fmu_dir = d


def pytest_unconfigure(config):
    d = getattr(config, "_cosim_own_fmu_dir", None)
    if d is not None:
        import shutil

        shutil.rmtree(d, ignore_errors=True)  # the one directory pytest_configure made


def built_once(tmp_path_factory, name: str, build: Callable[[Path], object]) -> Path:
    """A directory filled by ``build(dest)`` once per test run, also across pytest-xdist workers.

    Without xdist it is a fresh ``tmp_path_factory.mktemp(name)``.  Under xdist every worker has its own base
    temporary directory, all of them inside one directory of this run; the first worker to get the file lock
    ``<name>.lock`` there builds into its own ``mktemp(name)`` and then writes that path to ``<name>.json``, and the
    other workers wait on the lock and read it.  A build that fails writes nothing, so the next worker tries again
    and fails with its own error.  The users of these directories only read them.

    Parameters
    ----------
    tmp_path_factory : pytest.TempPathFactory
        The session's factory.
    name : str
        The directory's name, also the name of its lock and pointer files.
    build : callable
        Fills the directory it is given.

    Returns
    -------
    Path
        The filled directory.
    """
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        dest = tmp_path_factory.mktemp(name)
        build(dest)
        return dest
    from filelock import FileLock

    run = tmp_path_factory.getbasetemp().parent       # one per xdist run, shared by its workers
    pointer = run / f"{name}.json"
    with FileLock(str(run / f"{name}.lock")):
        if pointer.is_file():
            return Path(json.loads(pointer.read_text())["dest"])
        dest = tmp_path_factory.mktemp(name)
        build(dest)
        pointer.write_text(json.dumps({"dest": str(dest), "worker": os.environ["PYTEST_XDIST_WORKER"]}))
    return dest


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """The FMUs, built once per test run with ``cosim.build.build_all``."""
    from cosim.build import build_all

    return built_once(tmp_path_factory, "fmus", build_all)


@pytest.fixture(scope="session")
def fmu_models(fmu_dir, tmp_path_factory):
    """``{model name: fmi_harness.Model}``, each FMU extracted once."""
    import fmi_harness

    root = tmp_path_factory.mktemp("unzipped")
    return {m: fmi_harness.Model(fmu_dir / f"{m}.fmu", root / m) for m in fmi_harness.MODELS}


# ---------------------------------------------------------------------------
# Master tests section (tests/test_master.py, tests/test_system.py)
#
# - makes the repo root importable (for ``cosim``) when not installed;
# - builds the toy FMUs of tests/toyfmus ONCE per session (``toy_fmu_dir``).
# ---------------------------------------------------------------------------
import sys as _sys  # noqa: E402
from pathlib import Path as _Path  # noqa: E402

import pytest as _pytest  # noqa: E402

_MASTER_TESTS = _Path(__file__).resolve().parent
if str(_MASTER_TESTS.parent) not in _sys.path:
    _sys.path.insert(0, str(_MASTER_TESTS.parent))

TOY_MODELS = ("ToySource", "ToyGain", "ToyIntegrator")


@_pytest.fixture(scope="module")
def cli_env(fmu_dir, tmp_path_factory) -> dict[str, str]:
    """The environment of a ``python -m cosim`` child: this session's FMUs (``COSIM_FMU_DIR``), the
    Agg backend, a TMPDIR of the module's own, and no ``CI`` (whose defaults are not the user's)."""
    import os

    env = dict(os.environ, COSIM_FMU_DIR=str(fmu_dir), MPLBACKEND="Agg",
               TMPDIR=str(tmp_path_factory.mktemp("tmpdir")))
    env.pop("CI", None)
    return env


@_pytest.fixture(scope="module")
def session_fmus(fmu_dir):
    """``COSIM_FMU_DIR`` set to the session's FMUs for a module (its command-line calls in this
    process and bare FMU names resolve to them: built once, never the checkout's artifacts/)."""
    with _pytest.MonkeyPatch.context() as mp:
        mp.setenv("COSIM_FMU_DIR", str(fmu_dir))
        yield fmu_dir


@_pytest.fixture(scope="session")
def toy_fmu_dir(tmp_path_factory) -> _Path:
    """A directory with ToySource.fmu, ToyGain.fmu and ToyIntegrator.fmu (pythonfmu)."""
    from pythonfmu.builder import FmuBuilder

    def build(dest: _Path) -> None:
        for model in TOY_MODELS:
            FmuBuilder.build_FMU(_MASTER_TESTS / "toyfmus" / f"{model}.py", dest=dest)

    return built_once(tmp_path_factory, "toyfmus", build)


# ---------------------------------------------------------------------------
# C corpus section (tests/cfmus; for the checker, engine and crash tests)
#
# - builds the C FMUs of tests/cfmus ONCE per session (``cfmu_fmus``), loaded
#   by path as ``cfmus_build`` so that no ``tests`` package is needed;
# - skips (with the reason) when there is no C compiler.
# ---------------------------------------------------------------------------
import importlib.util as _ilu  # noqa: E402


def load_cfmus_build():
    """``tests/cfmus/build.py`` as a module (``build``, ``build_all``, ``MODELS``, ``find_cc``)."""
    if "cfmus_build" in _sys.modules:
        return _sys.modules["cfmus_build"]
    spec = _ilu.spec_from_file_location("cfmus_build", _MASTER_TESTS / "cfmus" / "build.py")
    mod = _ilu.module_from_spec(spec)
    _sys.modules["cfmus_build"] = mod  # dataclasses resolve their module by name
    spec.loader.exec_module(mod)
    return mod


@_pytest.fixture(scope="session")
def cfmu_fmus(tmp_path_factory) -> dict[str, _Path]:
    """``{model identifier: .fmu}`` of the C corpus (Gain2, Gain3, ..., ExitFree2), built once per test run."""
    b = load_cfmus_build()
    if b.find_cc() is None:
        _pytest.skip("the C test FMUs need a C compiler (cc or gcc, or $CC)")
    dest = built_once(tmp_path_factory, "cfmus", b.build_all)
    # the same table and file names as build_all's result
    return {i: dest / f"{i}.fmu" for i in (m.identifier(v) for m in b.MODELS.values() for v in m.versions)}


@_pytest.fixture(scope="session")
def cfmus_build():
    """The corpus builder module ``tests/cfmus/build.py`` (its ``MODELS`` table, ``build``, ``build_all``)."""
    return load_cfmus_build()
