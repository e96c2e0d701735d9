# LIDAR leg detector: the C++ core library, its pybind11 module and its GoogleTest tests.
find_package(OpenCV REQUIRED COMPONENTS core ml)

add_library(lidar_legs_core STATIC
  src/segmentation.cpp
  src/features.cpp
  src/classifier.cpp
  src/persons.cpp
  src/detector.cpp
)
target_include_directories(lidar_legs_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(lidar_legs_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_link_libraries(lidar_legs_core PUBLIC opencv_core opencv_ml)
mmr_warnings(lidar_legs_core)

pybind11_add_module(_lidar_legs src/bindings.cpp)
target_link_libraries(_lidar_legs PRIVATE lidar_legs_core)
mmr_warnings(_lidar_legs)
install(TARGETS _lidar_legs LIBRARY DESTINATION components/lidar_legs_cpp)

if(MMR_BUILD_TESTS)
  add_executable(lidar_legs_tests
    tests/test_segmentation.cpp
    tests/test_features.cpp
    tests/test_classifier.cpp
  )
  target_link_libraries(lidar_legs_tests PRIVATE lidar_legs_core GTest::gtest_main)
  target_compile_definitions(lidar_legs_tests PRIVATE LIDAR_LEGS_TEST_TMP="${CMAKE_CURRENT_BINARY_DIR}")
  mmr_warnings(lidar_legs_tests)
  gtest_discover_tests(lidar_legs_tests)
endif()
