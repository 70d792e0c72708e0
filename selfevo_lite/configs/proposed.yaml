# TrainConfig overrides for method 'proposed' (every other field: the defaults of train_config.TrainConfig;
# see common.md beside this file).
# Start the actor at lambda ~ 0.02 (the basic model) and eta = 2.5 (n = 2, the bc_rho grid:
# discretise.ETA_DEFAULT + 0.5); our choice: the paper does not say how the actor is initialised.
init_lambda: 0.02
