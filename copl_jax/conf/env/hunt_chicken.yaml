# hunt a chicken
name: hunt_chicken
total_steps: 1000000  # the paper's budget per seed
