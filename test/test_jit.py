"""The kernels' compile settings: every module that defines kernels is warmed up at install."""

from __future__ import annotations

import re
import sys
from pathlib import Path

from ur5_smfc.core.jit import KERNEL_MODULES, warm_up

CORE = Path(__file__).resolve().parents[1] / "ur5_smfc" / "core"


def test_every_kernel_module_is_warmed_up_at_install() -> None:
    defining = {
        f"ur5_smfc.core.{p.stem}" for p in CORE.glob("*.py")
        if p.stem != "jit" and re.search(r"^@kernel\(", p.read_text(), re.MULTILINE)
    }
    assert defining and defining == set(KERNEL_MODULES)
    took = warm_up()
    assert list(took) == list(KERNEL_MODULES) and all(name in sys.modules for name in took)
    # the on-disk cache (numba's index files beside the sources) holds every module's kernels
    cached = {p.name.split(".", 1)[0] for p in (CORE / "__pycache__").glob("*.nbi")}
    assert {name.rsplit(".", 1)[1] for name in KERNEL_MODULES} <= cached, cached
