cmake_minimum_required(VERSION 3.8)
project(stgnit_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(std_msgs REQUIRED)

# The generated libraries find each other (lib/) and the Python extensions find them (lib/python3.X/site-packages/
# stgnit_msgs/) without LD_LIBRARY_PATH, so a process that only puts site-packages on its path can import them.
list(APPEND CMAKE_INSTALL_RPATH "$ORIGIN" "$ORIGIN/../../..")

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PredictedPath.msg"
  "msg/PredictedPerson.msg"
  "msg/PredictedPeople.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs std_msgs
)

# Built from the package index's wheels (pip, no ROS install), the exported targets of the message
# packages name the include folders of the machine that built the wheels (for example
# /opt/python/cp311-cp311/include/python3.11 and .../site-packages/numpy/_core/include), and CMake refuses
# an imported target with a missing include folder. Point those at this interpreter's folders instead.
# With a ROS install every folder exists and nothing changes.
get_property(_stgnit_imported DIRECTORY PROPERTY IMPORTED_TARGETS)
set(_stgnit_python_found FALSE)
foreach(_target IN LISTS _stgnit_imported)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(NOT _dirs)
    continue()
  endif()
  set(_fixed "")
  set(_changed FALSE)
  foreach(_dir IN LISTS _dirs)
    if(NOT _dir MATCHES "^\\$<" AND NOT IS_DIRECTORY "${_dir}"
       AND _dir MATCHES "(/include/python3\\.[0-9]+|/numpy/_?core/include)$")
      if(NOT _stgnit_python_found)
        find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
        set(_stgnit_python_found TRUE)
      endif()
      if(_dir MATCHES "numpy")
        set(_dir "${Python3_NumPy_INCLUDE_DIRS}")
      else()
        set(_dir "${Python3_INCLUDE_DIRS}")
      endif()
      set(_changed TRUE)
    endif()
    list(APPEND _fixed "${_dir}")
  endforeach()
  if(_changed)
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
