# The ROS 1 node against a real roscore, driven by a rospy client
# (ros_node_test.py). Needs what setup.sh installs beside libroscpp-dev:
# roscore (ros-core) and rospy for Debian's python3.
find_program(PLIES_ROSCORE roscore)
execute_process(COMMAND /usr/bin/python3 -c "import rospy, rosgraph, std_msgs.msg"
                RESULT_VARIABLE _plies_rospy_missing OUTPUT_QUIET ERROR_QUIET)
if(NOT PLIES_ROSCORE OR _plies_rospy_missing)
  message(STATUS "plies: the ROS node's test is not registered: roscore or /usr/bin/python3's rospy is missing "
                 "(apt install ros-core python3-rospy python3-std-msgs)")
  return()
endif()
add_test(NAME ros.classifier_node
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/ros_node_test.py
                 --plies $<TARGET_FILE:plies> --node $<TARGET_FILE:plies_classifier_node>
                 --data ${PLIES_DATA_DIR} --src ${PROJECT_SOURCE_DIR} --roscore ${PLIES_ROSCORE})
# Below ctest's kill: the script's own waits (30 s each) fail first and stop what it started.
set_tests_properties(ros.classifier_node PROPERTIES TIMEOUT 300 LABELS ros)
