"""Task-specific additions: goals of VMAS football, and ``drones``, a 3D quadrotor-swarm VMAS
scenario registered as the BenchMARL task ``vmas/drones``."""
