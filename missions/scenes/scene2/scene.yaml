# Scene 2: a regular, straight corridor with few obstacles (see scene1/scene.yaml for the format).
name: scene2
description: >
  Straight concrete corridor, 120 m long, 3.5 m wide and 3.5 m high: one pipe run and one
  cable tray along the walls, supports every 30 m, a ceiling ventilation duct, a column and a
  fire cabinet.
resolution: 0.1
safety_distance: 0.5
uav_radius: 0.25
start: [2.0, 1.75, 1.5]
inspection_points:
  - [30.0, 1.2, 2.0]
  - [60.0, 2.2, 1.2]
  - [90.0, 1.5, 2.2]
end: [118.0, 1.75, 1.5]
geometry:
  seed: 2
  point_spacing: 0.05
  noise_std: 0.01
  rooms:
    - {min: [0.0, 0.0, 0.0], max: [120.0, 3.5, 3.5]}
  obstacles:
    - {type: cylinder, axis: x, centre: [0.3, 2.9], radius: 0.15, span: [0.0, 120.0]}
    - {type: box, min: [0.0, 3.1, 2.2], max: [120.0, 3.5, 2.25]}
    - {type: box, min: [15.0, 3.05, 0.0], max: [15.1, 3.5, 3.5]}
    - {type: box, min: [45.0, 3.05, 0.0], max: [45.1, 3.5, 3.5]}
    - {type: box, min: [75.0, 3.05, 0.0], max: [75.1, 3.5, 3.5]}
    - {type: box, min: [105.0, 3.05, 0.0], max: [105.1, 3.5, 3.5]}
    - {type: box, min: [44.0, 1.0, 2.7], max: [46.0, 2.5, 3.5]}
    - {type: box, min: [74.8, 1.5, 0.0], max: [75.2, 1.9, 3.5]}
    - {type: box, min: [60.0, 0.0, 0.0], max: [60.8, 0.6, 1.8]}
