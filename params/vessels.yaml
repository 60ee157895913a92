# Vessel limits, Table II of the paper. Loaded by usv_formation.kinematics.VesselLimits.
#
# Table II row 9 gives the follower "acceleration range [1, 9] m/s^2". Taken literally every
# sample would speed a follower up (a >= 1 m/s^2 always), so we read it as the follower SPEED
# range [1, 9] m/s and choose a symmetric acceleration bound of +-1 m/s^2: one sample can
# change a follower's speed by 1 m/s, and the formation speed 5 m/s sits mid-range.
sample_time: 1.0                  # s, T in eq. (1) (Table II row 12)
formation_speed: 5.0              # m/s; leader's constant speed, v in eq. (17) (row 5)
leader_turn_rate_max_deg: 4.0     # deg/s; leader turns within [-4, 4] (row 7)
follower_turn_rate_max_deg: 6.0   # deg/s; followers turn within [-6, 6] (row 8)
follower_speed_min: 1.0           # m/s; row 9 read as a speed range
follower_speed_max: 9.0           # m/s
follower_accel_max: 1.0           # m/s^2; our symmetric bound, |a| <= 1
