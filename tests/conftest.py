import os

# The test suite runs on CPU.
os.environ.setdefault("JAX_PLATFORMS", "cpu")

# XLA's persistent compilation cache: many tests (and their subprocesses, which inherit these variables) compile
# the same programs again, e.g. every `train` call of a resume test. The cache only skips repeated compilation;
# the compiled programs, and so the results, are the same.
import tempfile  # noqa: E402

os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(tempfile.gettempdir(), "marladona-test-xla-cache"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")

import gc  # noqa: E402

import pytest  # noqa: E402

# XLA:CPU maps every compiled kernel into memory, three mappings each, and a jitted function keeps its programs for
# as long as it lives (module-level functions with static arguments, for the whole session). An xdist worker that
# runs half the suite passes Linux's default limit of 65,530 mappings per process (vm.max_map_count), and the next
# compilation then crashes the worker with SIGSEGV or SIGABRT inside backend_compile_and_load. After a test that
# leaves more than this many mappings, the compiled programs are dropped; those needed again come back from the
# persistent cache above. test_env.py alone reaches about 30,000 mappings when nothing is dropped.
MAX_MAPPINGS = 15_000


def _mappings() -> int | None:
    """The number of memory mappings of this process, or None where /proc is absent (no such limit there)."""
    try:
        with open("/proc/self/maps") as f:
            return sum(1 for _ in f)
    except OSError:
        return None


@pytest.fixture(autouse=True)
def _release_compiled_programs():
    yield
    count = _mappings()
    if count is not None and count > MAX_MAPPINGS:
        import jax

        jax.clear_caches()
        gc.collect()


def load_bench(name: str):
    """``bench/<name>.py`` as a module (the benchmarks are scripts, not a package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).parents[1] / "bench" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture
def helios_bench():
    """``bench/helios_eval.py`` as a module."""
    return load_bench("helios_eval")
