# Focal[delta]: change of the focal reward since the previous step
name: focal_delta
