# Panda block stacking: a block is taught picked from the table and placed on a stack of two; in the
# new scene the stack has three blocks, so the goal is 5 cm higher (the pose over it printed by
# make_joint_demonstrations.py), and a new 0.24 m block stands on the table in the way. The whole
# arm, the hand and its closed fingers included, must stay clear of the table, the stack and the
# new block (the carried block is not modelled). Base frame, metres.
robot: {model: panda, joint_margin: 0.05}
demonstration: {file: panda_block_stacking_joints.csv}
goal: [0.2136, -0.0907, 0.2311, -2.0212, 0.0682, 2.0711, 0.785]
safe_set:
  avoid:
    - {type: box, center: [0.5, 0.0, 0.1], half_extents: [0.2, 0.5, 0.1]}            # the table, top at 0.2 m
    - {type: box, center: [0.5, 0.25, 0.275], half_extents: [0.025, 0.025, 0.075]}   # the stack of three
    - {type: box, center: [0.5, 0.0, 0.32], half_extents: [0.025, 0.025, 0.12]}      # the new block
  blend: 0.005
  margin: 0.005
