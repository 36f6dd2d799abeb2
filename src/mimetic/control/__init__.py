"""Low-level controllers shared by experts and policies (pure functions): the waypoint
controller of HYDRA (:mod:`mimetic.control.waypoints`)."""
