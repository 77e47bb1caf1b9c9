# The start sampler's failure share by failure rate x clip weight instead of failure rate alone, so
# that a library's weights (scripts/reweight_library.py) steer all the episode starts, not only the
# uniform 30 %. With failure rate alone the generated and controller-kind references took 79 % of the
# starts at 80.0M (66 % of the weights) and the real runs 4.7 % (6.7 %); by rate x weight 68 % and 11 %.
# Usage: hsn-sim train tracker --resume RUN --task scripts/tracker_tasks/weight_failures.yml
sampling: {weight_failures: true}
