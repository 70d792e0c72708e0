# TrainConfig overrides for method 'rl' (every other field: the defaults of train_config.TrainConfig;
# see common.md beside this file). rl trains SAC on [accel, steer] directly.
# A finer steering range for direct control: a[1] = ±1 maps to ±0.1 rad (5.7°) instead of the car's
# ±30°. At 13 m/s a 30° wheel held for one 0.5 s decision turns the car by about 1.5 rad; in chapter 6's
# RL study (25k decisions each) the full range learnt mostly to crawl, the finer one to drive and
# arrive. The RHO methods steer through the optimiser and are not affected.
env:
  direct_steer_max_rad: 0.1
