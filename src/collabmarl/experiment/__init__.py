"""BenchMARL experiments with COLLAB: the task wrapper, naming, and building from Hydra."""
