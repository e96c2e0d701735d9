# LIDAR leg detector: the C++ core library, its pybind11 module and its GoogleTest tests.
add_library(lidar_legs_core STATIC
  src/segmentation.cpp
)
target_include_directories(lidar_legs_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
mmr_warnings(lidar_legs_core)

pybind11_add_module(_lidar_legs src/bindings.cpp)
target_link_libraries(_lidar_legs PRIVATE lidar_legs_core)
install(TARGETS _lidar_legs LIBRARY DESTINATION components/lidar_legs_cpp)

if(MMR_BUILD_TESTS)
  add_executable(lidar_legs_tests tests/test_segmentation.cpp)
  target_link_libraries(lidar_legs_tests PRIVATE lidar_legs_core GTest::gtest_main)
  mmr_warnings(lidar_legs_tests)
  gtest_discover_tests(lidar_legs_tests)
endif()
