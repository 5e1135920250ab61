# Panda whiteboard drawing: a pen 0.1 m beyond the flange draws a 0.2 x 0.16 m rounded rectangle on a
# board lying at z = 0.30 m; the pen tip must stay within 1 cm of the board's plane, and a new
# keep-out (a 2.5 cm ball on the far edge) must be drawn around. The board's solid is not an
# obstacle (the pen touches it); the table 0.1 m below is. Base frame, metres.
robot:
  model: panda
  tool: [0.0, 0.0, 0.1]
  joint_margin: 0.05
  tool_safe_set:
    stay_inside:
      - {type: halfspace, normal: [0, 0, 1], offset: 0.31}
      - {type: halfspace, normal: [0, 0, -1], offset: -0.29}
    avoid:
      - {type: sphere, center: [0.55, 0.0, 0.30], radius: 0.025}
    blend: 0.001
    margin: 0.001
demonstration: {file: panda_drawing_joints.csv}
safe_set:
  avoid:
    - {type: box, center: [0.45, 0.0, 0.15], half_extents: [0.2, 0.3, 0.05]}  # the table, top at 0.2 m
  blend: 0.002
  margin: 0.002
solver: {time_limit: 10}
