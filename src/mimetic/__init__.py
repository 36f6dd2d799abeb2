"""mimetic: learning robot behaviour from demonstrations.

Import what you need from the subpackages; importing ``mimetic`` itself does no work:

* :mod:`mimetic.core.types` -- ``Trajectory`` and ``TrajectorySet``;
* :mod:`mimetic.tabular` -- sparse tabular MDPs, gridworld and ObjectWorld, planning;
* :mod:`mimetic.irl` -- apprenticeship learning, Maximum Entropy IRL, IRL metrics;
* :mod:`mimetic.envs` -- Gymnasium environments;
* :mod:`mimetic.reporting.runs` -- the run directory every experiment writes.
"""

__version__ = "0.1.0"
