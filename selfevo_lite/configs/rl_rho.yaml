# TrainConfig overrides for method 'rl_rho' (every other field: the defaults of train_config.TrainConfig;
# see common.md beside this file). rl_rho has no basic model to start from: nothing differs.
