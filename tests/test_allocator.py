"""The runner's allocator setting: glibc keeps freed blocks for reuse, and timing.json says whether it did."""

import json
import platform

import pytest
from runner_tiny import make_dataset

from benchmark.allocator import keep_freed_memory, keeps_freed_memory
from benchmark.run import main as run_main


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return make_dataset(tmp_path_factory.mktemp("tiny") / "data", n_images=2)


def test_keep_freed_memory_takes_effect_on_glibc_and_is_remembered():
    took = keep_freed_memory()
    assert keeps_freed_memory() is took
    if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":
        assert took
    assert keep_freed_memory() is took  # a second call changes nothing


def test_the_runner_cli_records_the_allocator_setting(tiny, tmp_path):
    out = tmp_path / "run"
    assert run_main(["--method", "hough", "--data", str(tiny), "--out", str(out), "--quiet"]) == 0
    timing = json.loads((out / "timing.json").read_text())
    assert timing["malloc_keeps_freed_memory"] is keeps_freed_memory()
