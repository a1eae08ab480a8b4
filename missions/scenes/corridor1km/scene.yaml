# A 1 km corridor with bends and junctions (issue 10, corridor scale): 400 m straight, a 6 m
# dog-leg, 200 m, an L-bend north, a T junction into a 100 m dead-end branch, a 10-step
# staircase down 3 m and the lower level. See scene1/scene.yaml for the format.
name: corridor1km
description: >
  1 km utility corridor, 3 m wide and 3.5 m high: 400 m east, a 6 m dog-leg, 200 m east, an
  L-bend north, a T junction into a 100 m branch east, a staircase dropping 3 m and a lower level.
  A pipe run along the first stretch, cable trays, supports.
resolution: 0.1
safety_distance: 0.5
uav_radius: 0.25
start: [2.0, 1.5, 1.5]
inspection_points:
  - [95.0, 1.5, 1.5]
  - [190.0, 1.5, 1.5]
  - [285.0, 1.5, 1.5]
  - [380.0, 1.5, 1.5]
  - [470.0, 7.5, 1.5]
  - [560.0, 7.5, 1.5]
  - [598.5, 80.0, 1.5]
  - [650.0, 151.5, 1.5]
  - [698.0, 151.5, 1.5]
  - [598.5, 235.0, 1.5]
end: [598.5, 300.0, -1.5]
geometry:
  seed: 10
  point_spacing: 0.05
  noise_std: 0.01
  rooms:
    - {min: [0.0, 0.0, 0.0], max: [400.0, 3.0, 3.5]}       # east, 400 m
    - {min: [396.0, 0.0, 0.0], max: [404.0, 9.0, 3.5]}     # dog-leg: 6 m jog north
    - {min: [400.0, 6.0, 0.0], max: [600.0, 9.0, 3.5]}     # east, 200 m
    - {min: [597.0, 6.0, 0.0], max: [600.0, 260.0, 3.5]}   # L-bend: north
    - {min: [599.0, 150.0, 0.0], max: [700.0, 153.0, 3.5]} # T junction: 100 m branch east (overlaps the
      # north corridor by 1 m so no wall is sampled across the junction)
    - {min: [597.0, 250.0, -3.0], max: [600.0, 306.0, 0.5]} # lower level after the stairs
  obstacles:
    - {type: stairs, along: y, start: 250.0, end: 260.0, top: 0.0, bottom: -3.0, steps: 10, width: [597.0, 600.0]}
    - {type: cylinder, axis: x, centre: [0.3, 2.8], radius: 0.15, span: [0.0, 400.0]}
    - {type: box, min: [0.0, 2.6, 2.2], max: [400.0, 3.0, 2.25]}
    - {type: box, min: [400.0, 8.6, 2.2], max: [600.0, 9.0, 2.25]}
    - {type: box, min: [200.0, 2.55, 0.0], max: [200.1, 3.0, 3.5]}
    - {type: box, min: [500.0, 8.55, 0.0], max: [500.1, 9.0, 3.5]}
