# Scene 3: many obstacles, inspection points in narrow places, a stair to avoid and a T junction
# into a branch corridor (see scene1/scene.yaml for the format).
name: scene3
description: >
  Main corridor 60 m x 3 m x 3.5 m with a T junction at x = 45-48.5 m into a 32 m branch
  heading north. Pipes and cable trays on both walls, a valve box and a column forming a 1.1 m
  gap, a half-width staircase rising 2.4 m to avoid, a low ventilation fan over a fire cabinet,
  a pipe crossing the branch overhead and two cabinets leaving a 1.2 m passage.
resolution: 0.1
safety_distance: 0.4
uav_radius: 0.25
start: [2.0, 1.8, 1.5]
inspection_points:
  - [11.0, 1.75, 1.0]
  - [23.0, 2.0, 1.4]
  - [34.5, 1.2, 1.2]
  - [46.75, 15.0, 1.2]
  - [46.9, 20.75, 1.0]
end: [46.75, 33.0, 1.5]
geometry:
  seed: 3
  point_spacing: 0.05
  noise_std: 0.01
  rooms:
    - {min: [0.0, 0.0, 0.0], max: [60.0, 3.0, 3.5]}
    - {min: [45.0, 0.0, 0.0], max: [48.5, 35.0, 3.5]}
  obstacles:
    - {type: cylinder, axis: x, centre: [0.3, 2.9], radius: 0.18, span: [0.0, 60.0]}
    - {type: cylinder, axis: x, centre: [0.3, 2.4], radius: 0.12, span: [0.0, 45.0]}
    - {type: cylinder, axis: x, centre: [2.7, 2.9], radius: 0.18, span: [0.0, 45.0]}
    - {type: box, min: [0.0, 2.6, 2.3], max: [45.0, 3.0, 2.35]}
    - {type: box, min: [10.0, 0.0, 0.0], max: [12.0, 1.2, 1.5]}
    - {type: box, min: [10.8, 2.3, 0.0], max: [11.2, 3.0, 3.5]}
    - {type: stairs, along: x, start: 26.0, end: 20.0, top: 2.4, bottom: 0.0, steps: 6, width: [0.0, 1.4]}
    - {type: box, min: [33.0, 0.5, 2.0], max: [36.0, 2.5, 3.5]}
    - {type: box, min: [34.0, 2.2, 0.0], max: [35.0, 3.0, 1.6]}
    - {type: box, min: [52.0, 0.0, 0.0], max: [52.6, 1.0, 2.0]}
    - {type: cylinder, axis: y, centre: [45.3, 2.9], radius: 0.18, span: [3.0, 35.0]}
    - {type: box, min: [48.1, 3.0, 2.2], max: [48.5, 35.0, 2.25]}
    - {type: cylinder, axis: x, centre: [15.0, 2.2], radius: 0.25, span: [45.0, 48.5]}
    - {type: box, min: [45.0, 20.0, 0.0], max: [46.3, 21.5, 2.0]}
    - {type: box, min: [47.5, 20.0, 0.0], max: [48.5, 21.5, 3.5]}
    - {type: box, min: [46.0, 28.0, 2.6], max: [47.5, 29.0, 3.5]}
