"""The bottom layer, imported by everything and importing nothing of mimetic: trajectories
(:mod:`~mimetic.core.types`), seeds as streams (:mod:`~mimetic.core.seeding`), intervals and
significance (:mod:`~mimetic.core.statistics`), the executor every fan-out runs on
(:mod:`~mimetic.core.executor`), config checks, optional extras, crash-safe file writes."""
