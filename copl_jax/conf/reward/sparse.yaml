# environment reward only
name: sparse
