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


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """Drop JAX's compiled programs after each test module.

    XLA:CPU maps every compiled kernel into memory, three mappings each, and a jitted function keeps its programs
    for as long as it lives; module-level functions with static arguments live for the whole session. One xdist
    worker that runs half the suite otherwise passes Linux's default limit of 65,530 mappings per process
    (vm.max_map_count), and the next compilation crashes the worker (SIGSEGV or SIGABRT inside
    backend_compile_and_load). Programs that a later module needs again come back from the persistent cache above.
    """
    yield
    import jax

    jax.clear_caches()
    gc.collect()
