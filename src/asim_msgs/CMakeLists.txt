cmake_minimum_required(VERSION 3.8)
project(asim_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/RobotState.msg"
  "msg/PushEvent.msg"
  "msg/LipTrajectory.msg"
  "msg/MomentumRate.msg"
  "msg/Certificate.msg"
  "msg/JointTorque.msg"
  "msg/AnchorReport.msg"
  "msg/LateTorque.msg"
  "srv/Push.srv"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

# The PyPI wheels of ROS 2 export their Python typesupport targets with the include
# directories of the machine that built the wheels. Point them at this interpreter's
# Python and NumPy headers so that the generate step finds real paths.
if(DEFINED ASIM_PYTHON_INCLUDE_DIRS)
  get_property(_asim_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _asim_imported)
    if(_target MATCHES "__rosidl_generator_py$")
      set_property(TARGET ${_target} PROPERTY INTERFACE_INCLUDE_DIRECTORIES "${ASIM_PYTHON_INCLUDE_DIRS}")
    endif()
  endforeach()
endif()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
