autoshaper_module(shaping
  SOURCES
    src/shaper.cpp
    src/sensitivity.cpp
    src/designs.cpp
    src/discretization.cpp
    src/streaming.cpp
    src/robust_design.cpp
    src/shortest_design.cpp
    src/numerical_design.cpp
    src/design_table.cpp
    src/grid_design.cpp
  DEPS Eigen3::Eigen fmt::fmt
  PRIVATE_DEPS Ceres::ceres)
