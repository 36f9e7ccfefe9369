# hunt a cow
name: hunt_cow
total_steps: 1000000  # the paper's budget per seed
