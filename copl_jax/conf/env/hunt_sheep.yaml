# hunt a sheep
name: hunt_sheep
total_steps: 1000000  # the paper's budget per seed
