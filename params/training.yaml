# Training configuration of usv_policy.train (the TrainConfig dataclass; every field listed).
# `ros2 run usv_policy train` reads this file; override any field with `--set key=value` or
# `--key value`. Values marked PAPER are Table I / Table II / Section 3.2 of the paper;
# values marked DEPARTURE are named options whose evidence is in models/TRAINING.md.

seed: 1
formation: params/formations/training.yaml  # PAPER: the Table II triangle
vessels: params/vessels.yaml                       # Table II limits (see that file)
total_steps: 25000         # batched env steps (x num_envs formations each); chain tuning follows

# Table I (PAPER)
actor_lr: 1.0e-4
critic_lr: 1.0e-3
tau: 0.001
gamma: 0.99
buffer_size: 100000        # per role
batch_size: 128
hidden: [400, 300]

# Eq. (25) OU exploration noise (PAPER), in the normalised action space [-1, 1]
ou_mu: 0.0
ou_theta: 0.15
ou_sigma: 0.2

# Episode, Table II / Section 4.1 (PAPER)
max_steps: 200
goal_tolerance: 5.0
area: [0.0, 0.0, 500.0, 500.0]

# DEPARTURES (defaults in the dataclass are the paper's)
num_envs: 16               # parallel formations (paper: 1)
updates_per_step: 1        # fused updates of all roles per batched step (paper: 1)
target_noise: 0.0          # TD3 target policy smoothing, std in normalised units (paper: 0)
target_noise_clip: 0.5     # ... clipped to +-this
policy_delay: 1            # actor and target updates every N critic updates (paper: 1; TD3: 2)
n_step: 1                  # critic targets from N-sample returns (paper: 1; D4PG: 5)
follower_layout: relative  # no absolute headings, no wrap at +-pi (paper: 'paper', eq. 17)
obs_scale: 5.0             # fixed input gain, baked into the exported actors (paper: 1)
reward_scale: 1.0          # (paper: 1)
turn_feedforward: false    # follower turn = followed vessel's turn rate + actor (paper: actor)
angle_weight: 1.0          # lambda_theta of eq. (24) (paper: 1, as lambda_d)
heading_weight: 0.0        # extra -w |wrap(phi_n - phi_m)| follower reward (paper: 0)
team_weight: 0.0           # + w x the rewards of the followers that follow it (paper: 0)
smoothness_weight: 0.0     # followers' actor loss + w |mu(s_t) - mu(s_t+1)|^2 (CAPS; paper: 0)
noise_final: 0.3           # OU sigma multiplier reached at the end, linear (paper: 1)
lr_final: 0.3              # learning-rate multiplier reached at the end, linear (paper: 1)
start_jitter_fraction: 0.0  # share of episodes with followers moved off the Table II start
start_jitter_m: 20.0        # ... uniformly within this radius (paper: 0)
start_heading_jitter_deg: 30.0  # ... and heading (paper: 0)
start_speed_jitter: 2.0     # ... and speed, m/s (paper: 0)
far_start_fraction: 0.0     # share of those episodes with all three jitters scaled ...
far_start_scale: 1.0        # ... by this factor (paper: no jitter)
start_chained_fraction: 0.0  # share of those with each follower moved by its vessel's offset too
slot_fraction: 0.0          # share of episodes whose followers get random slots (paper: 0)
slot_distance_range: [25.0, 50.0]    # ... required distance drawn from, m
slot_angle_deg_range: [120.0, 165.0]  # ... required formation angle drawn from, deg
slot_shared_fraction: 0.0   # share of those with one drawn slot for every follower
slot_start_fraction: 0.0   # share of those with every follower started in its drawn slot
goal_band_fraction: 0.0    # share of episodes whose goal is drawn near the start (paper: 0) ...
goal_band_distance_m: [180.0, 260.0]  # ... at a distance from the leader's start, m
goal_band_bearing_deg: [60.0, 120.0]  # ... and a bearing off its start heading, either side, deg
init_from: ''               # checkpoint whose networks start this run (paper: fresh)
widen_inputs: false         # init_from may lack the layout's last inputs (start at zero weight)
frozen_roles: []           # roles that get no gradient in this run (paper: none)
export_actor: target       # export the soft-updated (Polyak-averaged) actor (paper: online)
leader_turn_rate_cap_deg: 0.0  # leader's turn-rate bound, deg/s; 0: the vessel limit (paper)
learning_starts: 1000      # transitions per role before the first update
hidden_matmul: auto        # 400x300 products in bfloat16 where the CPU has it in hardware
                           # (AMX, AVX-512 BF16), else float32; parameters stay float32

# Bookkeeping
run_name: ''               # default seed<seed>-<date>
checkpoint_dir: checkpoints
checkpoint_every: 2500
log_every_s: 30.0
threads: 2                 # torch threads: both cores (session 17, AMD EPYC: 490 s for the
                           # 25000 steps against 650 s with 1)
export_dir: models
