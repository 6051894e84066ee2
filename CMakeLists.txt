cmake_minimum_required(VERSION 3.18)
project(gpis_grasp LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(GPIS_GRASP_BUILD_TESTS "Build the GoogleTest binaries and the C++ benchmarks" OFF)
option(GPIS_GRASP_BUILD_PYTHON "Build the pybind11 extension gpis_grasp._core" ON)

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)

# -Wmaybe-uninitialized: GCC 12 reports false positives inside Eigen's AVX-512 packet code.
set(GPIS_GRASP_WARNINGS -Wall -Wextra -Wpedantic -Wno-maybe-uninitialized)
# GCC 12 with -march=native (AVX-512) also reports Eigen's masked 512-bit loads of 3-vectors as
# out-of-bounds reads (-Warray-bounds, located in GCC's own avx512fintrin.h after inlining, so a
# system include does not hide them).
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
  list(APPEND GPIS_GRASP_WARNINGS -Wno-array-bounds)
endif()
# Tune for the machine the project is built on unless a portable wheel is asked for. This must
# apply to every target alike: Eigen's allocation alignment follows the instruction set, and objects
# allocated in one translation unit are freed in another.
option(GPIS_GRASP_NATIVE "Compile with -march=native" ON)
if(GPIS_GRASP_NATIVE)
  add_compile_options(-march=native)
endif()

# Sanitizers for every target (tests and extension alike), e.g. -DGPIS_GRASP_SANITIZE=address,undefined.
# Any finding aborts the process (-fno-sanitize-recover), so a test run with findings fails.
set(GPIS_GRASP_SANITIZE "" CACHE STRING "Comma-separated -fsanitize= list, empty for none")
if(GPIS_GRASP_SANITIZE)
  add_compile_options(-fsanitize=${GPIS_GRASP_SANITIZE} -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${GPIS_GRASP_SANITIZE})
endif()

# Third-party headers come in through imported targets only (Eigen3::Eigen, urdfdom, PkgConfig::*),
# whose include directories are system directories: their warnings are theirs, not ours.

# ---- common: the array types every module shares (header only) ----
add_library(common INTERFACE)
target_include_directories(common INTERFACE cpp)
target_link_libraries(common INTERFACE Eigen3::Eigen)

# ---- robot: the robot description, parsed once from a URDF (urdfdom) ----
find_package(urdfdom REQUIRED)
add_library(robot STATIC cpp/robot/description.cpp)
target_link_libraries(robot PUBLIC common PRIVATE urdfdom::urdfdom_model)
target_compile_options(robot PRIVATE ${GPIS_GRASP_WARNINGS})

# ---- potential: the interface the controller sees shapes through (Eigen only) ----
add_library(potential STATIC cpp/gpis/potential.cpp)
target_link_libraries(potential PUBLIC common)
target_compile_options(potential PRIVATE ${GPIS_GRASP_WARNINGS})

# ---- gpis: kernels, observations, posterior, analytic shapes (Eigen + LAPACK) ----
find_package(OpenMP REQUIRED COMPONENTS CXX)
# OpenBLAS carries both BLAS and LAPACK: the Cholesky and triangular solves of the GP go to it.
pkg_check_modules(OPENBLAS REQUIRED IMPORTED_TARGET openblas)
add_library(gpis STATIC
  cpp/gpis/factor_storage.cpp
  cpp/gpis/kernel.cpp
  cpp/gpis/linalg.cpp
  cpp/gpis/memory.cpp
  cpp/gpis/observations.cpp
  cpp/gpis/gpis.cpp
  cpp/gpis/sparse_gpis.cpp
  cpp/gpis/shapes.cpp
  cpp/gpis/winding.cpp
)
target_link_libraries(gpis PUBLIC potential PRIVATE PkgConfig::OPENBLAS OpenMP::OpenMP_CXX)
target_compile_options(gpis PRIVATE ${GPIS_GRASP_WARNINGS})

# ---- controller: robot model (description -> KDL), task variables, solver, policy ----
# orocos_kdl's config gives variables, no target; its headers are in the default include path
# (and its include variable is only Eigen's, which Eigen3::Eigen already brings as a system path).
find_package(orocos_kdl REQUIRED)
add_library(controller STATIC
  cpp/controller/robot_model.cpp
  cpp/controller/tasks.cpp
  cpp/controller/solver.cpp
  cpp/controller/reach_grasp.cpp
)
target_link_libraries(controller PUBLIC potential robot ${orocos_kdl_LIBRARIES})
target_compile_options(controller PRIVATE ${GPIS_GRASP_WARNINGS})

