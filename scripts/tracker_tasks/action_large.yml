# PD-target offsets up to 1.2 rad (fraction 0.4 of each actuator's range) instead of 0.6 (0.25): a
# position servo damps a joint's whole speed, so a running knee at 14 rad/s needs its target about
# 0.9 rad ahead of the reference, past the default bound (a third of the trained policy's hip and knee
# actions sit on it in D_R's runs). A resumed run's action head is rescaled to keep its PD targets.
# Usage: hsn-sim train tracker --resume RUN --task scripts/tracker_tasks/action_large.yml
action: {fraction: 0.4, low: 0.15, high: 1.2}
