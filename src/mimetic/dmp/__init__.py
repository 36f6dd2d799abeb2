"""Movement primitives: discrete and rhythmic DMPs (Ijspeert et al. 2013), orientation DMPs on
quaternions (Ude et al. 2014), ProMPs (Paraschos et al. 2013), a DMP as a policy, execution on
a simulated arm, trajectory distances, and safetensors files."""
