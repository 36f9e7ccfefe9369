# UPPER BOUND: confidence maps from ground-truth segmentation, not from the model; for experiments only
name: oracle
path: null
