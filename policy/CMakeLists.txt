# policy: the grasp policies, the 400 Hz controller and the simulated trial world (README.md).
plies_add_library(policy
  SOURCES overrides.cpp stack_model.cpp trial_world.cpp policies.cpp controller.cpp experiment.cpp
  PUBLIC_DEPS plies::infer plies::datasets plies::core
  PRIVATE_DEPS nlohmann_json::nlohmann_json Threads::Threads)
