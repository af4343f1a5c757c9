# Three bands joined by an S-shaped corridor: the robot starts in the bottom band
# and must go round the end of each long wall to reach the targets above.
name: corridor
description: an S-shaped corridor between two long walls, four targets along it
world_size: 500
budget: 300
robot: {x: 60, y: 90, heading: 0}
targets:
  - {x: 300, y: 90, facing: 180, class: dog}
  - {x: 250, y: 270, facing: 0, class: cat}
  - {x: 250, y: 440, facing: 270, class: coffee-mug}
  - {x: 450, y: 440, facing: 180, class: apple}
walls:
  - [0, 180, 380, 210]
  - [120, 330, 500, 360]
