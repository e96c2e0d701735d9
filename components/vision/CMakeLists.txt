# Vision core: the SSD detector (OpenCV dnn), 3D boxes (PCL; one translation unit), frames; its pybind11
# module and its GoogleTest tests.
find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs dnn)
# PCL's config looks for VTK (an optional dependency of the feature components segmentation pulls in), and
# Debian's VTK config fails without MPI; nothing here draws, so VTK stays out.
set(CMAKE_DISABLE_FIND_PACKAGE_VTK TRUE)
find_package(PCL 1.10 REQUIRED COMPONENTS common search kdtree filters segmentation)

add_library(vision_core STATIC
  src/anchors.cpp
  src/detector.cpp
  src/frames.cpp
)
target_include_directories(vision_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(vision_core SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_link_libraries(vision_core PUBLIC opencv_core opencv_imgproc opencv_dnn)
mmr_warnings(vision_core)

# PCL kept in its own library so that only box3d.cpp sees its headers.
add_library(vision_box3d STATIC src/box3d.cpp)
target_include_directories(vision_box3d PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(vision_box3d SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_compile_definitions(vision_box3d PRIVATE ${PCL_DEFINITIONS})
target_link_libraries(vision_box3d PRIVATE ${PCL_LIBRARIES})
mmr_warnings(vision_box3d)

pybind11_add_module(_vision src/bindings.cpp)
target_link_libraries(_vision PRIVATE vision_core vision_box3d opencv_imgcodecs)
install(TARGETS _vision LIBRARY DESTINATION components/vision)

if(MMR_BUILD_TESTS)
  add_executable(vision_tests tests/test_box3d.cpp tests/test_anchors.cpp)
  target_link_libraries(vision_tests PRIVATE vision_core vision_box3d GTest::gtest_main)
  mmr_warnings(vision_tests)
  gtest_discover_tests(vision_tests)
endif()
