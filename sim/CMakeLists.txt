autoshaper_module(sim
  SOURCES
    src/plant.cpp
    src/drift.cpp
    src/profile.cpp
    src/residual.cpp
  DEPS autoshaper::shaping Eigen3::Eigen fmt::fmt)

# The realistic scenario library (servo axis, bus and capture timing, candump logs): apart from
# autoshaper::sim because it writes logs with can_io; it never depends on identification.
add_subdirectory(scenarios)
