<!--
  hsn_sim humanoid: the canonical skeleton of the project and the physically simulated character.

  SKELETON. This body tree is the single source of truth for the skeleton (hsn_sim.skeleton reads
  it): one body per canonical joint, its `pos` the joint centre's offset from the parent joint
  centre in the rest pose, in metres, Z up, facing +X, left = +Y. Rest pose = standing with the
  arms hanging, soles on z = 0 (qpos0 with the root at 0.96 m is the standing pose).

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
  Bodies must carry no orientation (quat/euler/axisangle): the skeleton assumes every body frame
  is aligned with the world in the rest pose.

  MASSES: 68.1 kg in all, by Dempster's segment fractions (Winter, Table 4.1): pelvis 14.2 %,
  abdomen 13.9 %, thorax 21.6 % (less 1 kg for the clavicles), head and neck 8.1 %, upper arm
  2.8 %, forearm 1.6 %, hand 0.6 %, thigh 10 %, shank 4.65 %, foot 1.45 %. Inertias follow from
  the geoms (capsules for the trunk and limbs, a sphere for the head, boxes for hands and feet, palms facing the thighs).

  JOINTS: hinges named <body>_<motion>, each positive in the anatomical direction named
  (flex = flexion, abd = abduction, rot = internal rotation, bend = lateral bend to the left,
  twist = turn to the left, elev = clavicle elevation, prot = protraction, plantar = plantar
  flexion, inv = inversion). Ranges are the normal adult ranges of motion (AAOS), in radians,
  widened where retargeted mocap needs it (clavicles, shoulder rotation, ankle dorsiflexion).
  The head is fixed on the neck, the hands on the forearms and the toes on the feet: the
  skeleton's head, wrist and toe joints are then points carried by their parents.

  ACTUATORS: one position (PD) actuator per hinge, named like its joint, target range = joint
  range, torque = kp (target - q) - kv dq clipped to forcerange. Gains per class:
      class     kp (N m/rad)  kv (N m s/rad)  torque limit (N m)
      spine       1000           100            400
      neck         150            15             60
      clavicle     300            30            100
      shoulder     300            30            150
      elbow        200            20            100
      hip          800            80            400
      knee         700            70            400
      ankle        500            50            250
  Armature 0.02 kg m^2 and damping 2 N m s/rad on every hinge keep the PD loops stable.

  PHYSICS: timestep 1/240 s with the implicitfast integrator (8 steps per 30 Hz control step).
  Body parts do not collide with each other, only with the ground.
