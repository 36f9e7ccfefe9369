# task representation: no task representation: single-task agent
name: single
