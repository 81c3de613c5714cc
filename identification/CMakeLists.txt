autoshaper_module(identification
  SOURCES
    src/segmentation.cpp
    src/matrix_pencil.cpp
    src/decay_model.cpp
    src/noise_model.cpp
    src/refiner.cpp
    src/identify.cpp
    src/tracker.cpp
    src/online.cpp
    src/baselines.cpp
    src/crlb.cpp
    src/csv_reader.cpp
  DEPS autoshaper::shaping Eigen3::Eigen fmt::fmt
  PRIVATE_DEPS Ceres::ceres)
