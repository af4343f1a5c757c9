# A room full of furniture (six boxes) with five targets between them. The boxes
# block the robot and its line of sight, so some targets hide behind others' boxes.
name: cluttered-room
description: a 500 x 500 room with six boxes of furniture and five targets between them
world_size: 500
budget: 350
robot: {x: 40, y: 40, heading: 45}
targets:
  - {x: 200, y: 150, facing: 90, class: chair}
  - {x: 430, y: 210, facing: 180, class: tv-monitor}
  - {x: 250, y: 350, facing: 270, class: potted-plant}
  - {x: 50, y: 260, facing: 0, class: person}
  - {x: 450, y: 455, facing: 225, class: book}
walls:
  - [100, 90, 160, 150]
  - [300, 70, 380, 140]
  - [210, 220, 290, 280]
  - [90, 320, 160, 390]
  - [330, 320, 410, 390]
  - [190, 420, 260, 480]
