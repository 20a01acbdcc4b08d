import os

# The test suite runs on CPU.
os.environ.setdefault("JAX_PLATFORMS", "cpu")

# XLA's persistent compilation cache: many tests (and their subprocesses, which inherit these variables) compile
# the same programs again, e.g. every `train` call of a resume test. The cache only skips repeated compilation;
# the compiled programs, and so the results, are the same.
import tempfile  # noqa: E402

os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(tempfile.gettempdir(), "marladona-test-xla-cache"))
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.5")
