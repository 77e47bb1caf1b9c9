# velocity_lead.yml and action_large.yml together: the PD targets led by the reference's joint velocity
# (so the servos' damping does not make fast joints lag) and offsets up to 1.2 rad for what the lead
# leaves to the policy. A resumed run's action head is rescaled to keep its PD offsets.
# Usage: hsn-sim train tracker --resume RUN --task scripts/tracker_tasks/lead_large.yml
action: {fraction: 0.4, low: 0.15, high: 1.2, velocity_lead: 0.067}
