"""What runs leave behind: the run directory (:mod:`~mimetic.reporting.runs`), the study shell
with resumable cells (:mod:`~mimetic.reporting.study`), sweeps, markdown tables, figures,
provenance and the HTML reports. See docs/studies.md."""
