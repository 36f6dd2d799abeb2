"""Collecting episodes one at a time: :func:`~mimetic.collection.rollouts.rollout` for
demonstrations and DAgger rounds (evaluation, batched, lives in :mod:`mimetic.evaluation`)."""
