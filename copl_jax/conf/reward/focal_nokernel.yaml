# focal reward w/o kernel (kernel of ones)
name: focal_nokernel
