"""Linear models of the closed loop: linearization at the grid vertices and TF conversion."""
