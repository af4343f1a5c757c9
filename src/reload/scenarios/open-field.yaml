# No walls, five targets facing every which way around a robot in the middle:
# the thesis's world, but the same one every episode (a fixed test case).
name: open-field
description: the thesis's open world with five fixed targets around a central start
world_size: 500
budget: 250
robot: {x: 250, y: 250, heading: 0}
targets:
  - {x: 100, y: 100, facing: 45, class: apple}
  - {x: 400, y: 120, facing: 0, class: cat}
  - {x: 420, y: 400, facing: 270, class: dog}
  - {x: 90, y: 380, facing: 180, class: book}
  - {x: 260, y: 460, facing: 90, class: chair}
