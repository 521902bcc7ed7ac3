find_package(GTest REQUIRED)
include(GoogleTest)

# One binary per C++ source, named like it (interpolation.cpp -> interpolation_test).
function(rmis_gtest name)
  add_executable(${name} ${name}.cpp)
  target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

rmis_gtest(validate_test rmis_common)
rmis_gtest(parallel_test rmis_common)
rmis_gtest(delaunay_test rmis_forcemap)
rmis_gtest(interpolation_test rmis_forcemap)
rmis_gtest(kdtree_test rmis_forcemap)
rmis_gtest(mean_shift_test rmis_forcemap)
rmis_gtest(kinematics_test rmis_control)
rmis_gtest(admittance_test rmis_control)
rmis_gtest(rcm_controller_test rmis_control)
# The UR5e chain and its PyBullet FK samples (tools/export_chain_fixture.py).
foreach(t kinematics_test rcm_controller_test)
  target_compile_definitions(${t} PRIVATE RMIS_FIXTURE_DIR="${CMAKE_CURRENT_SOURCE_DIR}/fixtures")
endforeach()
