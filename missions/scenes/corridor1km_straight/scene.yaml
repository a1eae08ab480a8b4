# The 1 km corridor without its bends: 1000 m straight (issue 10, corridor scale; the only
# 1 km layout whose dense bounding-box grid fits the map's voxel limit today).
name: corridor1km_straight
description: >
  1 km straight utility corridor, 3 m wide and 3.5 m high, a pipe run and a cable tray along
  the walls, supports every 250 m.
resolution: 0.1
safety_distance: 0.5
uav_radius: 0.25
start: [2.0, 1.5, 1.5]
inspection_points:
  - [92.0, 1.5, 1.5]
  - [182.0, 1.5, 1.5]
  - [272.0, 1.5, 1.5]
  - [362.0, 1.5, 1.5]
  - [452.0, 1.5, 1.5]
  - [542.0, 1.5, 1.5]
  - [632.0, 1.5, 1.5]
  - [722.0, 1.5, 1.5]
  - [812.0, 1.5, 1.5]
  - [902.0, 1.5, 1.5]
end: [998.0, 1.5, 1.5]
geometry:
  seed: 11
  point_spacing: 0.05
  noise_std: 0.01
  rooms:
    - {min: [0.0, 0.0, 0.0], max: [1000.0, 3.0, 3.5]}
  obstacles:
    - {type: cylinder, axis: x, centre: [0.3, 2.8], radius: 0.15, span: [0.0, 1000.0]}
    - {type: box, min: [0.0, 2.6, 2.2], max: [1000.0, 3.0, 2.25]}
    - {type: box, min: [250.0, 2.55, 0.0], max: [250.1, 3.0, 3.5]}
    - {type: box, min: [500.0, 2.55, 0.0], max: [500.1, 3.0, 3.5]}
    - {type: box, min: [750.0, 2.55, 0.0], max: [750.1, 3.0, 3.5]}
