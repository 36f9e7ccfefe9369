# Focal[raw]: on the raw map, no denoising
name: focal_raw
