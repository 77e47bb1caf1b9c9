# PD targets led by the reference's joint velocity: target = q_ref(t+1) + 0.067 s * dq_ref(t+1) + scale * a.
# A position servo damps a joint's whole speed (kv = kp / 10 on the packaged humanoid), so without the
# lead a running knee lags about 0.2 rad and the policy must learn to push its target ahead (a third of
# the trained policy's hip and knee actions in D_R's runs sit on the 0.6 rad bound). With the servos
# alone (root carried along, contacts off) the lead cuts D_R runs' hip and knee lag from 0.22 to 0.06 rad
# and walks' from 0.12 to 0.03 (python scripts/servo_lag.py D_R.npz --match _run_ _walk_).
# Usage: hsn-sim train tracker --resume RUN --task scripts/tracker_tasks/velocity_lead.yml
action: {velocity_lead: 0.067}
