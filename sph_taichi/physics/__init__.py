"""Physics pieces as Taichi functions: kernels, equation of state, pair terms."""
