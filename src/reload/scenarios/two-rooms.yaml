# Two rooms joined by a door in the middle of a dividing wall. Three of the four
# targets are in the far room: with known_targets=false the robot must go through
# the door before it can know they exist.
name: two-rooms
description: two rooms joined by a 100-unit door; three targets in the far room
world_size: 500
budget: 300
robot: {x: 80, y: 250, heading: 90}
targets:
  - {x: 120, y: 420, facing: 270, class: carrot}
  - {x: 400, y: 100, facing: 90, class: chair}
  - {x: 420, y: 400, facing: 180, class: person}
  - {x: 350, y: 250, facing: 0, class: tv-monitor}
walls:
  - [240, 0, 260, 200]
  - [240, 300, 260, 500]
