"""Learning algorithms that compose the layers below: behaviour cloning, DAgger, Diffusion
Policy and HYDRA training, and the store training job (inverse RL lives in
:mod:`mimetic.irl`)."""
