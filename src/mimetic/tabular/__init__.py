"""Finite MDPs with sparse transitions (:mod:`~mimetic.tabular.mdp`), the gridworld of Abbeel &
Ng 2004 and the ObjectWorld of Levine et al. 2011, (soft) value iteration and visitation
frequencies, tabular policies and their demonstrators."""
