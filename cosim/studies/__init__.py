"""Studies: many co-simulations of the variants (the benchmark of every variant
at every operating point, with its robustness cases)."""
