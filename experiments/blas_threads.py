"""One BLAS thread for a lockstep trial process.

A trial's linear algebra is small (9x9 filters, the SCP's per-knot blocks, a few 100-element products), but
OpenBLAS splits any product above its threshold over every core and keeps its worker threads spinning between
calls. On a 2-core machine running a campaign (or other work) that costs: the spinning worker takes ~5 % of a
core, and a split product waits for a worker the kernel has descheduled (a 120 x 120 product measured 65 us on
one thread, 4.8 ms on two with the other core busy). At this project's sizes one thread computes the same
numbers (the realistic campaign's trials.csv is identical either way); a large product (300 x 300 measured) can
differ in its last bits, its blocking changing with the thread count.

Set at run time through each loaded OpenBLAS's own ``*openblas_set_num_threads*`` (numpy and scipy each bundle
one), as threadpoolctl does, so it works whatever imported numpy first. An explicit ``OPENBLAS_NUM_THREADS`` (or
``OMP_NUM_THREADS``) in the environment is left alone; without OpenBLAS, or off Linux, this does nothing.
"""

from __future__ import annotations

import ctypes
import logging
import os

log = logging.getLogger(__name__)

# the setter's name in scipy-openblas (numpy's and scipy's wheels; 64-bit-integer builds add "64_") and in a
# plain OpenBLAS
_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads", "openblas_set_num_threads64_",
            "openblas_set_num_threads")


def loaded_openblas_libraries() -> list[str]:
    """Paths of the OpenBLAS shared libraries mapped into this process (Linux; empty elsewhere)."""
    try:
        with open("/proc/self/maps", encoding="utf-8", errors="replace") as f:
            lines = f.read().splitlines()
    except OSError:
        return []
    paths = {line.split(None, 5)[-1] for line in lines if line.count(" ") >= 5}
    return sorted(p for p in paths if p.startswith("/") and "openblas" in os.path.basename(p).lower())


def limit_blas_threads(n: int = 1) -> int:
    """Run every loaded OpenBLAS on ``n`` threads, unless the environment chose; the number of libraries set."""
    if "OPENBLAS_NUM_THREADS" in os.environ or "OMP_NUM_THREADS" in os.environ:
        return 0
    done = 0
    for path in loaded_openblas_libraries():
        try:
            lib = ctypes.CDLL(path)      # already loaded: the same library, not a second copy
        except OSError:
            continue
        for name in _SETTERS:
            setter = getattr(lib, name, None)
            if setter is not None:
                setter.argtypes, setter.restype = [ctypes.c_int], None
                setter(int(n))
                done += 1
                break
        else:
            log.debug("no thread setter in %s", path)
    return done
