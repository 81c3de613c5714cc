autoshaper_module(sim
  SOURCES
    src/plant.cpp
    src/drift.cpp
    src/profile.cpp
    src/residual.cpp
  DEPS autoshaper::shaping Eigen3::Eigen fmt::fmt)
