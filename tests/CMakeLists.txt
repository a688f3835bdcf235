# C++ tests: one GoogleTest program per folder under test (tests/core, tests/ooc, tests/ops).
find_package(GTest REQUIRED)
include(GoogleTest)
get_filename_component(MESHPIPE_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)

foreach(part core ooc ops tools)
  file(GLOB TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/*.cpp)
  if(TEST_SOURCES)
    add_executable(test_${part} ${TEST_SOURCES})
    target_link_libraries(test_${part} PRIVATE meshpipe_tools GTest::gtest GTest::gtest_main)
    target_include_directories(test_${part} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
    target_compile_definitions(test_${part} PRIVATE
      MESHPIPE_SHARED_DATA="${MESHPIPE_SHARED_DATA}"
      MESHPIPE_BINARY_DIR="${PROJECT_BINARY_DIR}")
    # a hang fails its test after 5 minutes instead of blocking the run (CTest's default is
    # 10^7 s); the longest test takes about 30 s here
    gtest_discover_tests(test_${part} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
  endif()
endforeach()

# Include arrows point down the layers only (tools/check_layers.py lists them).
find_package(Python3 COMPONENTS Interpreter REQUIRED)
add_test(NAME include_layers COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tools/check_layers.py
         ${PROJECT_SOURCE_DIR})
