# Configuration of usv_policy.chain_tuning (the ChainTuningConfig dataclass; every field
# listed). `ros2 run usv_policy chain_tune` reads this file; override a field with
# `--set key=value`. The whole stage is a DEPARTURE from the paper, run after the DDPG
# training of params/training.yaml (`make train` runs both); its evidence is in
# models/TRAINING.md ("Stage 4" and the sections after it).

seed: 3
init_from: output/ddpg     # exported actor set of the DDPG run (leader.pt, left.pt, right.pt)
export_dir: models
follower_layout: relative_plan_slot_followed_plan  # widens the source ('relative') by the
                           # leader plan, the follower's own slot and the followed vessel's plan
                           # (the leader's, or a follower's prediction of its own turns); '': keep
added_input_scale: 10.0    # input gain of the widened plan inputs (rad/s: 0.07 -> 0.7)
slot_input_gain: 1.0       # factor on the slot inputs' gains, their weights divided by it
leader_ease_out_s: 24.0    # s: the leader's turn rate ramps down to 0 over this time at the
                           # end of its turns (usv_formation.mdp.ease_out_of_turn) in the
                           # rollouts, and its exported leader.json says so; 0: the paper's
                           # leader (session 38: 24 s put 428 and 431 followers inside past
                           # the corners on two seeds, 32 s 429 and 430; session 37's
                           # exponential law at 8 s 425 and 426; the paper's leader 408, 410)

# Episodes, drawn by the DDPG trainer's env (the names of TrainConfig's fields)
formation: params/formations/training_diamond.yaml  # diamond8's chains at the training slots
alternate_formations: [params/formations/training_echelons.yaml,
                       params/formations/training_echelons4.yaml,
                       params/formations/training_outward_echelons4.yaml,
                       params/formations/training_wide_echelons.yaml]
                           # rolled out in turn with it, one per iteration (session 28:
                           # same-side chains of three; session 41: and of four, 2 followers
                           # in feasible slots outside from make train, 5 without them;
                           # session 49: and of four with the first ranks started outward,
                           # 434 and 432 past the corners on seeds 3 and 1, 1 and 2 outside;
                           # session 51: and the wide pair, with goal_band_fraction below)
vessels: params/vessels.yaml
num_envs: 32               # rollouts per gradient step
max_steps: 90              # samples per rollout (a copy stops counting where its leader arrives)
goal_tolerance: 5.0
area: [0.0, 0.0, 500.0, 500.0]
slot_fraction: 0.3         # share of rollouts whose followers get random slots ...
slot_distance_range: [25.0, 45.0]    # ... distance drawn from, m
slot_angle_deg_range: [120.0, 170.0]  # ... formation angle drawn from, deg
slot_shared_fraction: 0.0   # share of those with one drawn slot for every follower
slot_start_fraction: 0.0   # share of those with every follower started in its drawn slot
start_jitter_fraction: 1.0  # share of rollouts with every follower moved off its start ...
start_jitter_m: 10.0        # ... uniformly within this radius, m
start_heading_jitter_deg: 15.0  # ... and heading
start_speed_jitter: 0.0     # ... and speed, m/s
far_start_fraction: 0.3     # share of those rollouts with all three jitters scaled ...
far_start_scale: 3.0        # ... by this factor
start_chained_fraction: 0.0  # share of those with each follower moved by its vessel's offset too
goal_band_fraction: 0.3    # share of rollouts whose goal is drawn near the start ...
goal_band_distance_m: [150.0, 300.0]  # ... at a distance from the leader's start, m
goal_band_bearing_deg: [30.0, 150.0]  # ... and a bearing off its start heading, either side
                           # (session 51, with the wide pair: 433 / 436 / 434 past the corners
                           # on seeds 1 / 3 / 2, 2 / 0 / 1 feasible followers outside, against
                           # the old recipe's 434 / 434 / 432 and 1 / 1 / 2; alone 433 x 3)
hard_replay_fraction: 0.0   # share of each batch replayed from the formation's last episodes
hard_replay_capacity: 256   # (this many) that left a follower in a feasible slot outside the bar

# Objective: the bar's errors in units of the bar (1 m, 2 deg)
distance_scale_m: 1.0
angle_scale_deg: 2.0
objective: bar             # each follower's second-half mean errors, squared ('samples': every sample)
bar_window_start: 0.5      # share of each run before that window begins (0.5: the bar's half;
                           # session 45: 0.4 put 2 and 5 fewer followers inside on two seeds)
loss_start: 10             # first sample counted by 'samples'
outlier_cap: 0.0           # > 0: a follower's mean error beyond it counts linearly, not squared
bar_count_weight: 2.0      # > 0: each follower also counts this times a smooth count of its
bar_count_width: 0.25      # being outside the bar, sharp to within this of the bar's edge
                           # (session 40, weight 2: 430 and 431 past the corners on seeds 3
                           # and 1, 4 and 4 followers in feasible slots outside, against 6)
infeasible_slot_weight: 0.0  # weight of a follower whose slot fails the steady-turn check
                           # (session 28: 0, no controller can hold such a slot)
infeasible_slot_angle_share: 1.0  # share of that weight its angle error gets (0: distance only)
separation_m: 12.0         # > 0: penalise vessel pairs closer than this, m (0: off)
separation_weight: 1.0     # ... weight of that penalty

# Optimiser
iterations: 1200           # session 42: 1200 at lr 4.5e-4 put 431 and 432 followers inside
                           # past the corners on seeds 3 and 1, 3 and 3 in feasible slots
                           # outside, as 1800 at 3e-4 (430/432, 3/3) in two thirds of the time
lr: 4.5e-4                 # Adam, cosine decay to 0 (session 41: 1200 at 3e-4, 429/429, 6/6);
                           # session 21: 3e-4 over 1e-4 (models/TRAINING.md)
grad_clip: 1.0
state_grad_clip: 1.0       # clip each rollout's state gradient to this norm at every sample (0: off)
chain_gradient_scale: 1.0  # factor on the gradient into the vessel a follower follows (0: each
                           # follower for its own score on the path ahead; 1: the whole chain's)
                           # session 33: 0 and 0.5 put 16-26 and 4-8 fewer followers inside
                           # on the sets, on two seeds (models/TRAINING.md)
plan_lr: 1.0e-3            # Adam's rate for the followers' plan predictors (their own loss)
plan_hidden: 128           # units in each of a plan predictor's two hidden layers

# Selection: the followers of the lowest loss on a fixed validation batch are exported
validation_envs: 0         # episodes of that batch; 0: off, the last iteration is exported
validation_seed: 0         # draws the batch; the same for every run seed
validate_every: 50         # iterations between scores (and one before the first step)
weight_average_start: 0    # > 0: export the mean of the followers' weights after every ...
weight_average_every: 25   # ... this many iterations from it on (start 0: the last one's)
                           # (session 35: 0-2 more followers inside on three seeds; off)

# Bookkeeping
run_name: ''               # default chain-seed<seed>-<date>
checkpoint_dir: checkpoints
checkpoint_every: 100
log_every_s: 30.0
threads: 1
workers: 1                 # processes that share each step's rollouts, gradients summed
                           # (session 17, AMD EPYC: 2 took 0.45 s per iteration against 0.58 s;
                           # session 50's host: 0.74 s in make train, where one-worker runs
                           # side by side took 0.44 s, and session 51's make train 0.64 s in
                           # one; with 1, make train's actors are those of the one-worker runs
                           # in models/TRAINING.md, bit for bit)
