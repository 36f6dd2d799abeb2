"""The studies behind ``mimetic run NAME``: one module per experiment, each a typed config and
a ``run`` on the study shell (:mod:`mimetic.reporting.study`). Experiments never import one
another or the benchmarks."""
