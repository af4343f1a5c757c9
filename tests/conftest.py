import os

import pytest

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("MPLBACKEND", "Agg")
# the CLI keeps compiled programs on disk (reload.cli); tests that want it say so
os.environ.setdefault("RELOAD_JAX_CACHE", "0")
# Most of the suite's time is XLA compiling the same programs again: in both xdist
# workers, in each run of a test and its resume, and in every subprocess the tests
# start (the CLI, the examples, Ray's trial workers as far as Ray passes the
# environment on). One persistent compilation
# cache for all of them, through JAX's own environment variables (read when jax is
# imported, here and in every child process), shares them. A cached program is the
# same executable, so no result changes.
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(
    os.environ.get("TMPDIR", "/tmp"), "reload-test-jax-cache"))
# Every program, however quick to compile: with the CLI's threshold of 0.2 s
# (reload.cli) a warm run still compiled the programs under it, 192 s of the warm
# suite's CPU time in its two workers alone (jax.monitoring's backend_compile events,
# 2026-12-25).
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")


# ---------------------------------------------------------------- scheduling
# With pytest-xdist (`-n auto --dist loadgroup`, the README's command) the tests run
# on every core, each worker taking the next unit of work when it is free. Two
# things keep the cores busy to the end: the slowest tests come first (longest
# first: no worker is left alone with a long test at the end), and each module whose
# tests share a module-scoped fixture is one unit (its fixture is built once). The
# list is by measured duration (a CI run's --durations), slowest first; a test not
# in it keeps its place after them.
SLOW_FIRST = (
    "tests/test_reproduce.py",  # the pipeline at the tests' budget
    "tests/test_faults.py",  # one uninterrupted run, then kills, signals, full disks
    "tests/test_headline.py",  # 1000 episodes of two policies
    "tests/test_sweep.py::test_sweep_four_trials_exports_best",
    "tests/test_sweep.py::test_one_sweep_through",  # five sweep runs, each starting Ray
    "tests/test_planner.py",
    "tests/test_set_ppo.py",
    "tests/test_behaviour.py",
    "tests/test_detector.py",
    "tests/test_beyond.py",
    "tests/test_train.py",
    "tests/test_render.py",
    "tests/test_map_obs.py",
)
ONE_UNIT = {"test_reproduce.py", "test_faults.py", "test_planner.py", "test_set_ppo.py",
            "test_behaviour.py", "test_beyond.py", "test_render.py", "test_packaging.py"}


def pytest_collection_modifyitems(config, items):
    import pytest

    def rank(item):
        for i, prefix in enumerate(SLOW_FIRST):
            if item.nodeid.startswith(prefix):
                return i
        return len(SLOW_FIRST)

    items.sort(key=rank)  # stable: within a rank, the collection's order
    for item in items:
        module = item.nodeid.split("::")[0].rsplit("/", 1)[-1]
        if module in ONE_UNIT:
            item.add_marker(pytest.mark.xdist_group(module))


# ---------------------------------------------------------------- full disks
class SmallDisks:
    """tmpfs file systems mounted for a test and filled to ``ENOSPC`` (root only; the
    test is skipped where mounting is not allowed); unmounted after it."""

    def __init__(self, tmp_path):
        self.tmp_path, self.mounted = tmp_path, []

    def mount(self, mib: int):
        import subprocess

        mnt = self.tmp_path / f"disk{len(self.mounted)}"
        mnt.mkdir()
        try:
            r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={mib}m", "tmpfs",
                                str(mnt)], capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired) as e:
            pytest.skip(f"cannot mount a tmpfs to fill: {e}")
        if r.returncode != 0:
            pytest.skip(f"cannot mount a tmpfs to fill (needs root): {r.stderr.strip()}")
        self.mounted.append(mnt)
        return mnt

    @staticmethod
    def fill(disk, leave_pages: int = 0):
        """Fill ``disk`` to ENOSPC with a filler file, then free ``leave_pages`` pages;
        returns the filler."""
        import errno

        filler = disk / "filler"
        with open(filler, "wb", buffering=0) as f:
            try:
                while True:
                    f.write(b"\0" * 65536)
            except OSError as e:
                assert e.errno == errno.ENOSPC
        try:  # the last pages a 64 KiB write could not take
            with open(filler, "ab", buffering=0) as f:
                while True:
                    f.write(b"\0" * 4096)
        except OSError as e:
            assert e.errno == errno.ENOSPC
        os.truncate(filler, max(filler.stat().st_size - leave_pages * 4096, 0))
        return filler

    def unmount_all(self):
        import subprocess

        for mnt in self.mounted:
            subprocess.run(["umount", "-l", str(mnt)], capture_output=True, timeout=30)


@pytest.fixture
def small_disks(tmp_path):
    """A :class:`SmallDisks` for the test; what it mounted is unmounted after it."""
    disks = SmallDisks(tmp_path)
    try:
        yield disks
    finally:
        disks.unmount_all()
