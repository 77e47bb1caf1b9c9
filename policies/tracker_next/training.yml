motions: runs4_back2_dash2.npz
eval_motions: validation.npz
env_id: hsn_sim/Track-v1
task:
  physics:
    control_hz: 30
    physics_hz: 240
  action:
    fraction: 0.4
    low: 0.15
    high: 1.2
    velocity_lead: 0.0
  observation:
    future_frames: 2
    far_frames:
    - 10
    - 20
    phase: false
  reward:
    terms:
    - name: pose
      weight: 0.35
      scale: 2.0
    - name: velocity
      weight: 0.05
      scale: 0.1
    - name: end_effector
      weight: 0.1
      scale: 40.0
    - name: root
      weight: 0.1
      scale: 5.0
    - name: com
      weight: 0.05
      scale: 10.0
    - name: foot_slip
      weight: 0.1
      scale: 5.0
    - name: body_position
      weight: 0.25
      scale: 100.0
  termination:
    distance: 0.5
    ground_contact: true
  sampling:
    adaptive: true
    bin_seconds: 1.0
    uniform_share: 0.3
    preceding_weight: 0.5
    memory_episodes: 20000
    weight_failures: true
  perturbation:
    push_interval:
    - 1.0
    - 3.0
    push_linear:
    - 0.5
    - 0.5
    - 0.2
    push_angular:
    - 0.5
    - 0.5
    - 0.8
    joint_noise: 0.05
    velocity_noise: 0.1
    friction:
    - 0.5
    - 1.25
    mass_scale:
    - 0.9
    - 1.1
  episode_seconds: 10.0
timesteps: 244000000
n_envs: 64
threads: 1
seed: 0
log_folder: runs
learning_rate: 6.1e-06
target_kl: 0.1
n_steps: 64
batch_size: 2048
n_epochs: 4
gamma: 0.99
gae_lambda: 0.95
clip_range: 0.2
log_std_init: -1.0
net_arch:
- 512
- 256
future_frames: 2
far_frames: []
termination_distance: 0.3
phase_obs: false
controller_envs: 16
controller_cache: hsn_sim
controller_excluded_styles: []
controller_style: random
controller_packaged_envs: 2
controller_termination: 0.5
init_from: exp_56M
checkpoint_every: 1000000
eval_every: 500000
eval_episodes: 10
validation_clips: 64
device: cpu
ray: null
ray_workers: 1
