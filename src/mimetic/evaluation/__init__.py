"""Where policies are evaluated: N episodes in lockstep with one batched policy call per step
(:func:`~mimetic.evaluation.episodes.evaluate_policy`), task scores, the expert check, and
videos of rollouts. See docs/studies.md."""
