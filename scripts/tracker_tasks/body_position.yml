# Track-v1 reward with PHC's world-frame body-position term (Luo et al. 2023) beside DeepMimic's terms:
# drifting off the reference's path now costs as much as a wrong pose. Weights sum to 1.
# Usage: hsn-sim train tracker --resume RUN --task scripts/tracker_tasks/body_position.yml
reward:
  terms:
  - {name: pose, weight: 0.35, scale: 2.0}
  - {name: velocity, weight: 0.05, scale: 0.1}
  - {name: end_effector, weight: 0.1, scale: 40.0}
  - {name: root, weight: 0.1, scale: 5.0}
  - {name: com, weight: 0.05, scale: 10.0}
  - {name: foot_slip, weight: 0.1, scale: 5.0}
  - {name: body_position, weight: 0.25, scale: 100.0}
