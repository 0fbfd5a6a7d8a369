# A goal within the arm's reach, off the face's normal: the cube pushed 0.10 m ahead and
# 0.025 m to the side (14 degrees off the rear face's normal), from the paper's beta = 7.
beta: 7.0
goal_offset_m: [0.10, 0.025]
