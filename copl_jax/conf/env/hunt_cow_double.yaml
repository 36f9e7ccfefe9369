# hunt a cow
name: hunt_cow_double
total_steps: 1000000  # the paper's budget per seed
