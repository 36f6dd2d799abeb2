"""Inverse reinforcement learning: apprenticeship learning (Abbeel & Ng 2004), MaxEnt IRL
(Ziebart et al. 2008) linear and deep (Wulfmeier et al. 2015), Guided Cost Learning (Finn et
al. 2016), GAIL (Ho & Ermon 2016) and AIRL (Fu et al. 2018), and the metrics of learned
rewards."""