# ---- sim: Bullet world (double precision) ----
# bullet-float64 carries -DBT_USE_DOUBLE_PRECISION to everything that links it (ABI must match).
pkg_check_modules(BULLET REQUIRED IMPORTED_TARGET bullet-float64)
add_library(sim STATIC
  cpp/sim/world.cpp
  cpp/sim/multibody.cpp
  cpp/sim/motors.cpp
  cpp/sim/contacts.cpp
  cpp/sim/rays.cpp
)
target_link_libraries(sim PUBLIC robot PkgConfig::BULLET)
target_compile_options(sim PRIVATE ${GPIS_GRASP_WARNINGS})

# ---- Python extension ----
if(GPIS_GRASP_BUILD_PYTHON)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_core
    cpp/bindings/module.cpp
    cpp/bindings/bind_gpis.cpp
    cpp/bindings/bind_sparse_gpis.cpp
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

# ---- C++ tests: one binary per module, one test file per source file ----
if(GPIS_GRASP_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  function(gpis_grasp_test name)
    add_executable(${name} ${ARGN})
    target_include_directories(${name} PRIVATE tests/cpp)
    target_compile_options(${name} PRIVATE ${GPIS_GRASP_WARNINGS})
    target_compile_definitions(${name} PRIVATE GPIS_GRASP_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf")
    target_link_libraries(${name} PRIVATE GTest::gtest_main)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
  endfunction()

  # Counts every heap allocation of the process (malloc itself is interposed), for the tests that
  # check that a hot path allocates nothing.
  add_library(allocation_counter OBJECT tests/cpp/allocation_counter.cpp)
  target_compile_options(allocation_counter PRIVATE ${GPIS_GRASP_WARNINGS})

  gpis_grasp_test(test_robot
    tests/cpp/robot/test_description.cpp
  )
  target_link_libraries(test_robot PRIVATE robot)

  gpis_grasp_test(test_gpis
    tests/cpp/gpis/test_factor_storage.cpp
    tests/cpp/gpis/test_kernel.cpp
    tests/cpp/gpis/test_linalg.cpp
    tests/cpp/gpis/test_memory.cpp
    tests/cpp/gpis/test_observations.cpp
    tests/cpp/gpis/test_gpis.cpp
    tests/cpp/gpis/test_potential.cpp
    tests/cpp/gpis/test_shapes.cpp
    tests/cpp/gpis/test_winding.cpp
  )
  target_link_libraries(test_gpis PRIVATE gpis)

  # The GPIS of local experts, with the allocation counter for its Potential interface.
  gpis_grasp_test(test_sparse_gpis
    tests/cpp/gpis/test_sparse_gpis.cpp
    $<TARGET_OBJECTS:allocation_counter>
  )
  target_link_libraries(test_sparse_gpis PRIVATE gpis)

  # The controller's tests plug in a GPIS and the analytic shapes, so they link gpis themselves.
  gpis_grasp_test(test_controller
    tests/cpp/controller/test_robot_model.cpp
    tests/cpp/controller/test_tasks.cpp
    tests/cpp/controller/test_solver.cpp
    tests/cpp/controller/test_reach_grasp.cpp
    $<TARGET_OBJECTS:allocation_counter>
  )
  target_link_libraries(test_controller PRIVATE controller gpis)

  # The controller's RobotModel is the forward-kinematics reference of the simulated robot.
  gpis_grasp_test(test_sim
    tests/cpp/sim/test_world.cpp
    tests/cpp/sim/test_multibody.cpp
    tests/cpp/sim/test_motors.cpp
    tests/cpp/sim/test_contacts.cpp
    tests/cpp/sim/test_rays.cpp
  )
  target_link_libraries(test_sim PRIVATE sim controller)

  # Benchmarks print microseconds per call beside a baseline measured in the same run.
  add_executable(bench_kinematics bench/bench_kinematics.cpp)
  target_link_libraries(bench_kinematics PRIVATE controller)
  target_compile_options(bench_kinematics PRIVATE ${GPIS_GRASP_WARNINGS})
  target_compile_definitions(bench_kinematics PRIVATE GPIS_GRASP_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf")

  add_executable(bench_control bench/bench_control.cpp)
  target_link_libraries(bench_control PRIVATE controller gpis)
  target_include_directories(bench_control PRIVATE tests/cpp)  # the tests' ball GPIS
  target_compile_options(bench_control PRIVATE ${GPIS_GRASP_WARNINGS})
  target_compile_definitions(bench_control PRIVATE GPIS_GRASP_URDF_DIR="${PROJECT_SOURCE_DIR}/urdf")
endif()
