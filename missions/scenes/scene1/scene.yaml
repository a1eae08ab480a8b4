# Scene 1: a two-level corridor joined by a staircase the UAV must fly down to inspect.
# Geometry units: metres, ENU (x east = along the tunnel, y north = across, z up).
# rooms: the tunnel's free inner volume as a union of boxes; obstacles: solid fittings.
# cylinder "centre" gives the two coordinates off its axis in x, y, z order (axis x: y, z).
name: scene1
description: >
  Two-level concrete corridor, 75 m long and 3 m wide: an upper level (3.5 m high), a
  10-step staircase dropping 3 m, and a lower level whose 0.5 m-high ceiling step at the stair
  foot forces the UAV to descend over the stairs. Pipes and cable trays along the walls, tray
  supports, a fire extinguisher, a ceiling ventilation fan, a column and a fire box below.
resolution: 0.1
safety_distance: 0.5
uav_radius: 0.25
start: [2.0, 1.5, 1.5]
inspection_points:
  - [18.0, 1.5, 1.6]
  - [32.0, 1.5, 1.3]
  - [40.0, 1.5, 0.3]
  - [52.0, 1.5, -1.5]
  - [65.0, 1.4, -1.8]
end: [73.0, 1.5, -1.5]
geometry:
  seed: 1
  point_spacing: 0.05
  noise_std: 0.01
  rooms:
    - {min: [0.0, 0.0, 0.0], max: [45.0, 3.0, 3.5]}
    - {min: [35.0, 0.0, -3.0], max: [75.0, 3.0, 0.5]}
  obstacles:
    - {type: stairs, along: x, start: 35.0, end: 45.0, top: 0.0, bottom: -3.0, steps: 10, width: [0.0, 3.0]}
    - {type: cylinder, axis: x, centre: [0.3, 2.9], radius: 0.15, span: [0.0, 45.0]}
    - {type: cylinder, axis: x, centre: [0.3, 2.4], radius: 0.12, span: [0.0, 35.0]}
    - {type: box, min: [0.0, 2.6, 2.2], max: [35.0, 3.0, 2.25]}
    - {type: box, min: [0.0, 2.6, 2.7], max: [35.0, 3.0, 2.75]}
    - {type: box, min: [10.0, 2.55, 0.0], max: [10.1, 3.0, 3.5]}
    - {type: box, min: [20.0, 2.55, 0.0], max: [20.1, 3.0, 3.5]}
    - {type: box, min: [30.0, 2.55, 0.0], max: [30.1, 3.0, 3.5]}
    - {type: box, min: [15.0, 2.7, 0.0], max: [15.3, 3.0, 0.6]}
    - {type: cylinder, axis: x, centre: [1.5, 3.1], radius: 0.3, span: [25.0, 26.0]}
    - {type: cylinder, axis: x, centre: [0.3, -0.2], radius: 0.15, span: [45.0, 75.0]}
    - {type: box, min: [45.0, 2.6, -0.8], max: [75.0, 3.0, -0.75]}
    - {type: box, min: [55.0, 2.5, -3.0], max: [55.2, 3.0, 0.5]}
    - {type: box, min: [60.0, 0.0, -3.0], max: [60.6, 0.5, -2.2]}
