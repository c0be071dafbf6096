cmake_minimum_required(VERSION 3.16)
project(flap_msgs)

# --- pip-wheel ROS workarounds (harmless on a normal ROS install) ------------
# 1) rosidl asks the ament index (env AMENT_PREFIX_PATH) which typesupports
#    exist. Default it to CMAKE_PREFIX_PATH, or to the prefix of
#    Python3_EXECUTABLE (<venv>/bin/python -> <venv>), so no export is needed.
if("$ENV{AMENT_PREFIX_PATH}" STREQUAL "")
  if(CMAKE_PREFIX_PATH)
    string(REPLACE ";" ":" _ament_prefix "${CMAKE_PREFIX_PATH}")
  elseif(NOT "$ENV{CMAKE_PREFIX_PATH}" STREQUAL "")
    set(_ament_prefix "$ENV{CMAKE_PREFIX_PATH}")
  elseif(Python3_EXECUTABLE)
    get_filename_component(_bin "${Python3_EXECUTABLE}" DIRECTORY)
    get_filename_component(_ament_prefix "${_bin}" DIRECTORY)
  endif()
  if(_ament_prefix)
    set(ENV{AMENT_PREFIX_PATH} "${_ament_prefix}")
  endif()
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/WingKinematics.msg"
  "msg/FlightState.msg"
  "msg/EvaluationProtocol.msg"
  "msg/EvaluationResult.msg"
  "msg/Generation.msg"
  "srv/ResetSimulation.srv"
  "srv/StepSimulation.srv"
  "srv/Disturb.srv"
  "action/EvaluateKinematics.action"
  DEPENDENCIES std_msgs builtin_interfaces
)

# 2) The ros-jazzy-* wheels export <pkg>__rosidl_generator_py targets whose
#    INTERFACE_INCLUDE_DIRECTORIES point into the wheel-build container
#    (/opt/python/cp311-cp311/...). CMake rejects non-existent paths at
#    generate time, so swap in this interpreter's include dirs.
get_property(_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_t IN LISTS _imported)
  get_target_property(_inc ${_t} INTERFACE_INCLUDE_DIRECTORIES)
  if(_inc AND "${_inc}" MATCHES "/opt/python/")
    set(_fixed "")
    foreach(_d IN LISTS _inc)
      if(_d MATCHES "^/opt/python/.*numpy")
        list(APPEND _fixed ${Python3_NumPy_INCLUDE_DIRS})
      elseif(_d MATCHES "^/opt/python/")
        list(APPEND _fixed ${Python3_INCLUDE_DIRS})
      else()
        list(APPEND _fixed "${_d}")
      endif()
    endforeach()
    set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
  endif()
endforeach()
# ------------------------------------------------------------------------------

ament_export_dependencies(rosidl_default_runtime)
ament_package()
