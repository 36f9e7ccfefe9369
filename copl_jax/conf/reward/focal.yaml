# focal reward on the denoised confidence map, Gaussian kernel
name: focal
