# TrainConfig overrides for method 'proposed' (every other field: the defaults of train_config.TrainConfig;
# see common.md beside this file).
# Start the actor at lambda ~ 0.02 (the basic model) and eta = 2.5 (n = 2, the bc_rho grid:
# discretise.ETA_DEFAULT + 0.5); our choice: the paper does not say how the actor is initialised.
init_lambda: 0.02
# Mix with the basic model that does not see its own last commands (chapter 2's copycat check,
# `train-bc --neutral-features action_history`): the one that sees them stops for a pedestrian and then
# asks for the speed it already has until the episode times out. BC+RHO drives with the same model.
basic_model: data/models/basic_model_nohistory.pt
