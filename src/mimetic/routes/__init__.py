"""Driver route modelling on road networks (Ziebart et al. 2008): the network source."""
