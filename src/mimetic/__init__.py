"""mimetic: learning robot behaviour from demonstrations.

Import what you need from the subpackages; importing ``mimetic`` itself does no work:

* :mod:`mimetic.core` -- ``Trajectory`` and ``TrajectorySet``, configs, seeds as streams;
* :mod:`mimetic.tabular` -- sparse tabular MDPs, gridworld and ObjectWorld, planning;
* :mod:`mimetic.irl` -- apprenticeship learning, Maximum Entropy IRL (linear and deep), IRL
  metrics, Guided Cost Learning, GAIL and AIRL;
* :mod:`mimetic.envs` -- Gymnasium environments;
* :mod:`mimetic.policies` -- the policy interface, neural policies, checkpoints;
* :mod:`mimetic.training` -- the training core (one loop, one or many processes);
* :mod:`mimetic.reporting` -- the run directory every experiment writes, and figures.
"""

__version__ = "0.7.0"