-->
<mujoco model="hsn_sim_humanoid">
  <compiler angle="radian" autolimits="true" inertiafromgeom="true"/>
  <option timestep="0.004166666666666667" integrator="implicitfast"/>
  <size memory="4M"/>

  <visual>
    <global offwidth="1280" offheight="720" azimuth="120" elevation="-20"/>
    <quality shadowsize="2048"/>
    <map znear="0.01"/>
  </visual>

  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.82 0.84 0.86" rgb2="0.70 0.72 0.75" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="1 1" texuniform="true" reflectance="0"/>
    <material name="body" rgba="0.85 0.62 0.45 1"/>
    <material name="limb_left" rgba="0.86 0.40 0.36 1"/>
    <material name="limb_right" rgba="0.36 0.52 0.80 1"/>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.6 0.75 0.9" rgb2="0.95 0.97 1" width="256" height="256"/>
  </asset>

  <default>
    <default class="humanoid">
      <joint type="hinge" armature="0.02" damping="2" limited="true"/>
      <geom contype="2" conaffinity="1" condim="3" friction="1.0 0.02 0.01" material="body"/>
      <site size="0.012" rgba="1 1 1 0" group="4"/>
      <position inheritrange="1"/>
      <default class="spine">
        <position kp="1000" kv="100" forcerange="-400 400"/>
      </default>
      <default class="neck">
        <position kp="150" kv="15" forcerange="-60 60"/>
      </default>
      <default class="clavicle">
        <position kp="300" kv="30" forcerange="-100 100"/>
      </default>
      <default class="shoulder">
        <position kp="300" kv="30" forcerange="-150 150"/>
      </default>
      <default class="elbow">
        <position kp="200" kv="20" forcerange="-100 100"/>
      </default>
      <default class="hip">
        <position kp="800" kv="80" forcerange="-400 400"/>
      </default>
      <default class="knee">
        <position kp="700" kv="70" forcerange="-400 400"/>
      </default>
      <default class="ankle">
        <position kp="500" kv="50" forcerange="-250 250"/>
      </default>
    </default>
  </default>

  <worldbody>
    <light name="sun" directional="true" pos="0 0 6" dir="0.3 0.3 -1" diffuse="0.8 0.8 0.8" specular="0.1 0.1 0.1" castshadow="true"/>
    <light name="fill" directional="true" pos="0 0 6" dir="-0.3 -0.2 -1" diffuse="0.3 0.3 0.3" specular="0 0 0" castshadow="false"/>
    <geom name="floor" type="plane" size="0 0 0.05" material="grid" contype="1" conaffinity="2" condim="3" friction="1.0 0.02 0.01"/>
    <camera name="fixed" pos="5.0 -5.0 3.2" mode="targetbody" target="pelvis"/>

    <body name="pelvis" pos="0 0 0.96" childclass="humanoid">
      <freejoint name="root"/>
      <camera name="track" mode="trackcom" pos="0 -3.6 0.5" xyaxes="1 0 0 0 0.14 1"/>
      <site name="pelvis"/>
      <geom name="pelvis" type="capsule" fromto="0 -0.06 -0.02 0 0.06 -0.02" size="0.09" mass="9.7"/>
      <body name="spine" pos="0 0 0.11">
        <joint name="spine_bend" axis="1 0 0" range="-0.5 0.5"/>
        <joint name="spine_flex" axis="0 1 0" range="-0.5 0.8"/>
        <joint name="spine_twist" axis="0 0 1" range="-0.6 0.6"/>
        <site name="spine"/>
        <geom name="abdomen" type="capsule" fromto="0 -0.05 0.06 0 0.05 0.06" size="0.085" mass="9.5"/>
        <body name="chest" pos="0 0 0.15">
          <joint name="chest_bend" axis="1 0 0" range="-0.5 0.5"/>
          <joint name="chest_flex" axis="0 1 0" range="-0.5 0.8"/>
          <joint name="chest_twist" axis="0 0 1" range="-0.6 0.6"/>
          <site name="chest"/>
          <geom name="thorax" type="capsule" fromto="0 -0.035 0.09 0 0.035 0.09" size="0.105" mass="13.7"/>
          <body name="neck" pos="0 0 0.21">
            <joint name="neck_bend" axis="1 0 0" range="-0.7 0.7"/>
            <joint name="neck_flex" axis="0 1 0" range="-0.8 0.9"/>
            <joint name="neck_twist" axis="0 0 1" range="-1.2 1.2"/>
            <site name="neck"/>
            <geom name="neck" type="capsule" fromto="0 0 0.0 0 0 0.1" size="0.045" mass="1.0"/>
            <body name="head" pos="0 0 0.12">
              <site name="head"/>
              <geom name="head" type="sphere" pos="0.01 0 0.065" size="0.095" mass="4.5"/>
            </body>
          </body>
          <body name="left_clavicle" pos="0 0.03 0.15">
            <joint name="left_clavicle_elev" axis="1 0 0" range="-0.5 0.7"/>
            <joint name="left_clavicle_prot" axis="0 0 -1" range="-0.7 0.5"/>
            <site name="left_clavicle"/>
            <geom name="left_clavicle" type="capsule" fromto="0 0.02 0.005 0 0.13 0.018" size="0.03" mass="0.5"/>
            <body name="left_shoulder" pos="0 0.16 0.021">
              <joint name="left_shoulder_flex" axis="0 -1 0" range="-1.0 3.0"/>
              <joint name="left_shoulder_abd" axis="1 0 0" range="-0.5 3.0"/>
              <joint name="left_shoulder_rot" axis="0 0 -1" range="-1.6 1.9"/>
              <site name="left_shoulder"/>
              <geom name="left_upper_arm" type="capsule" fromto="0 0 -0.03 0 0 -0.28" size="0.045" mass="1.9" material="limb_left"/>
              <body name="left_elbow" pos="0 0 -0.316">
                <joint name="left_elbow_flex" axis="0 -1 0" range="0 2.6"/>
                <site name="left_elbow"/>
                <geom name="left_forearm" type="capsule" fromto="0 0 -0.02 0 0 -0.22" size="0.038" mass="1.1" material="limb_left"/>
                <body name="left_wrist" pos="0 0 -0.248">
                  <site name="left_wrist"/>
                  <geom name="left_hand" type="box" pos="0 0 -0.08" size="0.045 0.015 0.075" mass="0.4" material="limb_left"/>
                </body>
              </body>
            </body>
          </body>
          <body name="right_clavicle" pos="0 -0.03 0.15">
            <joint name="right_clavicle_elev" axis="-1 0 0" range="-0.5 0.7"/>
            <joint name="right_clavicle_prot" axis="0 0 1" range="-0.7 0.5"/>
            <site name="right_clavicle"/>
            <geom name="right_clavicle" type="capsule" fromto="0 -0.02 0.005 0 -0.13 0.018" size="0.03" mass="0.5"/>
            <body name="right_shoulder" pos="0 -0.16 0.021">
              <joint name="right_shoulder_flex" axis="0 -1 0" range="-1.0 3.0"/>
              <joint name="right_shoulder_abd" axis="-1 0 0" range="-0.5 3.0"/>
              <joint name="right_shoulder_rot" axis="0 0 1" range="-1.6 1.9"/>
              <site name="right_shoulder"/>
              <geom name="right_upper_arm" type="capsule" fromto="0 0 -0.03 0 0 -0.28" size="0.045" mass="1.9" material="limb_right"/>
              <body name="right_elbow" pos="0 0 -0.316">
                <joint name="right_elbow_flex" axis="0 -1 0" range="0 2.6"/>
                <site name="right_elbow"/>
                <geom name="right_forearm" type="capsule" fromto="0 0 -0.02 0 0 -0.22" size="0.038" mass="1.1" material="limb_right"/>
                <body name="right_wrist" pos="0 0 -0.248">
                  <site name="right_wrist"/>
                  <geom name="right_hand" type="box" pos="0 0 -0.08" size="0.045 0.015 0.075" mass="0.4" material="limb_right"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      <body name="left_hip" pos="0 0.085 -0.059">
        <joint name="left_hip_flex" axis="0 -1 0" range="-0.5 2.1"/>
        <joint name="left_hip_abd" axis="1 0 0" range="-0.5 0.8"/>
        <joint name="left_hip_rot" axis="0 0 -1" range="-0.8 0.8"/>
        <site name="left_hip"/>
        <geom name="left_thigh" type="capsule" fromto="0 0 -0.04 0 0 -0.37" size="0.065" mass="6.8" material="limb_left"/>
        <body name="left_knee" pos="0 0 -0.416">
          <joint name="left_knee_flex" axis="0 1 0" range="-0.05 2.6"/>
          <site name="left_knee"/>
          <geom name="left_shank" type="capsule" fromto="0 0 -0.03 0 0 -0.37" size="0.05" mass="3.2" material="limb_left"/>
          <body name="left_ankle" pos="0 0 -0.419">
            <joint name="left_ankle_plantar" axis="0 1 0" range="-0.7 1.0"/>
            <joint name="left_ankle_inv" axis="1 0 0" range="-0.6 0.6"/>
            <joint name="left_ankle_rot" axis="0 0 -1" range="-0.6 0.6"/>
            <site name="left_ankle"/>
            <site name="left_heel" pos="0 0 -0.066"/>
            <geom name="left_foot" type="box" pos="0.079 0 -0.041" size="0.129 0.045 0.025" mass="1.0" material="limb_left"/>
            <body name="left_toe" pos="0.145 0 -0.046">
              <site name="left_toe"/>
              <site name="left_ball" pos="0 0 -0.02"/>
            </body>
          </body>
        </body>
      </body>
      <body name="right_hip" pos="0 -0.085 -0.059">
        <joint name="right_hip_flex" axis="0 -1 0" range="-0.5 2.1"/>
        <joint name="right_hip_abd" axis="-1 0 0" range="-0.5 0.8"/>
        <joint name="right_hip_rot" axis="0 0 1" range="-0.8 0.8"/>
        <site name="right_hip"/>
        <geom name="right_thigh" type="capsule" fromto="0 0 -0.04 0 0 -0.37" size="0.065" mass="6.8" material="limb_right"/>
        <body name="right_knee" pos="0 0 -0.416">
          <joint name="right_knee_flex" axis="0 1 0" range="-0.05 2.6"/>
          <site name="right_knee"/>
          <geom name="right_shank" type="capsule" fromto="0 0 -0.03 0 0 -0.37" size="0.05" mass="3.2" material="limb_right"/>
          <body name="right_ankle" pos="0 0 -0.419">
            <joint name="right_ankle_plantar" axis="0 1 0" range="-0.7 1.0"/>
            <joint name="right_ankle_inv" axis="-1 0 0" range="-0.6 0.6"/>
            <joint name="right_ankle_rot" axis="0 0 1" range="-0.6 0.6"/>
            <site name="right_ankle"/>
            <site name="right_heel" pos="0 0 -0.066"/>
            <geom name="right_foot" type="box" pos="0.079 0 -0.041" size="0.129 0.045 0.025" mass="1.0" material="limb_right"/>
            <body name="right_toe" pos="0.145 0 -0.046">
              <site name="right_toe"/>
              <site name="right_ball" pos="0 0 -0.02"/>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="spine_bend" joint="spine_bend" class="spine"/>
    <position name="spine_flex" joint="spine_flex" class="spine"/>
    <position name="spine_twist" joint="spine_twist" class="spine"/>
    <position name="chest_bend" joint="chest_bend" class="spine"/>
    <position name="chest_flex" joint="chest_flex" class="spine"/>
    <position name="chest_twist" joint="chest_twist" class="spine"/>
    <position name="neck_bend" joint="neck_bend" class="neck"/>
    <position name="neck_flex" joint="neck_flex" class="neck"/>
    <position name="neck_twist" joint="neck_twist" class="neck"/>
    <position name="left_clavicle_elev" joint="left_clavicle_elev" class="clavicle"/>
    <position name="left_clavicle_prot" joint="left_clavicle_prot" class="clavicle"/>
    <position name="left_shoulder_flex" joint="left_shoulder_flex" class="shoulder"/>
    <position name="left_shoulder_abd" joint="left_shoulder_abd" class="shoulder"/>
    <position name="left_shoulder_rot" joint="left_shoulder_rot" class="shoulder"/>
    <position name="left_elbow_flex" joint="left_elbow_flex" class="elbow"/>
    <position name="right_clavicle_elev" joint="right_clavicle_elev" class="clavicle"/>
    <position name="right_clavicle_prot" joint="right_clavicle_prot" class="clavicle"/>
    <position name="right_shoulder_flex" joint="right_shoulder_flex" class="shoulder"/>
    <position name="right_shoulder_abd" joint="right_shoulder_abd" class="shoulder"/>
    <position name="right_shoulder_rot" joint="right_shoulder_rot" class="shoulder"/>
    <position name="right_elbow_flex" joint="right_elbow_flex" class="elbow"/>
    <position name="left_hip_flex" joint="left_hip_flex" class="hip"/>
    <position name="left_hip_abd" joint="left_hip_abd" class="hip"/>
    <position name="left_hip_rot" joint="left_hip_rot" class="hip"/>
    <position name="left_knee_flex" joint="left_knee_flex" class="knee"/>
    <position name="left_ankle_plantar" joint="left_ankle_plantar" class="ankle"/>
    <position name="left_ankle_inv" joint="left_ankle_inv" class="ankle"/>
    <position name="left_ankle_rot" joint="left_ankle_rot" class="ankle"/>
    <position name="right_hip_flex" joint="right_hip_flex" class="hip"/>
    <position name="right_hip_abd" joint="right_hip_abd" class="hip"/>
    <position name="right_hip_rot" joint="right_hip_rot" class="hip"/>
    <position name="right_knee_flex" joint="right_knee_flex" class="knee"/>
    <position name="right_ankle_plantar" joint="right_ankle_plantar" class="ankle"/>
    <position name="right_ankle_inv" joint="right_ankle_inv" class="ankle"/>
    <position name="right_ankle_rot" joint="right_ankle_rot" class="ankle"/>
  </actuator>

  <keyframe>
    <key name="stand" qpos="0 0 0.96 1 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0"/>
  </keyframe>
</mujoco>
