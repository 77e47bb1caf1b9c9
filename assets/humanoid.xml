<!--
  hsn_sim humanoid: the canonical skeleton of the project.

  This body tree is the single source of truth for the skeleton (hsn_sim.skeleton reads it):
  one body per canonical joint, its `pos` the joint centre's offset from the parent joint
  centre in the rest pose, in metres, Z up, facing +X, left = +Y. Rest pose = standing with the
  arms hanging, soles on z = 0.

  Proportions of an adult of height H = 1.70 m from the segment-length fractions of
  Drillis & Contini (1966) as tabulated in D. A. Winter, "Biomechanics and Motor Control of
  Human Movement", 4th ed., Fig. 4.1:
    ankle height 0.039H = 0.066      knee height 0.285H = 0.485     hip height 0.530H = 0.901
    thigh 0.245H = 0.416             shank 0.246H = 0.419
    shoulder height 0.818H = 1.391   upper arm 0.186H = 0.316       forearm 0.146H = 0.248
    shoulder width 0.259H = 0.440 (joint centres 3 cm inside the acromion: +-0.19)
    foot length 0.152H = 0.258 (ball of the foot 0.145 ahead of the ankle, 2 cm above the sole)
    hip joint centres +-0.085 (half of 0.191H hip width, less the trochanter)
  Spine and neck split the pelvis-to-head distance at the lumbar (L1), mid-thorax, C7 and
  atlanto-occipital levels (1.07, 1.22, 1.43, 1.55 m).

  Bodies must carry no orientation (quat/euler/axisangle): the skeleton assumes every
  body frame is aligned with the world in the rest pose.
-->
<mujoco model="hsn_sim_humanoid">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002"/>

  <worldbody>
    <body name="pelvis" pos="0 0 0.96">
      <body name="spine" pos="0 0 0.11">
        <body name="chest" pos="0 0 0.15">
          <body name="neck" pos="0 0 0.21">
            <body name="head" pos="0 0 0.12"/>
          </body>
          <body name="left_clavicle" pos="0 0.03 0.15">
            <body name="left_shoulder" pos="0 0.16 0.021">
              <body name="left_elbow" pos="0 0 -0.316">
                <body name="left_wrist" pos="0 0 -0.248"/>
              </body>
            </body>
          </body>
          <body name="right_clavicle" pos="0 -0.03 0.15">
            <body name="right_shoulder" pos="0 -0.16 0.021">
              <body name="right_elbow" pos="0 0 -0.316">
                <body name="right_wrist" pos="0 0 -0.248"/>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="left_hip" pos="0 0.085 -0.059">
        <body name="left_knee" pos="0 0 -0.416">
          <body name="left_ankle" pos="0 0 -0.419">
            <body name="left_toe" pos="0.145 0 -0.046"/>
          </body>
        </body>
      </body>
      <body name="right_hip" pos="0 -0.085 -0.059">
        <body name="right_knee" pos="0 0 -0.416">
          <body name="right_ankle" pos="0 0 -0.419">
            <body name="right_toe" pos="0.145 0 -0.046"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
