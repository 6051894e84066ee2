cmake_minimum_required(VERSION 3.18)
project(gpis_grasp LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(GPIS_GRASP_BUILD_TESTS "Build the GoogleTest binaries" OFF)
option(GPIS_GRASP_BUILD_PYTHON "Build the pybind11 extension gpis_grasp._core" ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
# OpenBLAS carries both BLAS and LAPACK: the Cholesky and triangular solves of the GP go to it.
pkg_check_modules(OPENBLAS REQUIRED IMPORTED_TARGET openblas)

# -Wmaybe-uninitialized: GCC 12 reports false positives inside Eigen's AVX-512 packet code.
set(GPIS_GRASP_WARNINGS -Wall -Wextra -Wpedantic -Wno-maybe-uninitialized)
# Tune for the machine the project is built on unless a portable wheel is asked for. This must
# apply to every target alike: Eigen's allocation alignment follows the instruction set, and objects
# allocated in one translation unit are freed in another.
option(GPIS_GRASP_NATIVE "Compile with -march=native" ON)
if(GPIS_GRASP_NATIVE)
  add_compile_options(-march=native)
endif()

# ---- gpis: kernels, observations, posterior, potentials (Eigen + LAPACK only) ----
add_library(gpis STATIC
  cpp/gpis/kernel.cpp
  cpp/gpis/linalg.cpp
  cpp/gpis/gpis.cpp
  cpp/gpis/potential.cpp
  cpp/gpis/shapes.cpp
)
target_include_directories(gpis PUBLIC cpp)
target_link_libraries(gpis PUBLIC Eigen3::Eigen PRIVATE PkgConfig::OPENBLAS OpenMP::OpenMP_CXX)
target_compile_options(gpis PRIVATE ${GPIS_GRASP_WARNINGS})

# ---- controller: robot model (urdfdom -> KDL), task variables, solver ----
find_package(orocos_kdl REQUIRED)  # gives orocos_kdl_INCLUDE_DIRS / orocos_kdl_LIBRARIES, no target
find_package(urdfdom REQUIRED)
add_library(controller STATIC
  cpp/controller/robot_model.cpp
  cpp/controller/tasks.cpp
  cpp/controller/solver.cpp
  cpp/controller/reach_grasp.cpp
)
target_include_directories(controller PUBLIC cpp ${orocos_kdl_INCLUDE_DIRS})
# The controller sees shapes only through gpis/potential.hpp.
target_link_libraries(controller PUBLIC gpis Eigen3::Eigen ${orocos_kdl_LIBRARIES} urdfdom::urdfdom_model)
target_compile_options(controller PRIVATE ${GPIS_GRASP_WARNINGS})

# ---- sim: Bullet world (double precision) ----
# bullet-float64 carries -DBT_USE_DOUBLE_PRECISION to everything that links it (ABI must match).
pkg_check_modules(BULLET REQUIRED IMPORTED_TARGET bullet-float64)
add_library(sim STATIC
  cpp/sim/world.cpp
)
target_include_directories(sim PUBLIC cpp)
target_link_libraries(sim PUBLIC Eigen3::Eigen PkgConfig::BULLET PRIVATE urdfdom::urdfdom_model)
target_compile_options(sim PRIVATE ${GPIS_GRASP_WARNINGS})

# ---- Python extension ----
if(GPIS_GRASP_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core
    cpp/bindings/module.cpp
    cpp/bindings/bind_gpis.cpp
    cpp/bindings/bind_controller.cpp
    cpp/bindings/bind_sim.cpp
  )
  target_link_libraries(_core PRIVATE gpis controller sim)
  target_compile_options(_core PRIVATE ${GPIS_GRASP_WARNINGS})
  if(SKBUILD)
    install(TARGETS _core LIBRARY DESTINATION gpis_grasp)
    # The robot description ships inside the package: gpis_grasp/urdf/*.urdf, *.json.
    install(DIRECTORY urdf/ DESTINATION gpis_grasp/urdf FILES_MATCHING PATTERN "*.urdf" PATTERN "*.json")
  else()
    # Plain CMake builds put the extension in <build>/gpis_grasp_core; point GPIS_GRASP_CORE_DIR there.
    set_target_properties(_core PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/gpis_grasp_core)
  endif()
endif()

# ---- C++ tests ----
if(GPIS_GRASP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  function(gpis_grasp_test name)
    add_executable(${name} ${ARGN})
    target_include_directories(${name} PRIVATE tests/cpp)
    target_compile_options(${name} PRIVATE ${GPIS_GRASP_WARNINGS})
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
  endfunction()

  gpis_grasp_test(test_gpis
    tests/cpp/gpis/test_kernel.cpp
    tests/cpp/gpis/test_gpis.cpp
    tests/cpp/gpis/test_shapes.cpp
  )
  target_link_libraries(test_gpis PRIVATE gpis GTest::gtest_main)

  gpis_grasp_test(test_controller
    tests/cpp/controller/test_robot_model.cpp
  )
  target_link_libraries(test_controller PRIVATE controller GTest::gtest_main)
  target_compile_definitions(test_controller PRIVATE GPIS_GRASP_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf")

  # Task variables, the per-step solver and Algorithm 1 (own binary: it counts allocations).
  gpis_grasp_test(test_grasp_control
    tests/cpp/controller/test_tasks.cpp
    tests/cpp/controller/test_solver.cpp
  )
  target_link_libraries(test_grasp_control PRIVATE controller gpis GTest::gtest_main)
  target_compile_definitions(test_grasp_control PRIVATE GPIS_GRASP_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf")

  # Simulation sanity checks; the controller's RobotModel is only the FK reference here.
  gpis_grasp_test(test_sim
    tests/cpp/sim/test_world.cpp
  )
  target_link_libraries(test_sim PRIVATE sim controller GTest::gtest_main)
  target_compile_definitions(test_sim PRIVATE GPIS_GRASP_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf")

  # Benchmarks print microseconds per call beside a baseline measured in the same run.
  add_executable(bench_kinematics bench/bench_kinematics.cpp)
  target_link_libraries(bench_kinematics PRIVATE controller)
  target_compile_options(bench_kinematics PRIVATE ${GPIS_GRASP_WARNINGS})
  target_compile_definitions(bench_kinematics PRIVATE GPIS_GRASP_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf")

  add_executable(bench_control bench/bench_control.cpp)
  target_link_libraries(bench_control PRIVATE controller gpis)
  target_compile_options(bench_control PRIVATE ${GPIS_GRASP_WARNINGS})
  target_compile_definitions(bench_control PRIVATE GPIS_GRASP_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf")
endif()
