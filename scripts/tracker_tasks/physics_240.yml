# Physics at 240 Hz (8 steps per 30 Hz action) instead of 120 Hz: at 120 Hz the ankles and the spine of
# a running character chatter (joint speeds of 30-55 rad/s against the reference's 14) and the runs
# fail; the 71.0M checkpoint trained at 120 Hz, run at 240 Hz without training, succeeds on 9 of the
# validation split's 19 dataset-2 runs instead of 3 (all 206 clips: 86.9 % / 82.5 mm against 84.0 % / 86.2 mm).
# Usage: hsn-sim train tracker --resume RUN --task scripts/tracker_tasks/physics_240.yml
physics: {physics_hz: 240}
