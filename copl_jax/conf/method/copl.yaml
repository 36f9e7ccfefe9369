# task representation: confidence map of the target word (COPL)
name: copl
