cmake_minimum_required(VERSION 3.0.2)
project(lane_following)

find_package(catkin REQUIRED COMPONENTS
  message_generation dynamic_reconfigure std_msgs sensor_msgs geometry_msgs)

catkin_python_setup()

# Messages: LaneCenter, and md5-identical copies of Dataspeed's DBW messages.
add_message_files(DIRECTORY msg)
generate_messages(DEPENDENCIES std_msgs)

# dynamic_reconfigure: one .cfg per node / algorithm; each is the single source of its parameters.
file(GLOB LF_CFG_FILES RELATIVE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/cfg/*.cfg)
list(SORT LF_CFG_FILES)
generate_dynamic_reconfigure_options(${LF_CFG_FILES})

catkin_package(CATKIN_DEPENDS message_runtime dynamic_reconfigure std_msgs sensor_msgs geometry_msgs)

# Executables: every file in scripts/ without a suffix (REP 8: no .py on executables).
file(GLOB LF_SCRIPTS ${PROJECT_SOURCE_DIR}/scripts/*)
list(FILTER LF_SCRIPTS EXCLUDE REGEX "\\.[a-z]+$")
list(SORT LF_SCRIPTS)
catkin_install_python(PROGRAMS ${LF_SCRIPTS} DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

install(DIRECTORY launch config msg cfg models web DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})

if(CATKIN_ENABLE_TESTING)
  find_package(rostest REQUIRED)
  file(GLOB LF_ROSTESTS RELATIVE ${PROJECT_SOURCE_DIR} ${PROJECT_SOURCE_DIR}/test/rostest/*.test)
  list(SORT LF_ROSTESTS)
  # Test nodes get devel-space relays too, so they run under the workspace's Python (the venv).
  file(GLOB LF_TEST_NODES ${PROJECT_SOURCE_DIR}/test/rostest/*.py)
  list(SORT LF_TEST_NODES)
  catkin_install_python(PROGRAMS ${LF_TEST_NODES} DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
  foreach(T ${LF_ROSTESTS})
    add_rostest(${T})
  endforeach()
endif()
