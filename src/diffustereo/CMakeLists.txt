# The modules, low to high. A module may include only itself and those
# before it (scripts/check_layers.py, run by ctest, reads this list).
set(DIFFUSTEREO_LAYERS
  util geometry io render body synth segment eval fusion coarse stereo
  texture pipeline exe python fuzz)
include_directories(${CMAKE_SOURCE_DIR}/src)
add_subdirectory(util)
add_subdirectory(geometry)
add_subdirectory(io)
if(DIFFUSTEREO_FUZZ)
  # Parsers only: the model file format comes without torch.
  add_subdirectory(stereo)
  add_subdirectory(fuzz)
  return()
endif()
# The rest in layer order.
foreach(module IN LISTS DIFFUSTEREO_LAYERS)
  if(NOT module MATCHES "^(util|geometry|io)$")
    add_subdirectory(${module})
  endif()
endforeach()
