"""Demonstrations on disk: the HDF5 demonstration store (:mod:`~mimetic.data.store`), its
importers and exporters (robomimic, LeRobot, Minari, diffusion_policy zarr), LASA, the sequence
windows every neural policy trains on, and normalisation statistics."""
