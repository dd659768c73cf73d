"""Accuracy tests run in float64; the library itself never flips this switch.

Compiled programs are shared by the processes of one test run — the pytest-xdist
workers, and the notebook kernels, command-line runs and multi-process sweeps the tests
start — through JAX's persistent compilation cache, in a folder made for the run and
removed after it: otherwise each worker compiles the same reconstruction solver and
simulation for itself (measured: one validation case 80 s with an empty cache, 44 s with
the programs another process had compiled). A ``JAX_COMPILATION_CACHE_DIR`` set by the
caller is used instead, and kept.
"""

import os
import shutil
import tempfile

import jax

jax.config.update("jax_enable_x64", True)

_OWN_CACHE = None  # the folder this process made (the controller), removed at the end


def pytest_configure(config):
    global _OWN_CACHE
    if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
        # set in the environment so that workers and subprocesses started later inherit it
        _OWN_CACHE = tempfile.mkdtemp(prefix="twqd-jax-tests-xla-cache-")
        os.environ["JAX_COMPILATION_CACHE_DIR"] = _OWN_CACHE
    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])


def pytest_unconfigure(config):
    if _OWN_CACHE is not None:
        shutil.rmtree(_OWN_CACHE, ignore_errors=True)
        os.environ.pop("JAX_COMPILATION_CACHE_DIR", None)


# The longest files first (measured on a fresh clone at f2e9a22, 2 cores, summed over each
# file's tests: test_histories 299 s, test_forensic 220 s, test_forward 138 s,
# test_forensic_guard 134 s, test_sweep 107 s; test_friction, test_inverse,
# test_integrate, test_figures and test_notebooks 54-58 s; the rest below 45 s): the
# parallel run hands out whole files in this order, then the others in collection order
# (--dist loadfile with --no-loadscope-reorder, pyproject.toml), so the short files fill
# in at the end instead of a long file running on alone.
LONGEST_FIRST = ("test_histories.py", "test_forensic.py", "test_forward.py",
                 "test_forensic_guard.py", "test_sweep.py", "test_friction.py",
                 "test_inverse.py", "test_integrate.py", "test_figures.py",
                 "test_notebooks.py")


def pytest_collection_modifyitems(session, config, items):
    def rank(item):
        name = os.path.basename(str(item.fspath))
        return LONGEST_FIRST.index(name) if name in LONGEST_FIRST else len(LONGEST_FIRST)

    items.sort(key=rank)  # stable: the order within a file is kept
