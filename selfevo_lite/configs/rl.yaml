# TrainConfig overrides for method 'rl' (every other field: the defaults of train_config.TrainConfig;
# see common.md beside this file). rl trains SAC on [accel, steer] directly: nothing differs.
