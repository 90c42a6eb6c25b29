"""cProfile of the default case by PEM over its first steps, one worker (not a test).

    python benchmarks/profile_pem.py [STEPS]     default 40 steps

The four blocks of 200 complex columns run one after the other in this process, so the
profile shows every block step; it prints the wall time and the 30 functions with the
most own time.  docs/performance.md (fourth round) quotes its numbers.
"""

import cProfile
import pstats
import sys
import time

from modaltsb.case import load_case
from modaltsb.solvers.pem import run_pem


def main(steps: int = 40) -> None:
    """Profile ``steps`` steps of the default PEM and print the table."""
    case = load_case(overrides={"analysis.method": "pem", "analysis.workers": 1,
                                "analysis.duration": steps * 0.0005})
    t = time.perf_counter()
    prof = cProfile.Profile()
    prof.enable()
    run_pem(case)
    prof.disable()
    print(f"wall {time.perf_counter() - t:.1f} s")
    pstats.Stats(prof).sort_stats("tottime").print_stats(30)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 40)
