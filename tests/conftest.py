import os

# The test suite runs on CPU.
os.environ.setdefault("JAX_PLATFORMS", "cpu")
