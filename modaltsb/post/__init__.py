"""Post-processing of result datasets: verdicts against the standards, reports, figures
and exports (``modaltsb report``, ``plot``, ``export``)."""
