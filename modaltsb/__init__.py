"""modaltsb: modal train–slab track–bridge dynamics with the pseudo-excitation method.

The pipeline, one subpackage per stage: ``case`` (TOML → frozen dataclasses) →
``structure`` (3D beam FE components) → ``reduction`` (Craig–Bampton synthesis) →
``vehicle`` + ``interaction`` (cars, contacts, irregularities) → ``solvers`` → results.
"""

__version__ = "0.1.0"

from modaltsb.case import Case, load_case  # noqa: E402
from modaltsb.convergence import convergence  # noqa: E402
from modaltsb.modes import modes  # noqa: E402
from modaltsb.results import open_result  # noqa: E402
from modaltsb.run import critical_speed, run  # noqa: E402

__all__ = ["__version__", "Case", "load_case", "modes", "run", "critical_speed", "open_result",
           "convergence"]
