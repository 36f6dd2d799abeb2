"""Learning algorithms that compose the layers below: behaviour cloning, DAgger, Diffusion
Policy and HYDRA training, the store training job, and the continuous inverse-RL loop."""
