# hunt a pig
name: hunt_pig
total_steps: 1000000  # the paper's budget per seed
