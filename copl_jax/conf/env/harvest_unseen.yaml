# harvest water; shear a mushroom cow; collect sand; collect dirt
name: harvest_unseen
total_steps: 1500000  # the paper's budget per seed
