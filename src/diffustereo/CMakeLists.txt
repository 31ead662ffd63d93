# Modules, low to high: util -> geometry -> io -> render -> synth -> coarse -> stereo
# -> eval -> fusion -> pipeline -> exe.
include_directories(${CMAKE_SOURCE_DIR}/src)
add_subdirectory(util)
add_subdirectory(geometry)
add_subdirectory(io)
add_subdirectory(render)
add_subdirectory(synth)
add_subdirectory(coarse)
add_subdirectory(stereo)
add_subdirectory(eval)
add_subdirectory(fusion)
add_subdirectory(pipeline)
add_subdirectory(exe)
